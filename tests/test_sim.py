"""The simulated room: layouts, target spawning, collisions, cameras, tags, determinism."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from acemsl.config import SimConfig
from acemsl.sim import World
from acemsl.sim.camera import TELLO_FOVY_DEG, tello_square_fov
from acemsl.sim.dynamics import quat_to_rotmat
from acemsl.sim.model import CAMERA_OFFSET, CATEGORY
from acemsl.sim.scene import (
    FURNITURE,
    TARGET_MAX_EDGE,
    base_layout,
    box_overlaps,
    boxes_to_arrays,
    make_layout,
    spot_fits,
)
from tag_detect import detect_tags  # tests/tag_detect.py

ROOMS = ["5x5x3", "8x8x3", "10x10x3"]


def test_base_layout_has_the_papers_nine_hidden_spots():
    lay = base_layout()
    assert lay.size == (5.0, 5.0, 3.0)
    assert [h.number for h in lay.hidden] == list(range(1, 10))
    names = [h.name for h in lay.hidden]
    for paper in ("under the desk", "behind the couch", "below the cupboard", "below the lamp", "above the cupboard"):
        assert paper in names
    kinds = {p.furniture.kind for p in lay.pieces}
    assert {"sofa", "bed", "desk", "table", "cupboard", "lamp", "chair"} <= kinds


@pytest.mark.parametrize("kind", sorted(FURNITURE))
def test_furniture_is_built_from_several_parts(kind):
    assert len(FURNITURE[kind]().parts) >= 3


@pytest.mark.parametrize("room", ROOMS)
def test_every_hidden_spot_fits_the_largest_target_at_any_yaw(room):
    lay = make_layout(room)
    assert len(lay.hidden) == 9
    arrays = boxes_to_arrays(lay.static_boxes())
    for spot in lay.hidden:
        assert spot_fits(arrays, spot.position, TARGET_MAX_EDGE, yaws=np.linspace(0, math.pi, 13)), spot
        x, y, z = spot.position
        w, l, h = lay.size
        assert abs(x) < w / 2 and abs(y) < l / 2 and 0 <= z < h


def test_hidden_spots_are_hidden_under_or_behind_something():
    """Spots 'under'/'below' have furniture above them; the sphere B has nothing around it."""
    lay = base_layout()
    c, hh, yy = boxes_to_arrays(lay.furniture_boxes())
    for spot in lay.hidden:
        if spot.name.startswith(("under", "below")):
            x, y, z = spot.position
            column = box_overlaps((x, y, 1.5), (0.01, 0.01, 1.5), 0.0, c, hh, yy)
            assert column.any(), spot.name
    assert not box_overlaps(lay.sphere_center, (lay.sphere_radius + 0.15,) * 3, 0.0, c, hh, yy).any()


def test_procedural_layouts_are_seeded():
    a, b, c = make_layout("8x8x3", 3), make_layout("8x8x3", 3), make_layout("8x8x3", 4)
    assert [(p.furniture.kind, p.x, p.y) for p in a.pieces] == [(p.furniture.kind, p.x, p.y) for p in b.pieces]
    assert [(p.x, p.y) for p in a.pieces] != [(p.x, p.y) for p in c.pieces]


def test_numpy_overlap_test_agrees_with_mujoco_collisions():
    """The fast SAT test used for spawning gives the same answer as MuJoCo's box-box collider."""
    w = World(SimConfig(n_envs=1, n_drones=1), seed=1)
    m, d = w.models[0], w.datas[0]
    rng = np.random.default_rng(0)
    static = np.isin(w.index.geom_category, [CATEGORY[c] for c in ("furniture", "wall", "floor", "ceiling")])
    agree, hits = 0, 0
    for _ in range(300):
        edge = rng.uniform(0.2, 0.3)
        yaw = rng.uniform(0, 2 * math.pi)
        pos = rng.uniform((-2.5, -2.5, 0.0), (2.5, 2.5, 2.0))
        w.set_target(0, pos, yaw, edge)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        tg = w.index.target_geom
        geoms = np.stack([d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]], -1)
        touching = d.contact.dist[: d.ncon] < -1e-4
        pairs = geoms[touching]
        other = np.where(pairs[:, 0] == tg, pairs[:, 1], pairs[:, 0])
        hit_mj = bool(static[other[(pairs == tg).any(1)]].any())
        near_boundary = False
        for delta in (-2e-3, 2e-3):
            if w.target_overlaps(pos, yaw, edge + delta) != w.target_overlaps(pos, yaw, edge):
                near_boundary = True
        if not near_boundary:
            assert w.target_overlaps(pos, yaw, edge) == hit_mj, (pos, yaw, edge)
            agree += 1
            hits += hit_mj
    assert agree > 250 and 20 < hits < agree - 20  # both answers were exercised


@pytest.mark.parametrize("room", ROOMS)
def test_target_never_overlaps_anything_over_many_spawns(room):
    w = World(SimConfig(room=room, n_envs=8, n_drones=1, image_size=16), seed=5)
    spots = set()
    for i in range(25):
        hidden = np.arange(8) % 2 == (i % 2)
        w.reset(hidden=hidden)
        for e in range(8):
            m, d = w.models[e], w.datas[e]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            pairs = np.stack([d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]], -1)
            assert not (pairs == w.index.target_geom).any(), (room, e, w.target_pos[e])
            assert 0.2 <= w.target_edge[e] <= 0.3
            if hidden[e]:
                assert w.target_spot[e] >= 1
                spots.add(int(w.target_spot[e]))
            else:
                assert w.target_spot[e] == 0
                dist = np.linalg.norm(w.target_pos[e] - np.asarray(w.layout.sphere_center))
                assert dist <= w.layout.sphere_radius + 1e-9
    assert len(spots) >= 8  # uniform over C reaches (nearly) every spot in 100 hidden draws


@pytest.mark.parametrize("room", ROOMS)
def test_near_spot_targets_sit_in_the_open_beside_each_hiding_spot(room):
    lo, hi = 0.1, 0.3
    w = World(SimConfig(room=room, n_envs=8, n_drones=1, image_size=16, near_spot={"share": 1.0, "gap": (lo, hi)}), seed=2)
    pairs = {s.number: (s, p) for s, p in w.layout.spot_pieces()}
    seen = set()
    for i in range(15):
        hidden = np.arange(8) < 2  # hidden draws still go to C
        w.reset(hidden=hidden)
        for e in range(8):
            spot = int(w.target_spot[e])
            edge, pos = float(w.target_edge[e]), w.target_pos[e]
            m, d = w.models[e], w.datas[e]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            contacts = np.stack([d.contact.geom1[: d.ncon], d.contact.geom2[: d.ncon]], -1)
            assert not (contacts == w.index.target_geom).any(), (room, e, pos)
            if hidden[e]:
                assert spot >= 1
                continue
            assert spot <= -1
            seen.add(-spot)
            s, piece = pairs[-spot]
            assert pos[2] == pytest.approx(s.position[2] + edge / 2 + 0.005)  # at the spot's height
            # outside the piece's footprint, by the cube's half diagonal plus a gap in [lo, hi]
            c, sn = math.cos(piece.yaw), math.sin(piece.yaw)
            dx, dy = pos[0] - piece.x, pos[1] - piece.y
            lx, ly = c * dx + sn * dy, -sn * dx + c * dy
            hx, hy = piece.furniture.footprint
            outside = math.hypot(max(abs(lx) - hx, 0.0), max(abs(ly) - hy, 0.0))
            assert lo - 1e-9 <= outside - edge / math.sqrt(2) <= hi + 1e-9
            sx, sy, _ = w.layout.size
            assert abs(pos[0]) < sx / 2 and abs(pos[1]) < sy / 2
            assert np.hypot(*(pos[:2] - np.asarray(s.position[:2]))) <= math.hypot(2 * hx, 2 * hy) + hi + edge
    assert len(seen) >= len(pairs) - 1  # a uniform spot per draw reaches (nearly) all of them


def test_near_spot_share_and_the_papers_draw_unchanged_without_it():
    share = World(SimConfig(n_envs=64, n_drones=1, image_size=16, near_spot={"share": 0.5}), seed=1)
    kinds = []
    for _ in range(6):
        share.reset()
        kinds.append(share.target_spot < 0)
    frac = np.mean(kinds)
    assert 0.38 < frac < 0.62  # 384 draws at p = 0.5
    in_b = share.target_spot == 0
    off = np.linalg.norm(share.target_pos[in_b] - np.asarray(share.layout.sphere_center), axis=-1)
    assert in_b.any() and (off <= share.layout.sphere_radius + 1e-9).all()  # the others stay in B
    # without near_spot no extra random numbers are drawn: the paper's stream is untouched (a
    # legacy config's near_spot = 0 is the same: it migrates to None)
    a = World(SimConfig(n_envs=4, n_drones=1, image_size=16), seed=3)
    b = World(SimConfig(n_envs=4, n_drones=1, image_size=16, near_spot=0.0), seed=3)
    assert b.cfg.near_spot is None
    for w in (a, b):
        w.reset(hidden=[True, False, False, True])
    np.testing.assert_array_equal(a.target_pos, b.target_pos)
    np.testing.assert_array_equal(a.start_pos, b.start_pos)


@pytest.mark.parametrize("field, value, words", [
    ("near_spot", {"share": 1.5}, r"near_spot.share: .*allowed: \(0, 1\]"),
    ("near_spot", {"share": 0.0}, r"near_spot.share: .*allowed: \(0, 1\]"),
    ("near_spot", {"share": 0.5, "gap": (0.5, 0.1)}, "near_spot.gap: gap must be an interval"),
    ("near_spot", {"gap": (0.1, 0.2)}, "near_spot.share: Field required")])
def test_near_spot_config_is_validated(field, value, words):
    from acemsl.config import validate

    with pytest.raises(Exception, match=words):
        validate(SimConfig, {field: value})


@pytest.mark.parametrize("room", ROOMS)
def test_start_near_puts_the_drones_in_free_space_near_the_hidden_target_facing_it(room):
    lo, hi = 0.9, 1.8
    cfg = SimConfig(room=room, n_envs=8, n_drones=2, image_size=16, start_near={"share": 1.0, "distance": (lo, hi)},
                    start_yaw_noise_deg=0.0)
    w = World(cfg, seed=4)
    hidden = np.arange(8) % 2 == 0
    moved = 0
    for _ in range(6):
        w.reset(hidden=hidden)
        assert not w.start_near[~hidden].any()  # targets in plain view: the start area, as in the paper
        far = np.linalg.norm(w.start_pos[~hidden] - w.nominal_start[None], axis=-1)
        assert (far <= cfg.start_noise_radius + 1e-9).all()
        moved += int(w.start_near.sum())
        for e in np.flatnonzero(w.start_near):
            pos = w.drone_pos[e]
            np.testing.assert_allclose(pos, w.start_pos[e])
            d = np.linalg.norm(pos - w.target_pos[e], axis=-1)
            assert ((d >= lo - 1e-9) & (d <= hi + 1e-9)).all(), d
            assert (np.abs(pos[:, :2]) <= np.asarray(w.layout.size[:2]) / 2 - 0.3 + 1e-9).all()
            assert ((pos[:, 2] >= 0.3 - 1e-9) & (pos[:, 2] <= w.layout.size[2] - 0.3 + 1e-9)).all()
            assert np.linalg.norm(pos[0] - pos[1]) >= 4 * cfg.collision_radius
            to = w.target_pos[e, :2] - pos[:, :2]
            fwd = w.camera_forward[e, :, :2]
            cos = (to * fwd).sum(-1) / np.linalg.norm(to, axis=-1) / np.linalg.norm(fwd, axis=-1)
            np.testing.assert_allclose(cos, 1.0, atol=1e-6)  # facing the target (no yaw noise here)
            np.testing.assert_allclose(w.drone_vel[e], 0.0)
        rep = w.step(np.zeros((8, 2, 4)))  # a free start: hovering one step touches nothing
        assert not rep.collided[w.start_near].any()
    assert moved >= 0.9 * 6 * hidden.sum()  # a placement is found for (nearly) every hidden target
    twin = World(cfg, seed=0)
    twin.set_state(w.get_state())  # part of the snapshot, for an exact resume
    np.testing.assert_array_equal(twin.start_near, w.start_near)


def test_start_near_draws_after_the_papers_numbers():
    base = dict(n_envs=6, n_drones=2, image_size=16)
    a = World(SimConfig(**base), seed=3)
    off = World(SimConfig(**base, start_near=None), seed=3)
    on = World(SimConfig(**base, start_near={"share": 1.0}), seed=3)
    hidden = [True, False, True, False, True, True]
    for w in (a, off, on):
        w.reset(hidden=hidden)
    np.testing.assert_array_equal(a.start_pos, off.start_pos)  # off: the same stream, no extra numbers
    np.testing.assert_array_equal(a.target_pos, off.target_pos)
    np.testing.assert_array_equal(a.target_pos, on.target_pos)  # on: the same targets, drones moved
    assert on.start_near.tolist() == hidden
    np.testing.assert_array_equal(a.start_pos[~on.start_near], on.start_pos[~on.start_near])


def test_start_low_lowers_the_start_only_and_draws_after_the_papers_numbers():
    base = dict(n_envs=8, n_drones=2, image_size=16)
    a = World(SimConfig(**base), seed=4)
    off = World(SimConfig(**base, start_low=None), seed=4)
    on = World(SimConfig(**base, start_low={"share": 1.0, "height": (0.3, 0.5)}), seed=4)
    half = World(SimConfig(**base, start_low={"share": 0.5}), seed=4)
    hidden = [True, False] * 4
    for w in (a, off, on, half):
        w.reset(hidden=hidden)
    np.testing.assert_array_equal(a.start_pos, off.start_pos)
    np.testing.assert_array_equal(a.target_pos, on.target_pos)  # the same targets and places, lower
    np.testing.assert_array_equal(a.start_pos[..., :2], on.start_pos[..., :2])
    np.testing.assert_array_equal(a.start_yaw, on.start_yaw)
    assert on.start_low.all() and not a.start_low.any()
    assert ((on.start_pos[..., 2] >= 0.3) & (on.start_pos[..., 2] <= 0.5)).all()
    np.testing.assert_allclose(on.drone_pos, on.start_pos)  # the drones are where the start says
    assert (a.start_pos[..., 2] > 0.75).all()
    assert 0 < half.start_low.sum() < 8
    np.testing.assert_array_equal(half.start_pos[~half.start_low], a.start_pos[~half.start_low])
    rep = on.step(np.zeros((8, 2, 4)))  # hovering at the low start touches nothing
    assert not rep.collided.any()
    twin = World(SimConfig(**base, start_low={"share": 0.5}), seed=0)
    twin.set_state(half.get_state())
    np.testing.assert_array_equal(twin.start_low, half.start_low)
    with pytest.raises(Exception, match="start_low.height"):
        SimConfig(start_low={"share": 0.5, "height": (0.1, 0.5)})
    with pytest.raises(Exception, match="start_low.share"):
        SimConfig(start_low={"share": 1.2})


@pytest.mark.parametrize("near, words", [({"share": 1.5}, r"sim.start_near.share: .*\(0, 1\]"),
                                         ({"share": 0.5, "distance": (2.0, 1.0)}, "start_near.distance: distance must be an interval"),
                                         ({"share": 0.5, "distance": (0.4, 1.0)}, "beyond reach_distance")])
def test_start_near_config_is_validated(near, words):
    from acemsl.config import EnvConfig, validate

    with pytest.raises(Exception, match=words):
        validate(EnvConfig, {"sim": {"start_near": near}})
    if "beyond" in words:
        validate(EnvConfig, {"sim": {"start_near": near}, "reach_distance": 0.3})  # nearer than the start: accepted


def _world(**kw):
    return World(SimConfig(n_envs=1, n_drones=kw.pop("n_drones", 1), image_size=kw.pop("image_size", 64), **kw), seed=0)


def _fly(w, cmd, steps):
    reports = []
    for _ in range(steps):
        reports.append(w.step(np.broadcast_to(cmd, (w.E, w.N, 4)).copy()))
    return reports


def _first_crash(reports, e=0, n=0):
    for r in reports:
        if r.collided[e, n]:
            return r
    return None


def test_drone_flying_into_a_wall_collides_at_the_wall():
    w = _world()
    w.place_drones(np.array([[[-1.5, 0.0, 1.0]]]), np.array([[0.0]]))
    rep = _first_crash(_fly(w, np.array([-1.0, 0, 0, 0]), 40))  # backwards into the wall at x = -2.5
    assert rep is not None
    assert w.category_name(rep.contact_category[0, 0]) == "wall"
    assert rep.contact_pos[0, 0, 0] == pytest.approx(-2.5, abs=0.03)
    assert not w.active[0, 0]


@pytest.mark.parametrize("vz,where,z", [(-1.0, "floor", 0.0), (1.0, "ceiling", 3.0)])
def test_floor_and_ceiling_collisions(vz, where, z):
    w = _world()
    w.place_drones(np.array([[[-1.0, 0.0, 1.5]]]), np.array([[0.0]]))
    rep = _first_crash(_fly(w, np.array([0, 0, vz, 0]), 40))
    assert rep is not None and w.category_name(rep.contact_category[0, 0]) == where
    assert rep.contact_pos[0, 0, 2] == pytest.approx(z, abs=0.03)


def test_hovering_in_free_space_does_not_collide_quadrotor_too():
    for dyn in ("velocity", "quadrotor"):
        w = _world(dynamics=dyn)
        w.place_drones(np.array([[[-1.0, 0.0, 1.2]]]), np.array([[0.3]]))
        reps = _fly(w, np.zeros(4), 30)
        assert not any(r.collided.any() for r in reps)
        assert w.active.all()
        assert np.linalg.norm(w.drone_pos[0, 0] - (-1.0, 0.0, 1.2)) < 0.01


def test_two_drones_collide_with_each_other_and_leave_the_scene():
    w = _world(n_drones=2)
    w.place_drones(np.array([[[-1.0, 0.5, 1.0], [-1.0, -0.5, 1.0]]]), np.array([[-math.pi / 2, math.pi / 2]]))
    reps = _fly(w, np.array([0.8, 0, 0, 0]), 20)
    rep = _first_crash(reps)
    assert rep is not None
    assert rep.collided[0].all()
    assert [w.category_name(c) for c in rep.contact_category[0]] == ["drone", "drone"]
    assert rep.contact_pos[0, 0, 1] == pytest.approx(0.0, abs=0.05)
    assert not w.active.any()
    assert (w.render()["rgb"] == 0).all()  # inactive cameras are black


def test_collisions_with_furniture_and_target_name_the_object():
    w = _world()
    w.place_drones(np.array([[[0.0, -0.95, 0.6]]]), np.array([[0.0]]))  # couch ahead at x ~ 0.6
    rep = _first_crash(_fly(w, np.array([0.8, 0, 0, 0]), 30))
    assert rep is not None and w.category_name(rep.contact_category[0, 0]) == "furniture"
    assert w.index.geom_label[rep.contact_geom[0, 0]].startswith("couch")
    w.reset()
    w.set_target(0, (0.4, 0.0, 1.3), 0.0, 0.25)
    w.place_drones(np.array([[[-0.6, 0.0, 1.3]]]), np.array([[0.0]]))
    rep = _first_crash(_fly(w, np.array([0.8, 0, 0, 0]), 30))
    assert rep is not None and w.category_name(rep.contact_category[0, 0]) == "target"
    assert rep.contact_pos[0, 0, 0] == pytest.approx(0.4 - 0.125, abs=0.03)


def test_crashed_drone_disappears_from_teammates_cameras():
    w = _world(n_drones=2, render_segmentation=True)
    # drone 1 in front of drone 0, in its view
    w.place_drones(np.array([[[-1.5, 0.0, 1.2], [-0.7, 0.0, 1.2]]]), np.array([[0.0, 0.0]]))
    seg = w.render()["segmentation"][0, 0]
    body1 = [g for g in range(w.model.ngeom) if w.model.geom_bodyid[g] == w.index.drone_body[1]]
    assert np.isin(seg, body1).sum() > 5
    w.active[0, 1] = False
    w._sync([0])
    seg = w.render()["segmentation"][0, 0]
    assert np.isin(seg, body1).sum() == 0


def test_field_of_view_matches_the_tello_square_crop():
    assert tello_square_fov(82.6, (4, 3)) == pytest.approx(55.6, abs=0.05)
    w = _world()
    assert w.model.cam_fovy[w.index.drone_cam[0]] == pytest.approx(TELLO_FOVY_DEG)


def _project(w, point, e=0, n=0):
    """Pinhole projection of a world point into drone n's image: (column, row) in pixels."""
    R = quat_to_rotmat(w.dynamics.camera_quat[e, n])
    cam = w.drone_pos[e, n] + R[:, 0] * CAMERA_OFFSET
    v = np.asarray(point) - cam
    f, left, up = v @ R[:, 0], v @ R[:, 1], v @ R[:, 2]
    s = w.cfg.image_size
    k = (s / 2) / math.tan(math.radians(TELLO_FOVY_DEG) / 2)
    return s / 2 - k * left / f, s / 2 - k * up / f


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.5, 0.3), (-0.4, -0.2)])
def test_target_appears_where_geometry_says(offset):
    w = _world(image_size=128, render_segmentation=True)
    w.set_target(0, (0.4, offset[0], 1.3 + offset[1]), 0.5, 0.22)
    w.place_drones(np.array([[[-1.2, 0.0, 1.3]]]), np.array([[0.1]]))
    out = w.render()
    mask = out["segmentation"][0, 0] == w.index.target_geom
    assert mask.sum() > 30
    rows, cols = np.nonzero(mask)
    col, row = _project(w, w.target_pos[0])
    assert cols.mean() == pytest.approx(col, abs=2.5)
    assert rows.mean() == pytest.approx(row, abs=2.5)
    # the RGB image shows black-and-white tag pixels there
    grey = out["rgb"][0, 0].mean(-1)
    assert grey[mask].std() > 40


def test_depth_image_measures_the_distance_to_the_wall():
    w = _world(image_size=64)
    w.place_drones(np.array([[[0.0, 0.0, 2.5]]]), np.array([[math.pi]]))  # facing the start wall at x = -2.5
    depth = w.render(depth=True)["depth"][0, 0]
    assert depth[32, 32] == pytest.approx(2.5 - CAMERA_OFFSET, abs=0.03)


@pytest.mark.parametrize("size", [224, 64])
def test_apriltag_id_is_read_in_a_close_up(size):
    w = _world(image_size=size, light_intensity=(0.6, 0.6))
    tp = np.array([0.4, 0.0, 1.3])
    w.set_target(0, tp, 0.0, 0.25)
    # each horizontal face: (camera offset from the target, yaw, tag id on that face)
    for off, yaw, tag in [((-0.7, 0, 0), 0.0, 1), ((0.7, 0, 0), math.pi, 0), ((0, -0.7, 0), math.pi / 2, 3), ((0, 0.7, 0), -math.pi / 2, 2)]:
        w.place_drones((tp + np.asarray(off))[None, None], np.array([[yaw]]))
        assert detect_tags(w.render()["rgb"][0, 0]) == [tag]


def test_no_tag_is_detected_when_the_target_is_out_of_view():
    w = _world(image_size=224)
    w.set_target(0, (0.4, 0.0, 1.3), 0.0, 0.25)
    w.place_drones(np.array([[[-0.3, 0.0, 1.3]]]), np.array([[math.pi]]))  # looking away
    assert detect_tags(w.render()["rgb"][0, 0]) == []


def test_same_seed_same_images_and_states():
    def run(seed):
        w = World(SimConfig(n_envs=2, n_drones=2, image_size=32), seed=seed)
        w.reset(hidden=[False, True])
        rng = np.random.default_rng(1)
        imgs = []
        for _ in range(5):
            w.step(rng.uniform(-1, 1, (2, 2, 4)))
            imgs.append(w.render()["rgb"])
        return w.dynamics.get_state(), w.target_pos.copy(), w.light.copy(), np.stack(imgs)

    a, b, c = run(7), run(7), run(8)
    for k in a[0]:
        np.testing.assert_array_equal(a[0][k], b[0][k])
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[3], b[3])
    assert not np.array_equal(a[1], c[1])


def test_domain_randomisation_ranges():
    w = World(SimConfig(n_envs=64, n_drones=2, image_size=16), seed=3)
    w.reset()
    assert (w.light >= 0.2).all() and (w.light <= 1.0).all() and w.light.std() > 0.1
    assert (w.target_edge >= 0.2).all() and (w.target_edge <= 0.3).all()
    noise = np.linalg.norm(w.start_pos - w.nominal_start[None], axis=-1)
    assert noise.max() <= 0.2 + 1e-12 and noise.mean() > 0.1
    dyaw = w.start_yaw - w.layout.start_yaw
    assert np.abs(dyaw).max() <= math.radians(30) + 1e-12
    np.testing.assert_allclose(w.drone_pos, w.start_pos)


def test_light_intensity_changes_brightness():
    w = World(SimConfig(n_envs=2, n_drones=1, image_size=32), seed=0)
    w.reset()
    w.light[:] = (0.2, 1.0)
    rgb = w.render()["rgb"].astype(float)
    assert rgb[1].mean() > 2.5 * rgb[0].mean()


def test_eight_drones_start_apart_and_see_teammates():
    w = World(SimConfig(n_envs=1, n_drones=8, image_size=32), seed=0)
    for s in range(10):
        w.reset(seed=s)
        p = w.drone_pos[0]
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(8) * 9
        assert d.min() > 2 * w.cfg.collision_radius
        rep = w.step(np.zeros((1, 8, 4)))
        assert not rep.collided.any()


def test_step_rejects_a_wrong_command_shape():
    w = _world()
    with pytest.raises(ValueError, match="shape"):
        w.step(np.zeros((1, 2, 4)))


@pytest.mark.parametrize("dynamics,room,pool", [("velocity", "5x5x3", None),
                                                pytest.param("velocity", "5x5x3", (3, 6), marks=pytest.mark.slow),
                                                pytest.param("quadrotor", "8x8x3", None, marks=pytest.mark.slow)])
def test_collision_broad_phase_reports_exactly_what_checking_everything_does(dynamics, room, pool):
    """The broad phase only skips MuJoCo where no contact can happen: same crashes, same
    substeps, same contact points and objects, same states and images as the brute-force check
    (with a pool of layouts too: each environment's grid is its own room's)."""
    from acemsl.demo import goto_command

    cfg = SimConfig(n_envs=8, n_drones=3, image_size=32, room=room, dynamics=dynamics, layout_pool=pool)
    fast, brute = World(cfg, seed=5), World(cfg.model_copy(update={"collision_broadphase": False}), seed=5)
    assert fast.broadphase and not brute.broadphase
    for w in (fast, brute):
        w.reset()
    rng = np.random.default_rng(0)
    half = np.array(fast.room_size) / 2
    goals = rng.uniform(-1, 1, (8, 3, 3)) * (half[0], half[1], 1.6) + (0, 0, 1.5)
    seen = set()
    skipped = 0
    for step in range(160):
        if step % 40 == 0:  # new goals, half of the environments steer at their target
            goals = rng.uniform(-1, 1, (8, 3, 3)) * (half[0] + 1.5, half[1] + 1.5, 1.7) + (0, 0, 1.5)
            goals[::2] = fast.target_pos[::2, None, :]
        cmd = goto_command(fast.dynamics.pos, fast.dynamics.yaw, goals, speed=1.0)
        cmd += rng.normal(0, 0.2, cmd.shape)
        skipped += int((~fast._may_touch(0.1) & fast.active.any(1)).sum())
        a, b = fast.step(cmd), brute.step(cmd)
        for f in ("collided", "contact_category", "contact_geom", "substep"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f"{f} at step {step}")
        np.testing.assert_array_equal(a.contact_pos, b.contact_pos)
        np.testing.assert_array_equal(fast.dynamics.pos, brute.dynamics.pos)
        seen |= {fast.category_name(c) for c in a.contact_category[a.collided]}
        done = np.flatnonzero(~fast.active.all(1)) if step % 10 == 9 else []
        if len(done):
            for w in (fast, brute):
                w.reset(done)
    assert {"wall", "furniture"} <= seen and len(seen) >= 3, seen  # the flights did hit things
    assert skipped > 100  # and the broad phase did skip environments
    np.testing.assert_array_equal(fast.render()["rgb"], brute.render()["rgb"])
    for w in (fast, brute):
        w.close()


def test_closing_one_world_leaves_the_other_worlds_renders_alone():
    """MjrContext.free frees the GL objects of whichever context is current: a world closed (or
    collected) after another world rendered must not free that world's textures and buffers."""
    a = World(SimConfig(n_envs=1, n_drones=1, image_size=32), seed=0)
    b = World(SimConfig(n_envs=1, n_drones=1, image_size=32), seed=1)
    a.reset()
    b.reset()
    a.render()
    before = b.render()["rgb"].copy()  # b's context is current now
    a.close()
    b.light[:] = 0.2 if b.light[0] > 0.5 else 1.0
    after = b.render()["rgb"]
    assert np.abs(after.astype(int) - before).mean() > 1.0  # b still draws its own, changed, scene
