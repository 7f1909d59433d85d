"""The room's appearance per episode (acemsl.sim.appearance, SimConfig.randomise.appearance)."""

from __future__ import annotations

import numpy as np
import pytest

from acemsl.config import AppearanceRandomiseConfig, ConfigError, SimConfig, validate
from acemsl.sim import World
from acemsl.sim.appearance import (
    HELD_OUT_APPEARANCE,
    HELD_OUT_TEXTURE_FAMILIES,
    N_TEXTURES,
    SCALE_DRAWS,
    TRAINING_APPEARANCE,
    TRAINING_TEXTURE_FAMILIES,
    VARIANTS,
    WIDE_TEXTURE_FAMILIES,
    _LUMA,
    rgb_to_hsv,
    hsv_to_rgb,
    texture_bank,
)
from acemsl.sim.model import CATEGORY, build_model, merged_mesh, planar_texcoords
from acemsl.sim.scene import Box, base_layout


def _world(appearance: dict | None, E: int = 3, N: int = 2, size: int = 32, seed: int = 0, **sim) -> World:
    cfg = {"n_envs": E, "n_drones": N, "image_size": size, **sim}
    if appearance is not None:
        cfg["randomise"] = {"appearance": appearance}
    return World(validate(SimConfig, cfg), seed=seed)


def _paper_draws(w: World) -> tuple:
    return (w.light.copy(), w.target_pos.copy(), w.target_yaw.copy(), w.target_edge.copy(), w.start_pos.copy(),
            w.start_yaw.copy())


def _fly(w: World, steps: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    frames = []
    for _ in range(steps):
        w.step(rng.uniform(-0.3, 0.3, (w.E, w.N, 4)))
        frames.append(w.render()["rgb"])
    return frames


def _same_view(w: World) -> np.ndarray:
    """Every environment's drones and target at the same poses and light: frames that differ only
    by the appearance."""
    w.light[:] = 1.0
    for e in range(w.E):
        w.set_target(e, w.target_pos[0], float(w.target_yaw[0]), float(w.target_edge[0]))
    w.place_drones(np.broadcast_to(w.start_pos[0], (w.E, w.N, 3)), np.broadcast_to(w.start_yaw[0], (w.E, w.N)))
    return w.render()["rgb"]


# ------------------------------------------------------------------ off: the paper's world


def test_off_by_default_draws_nothing_and_changes_no_model():
    assert not AppearanceRandomiseConfig().enabled
    w = _world(None)
    w.reset()
    assert w.appearance is None and w.model.ntex == 1  # the target's tags only: no texture bank
    for m in w.models:
        np.testing.assert_array_equal(m.geom_rgba, w.model.geom_rgba)
        np.testing.assert_array_equal(m.geom_matid, w.model.geom_matid)
        np.testing.assert_array_equal(m.light_diffuse, w.model.light_diffuse)
        np.testing.assert_array_equal(m.light_dir, w.model.light_dir)


def test_the_papers_draws_are_the_same_with_it_on():
    off, on = _world(None, seed=4), _world(TRAINING_APPEARANCE, seed=4)
    for ids in (None, [1], [0, 2]):
        off.reset(ids, hidden=True)
        on.reset(ids, hidden=True)
        for a, b in zip(_paper_draws(off), _paper_draws(on)):
            np.testing.assert_array_equal(a, b)
        off.rng, on.rng = np.random.default_rng(len(ids or [])), np.random.default_rng(len(ids or []))  # realign streams


def test_the_texture_bank_alone_changes_no_frame():
    plain = _world(None, seed=2)
    banked = _world({"texture": 1.0}, seed=2)
    assert banked.model.ntex == 1 + N_TEXTURES and banked.model.nmeshtexcoord > 0
    banked.appearance = None  # the bank and the meshes' texture coordinates, no surface textured
    plain.reset()
    banked.reset()
    for a, b in zip(_fly(plain), _fly(banked)):
        np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------ on


def test_frames_differ_between_environments_and_episodes_and_repeat_with_the_seed():
    w = _world(TRAINING_APPEARANCE, E=4, seed=7)
    w.reset()
    first = _same_view(w)
    for i in range(w.E):
        for j in range(i):
            assert np.abs(first[i].astype(int) - first[j]).mean() > 1.0, (i, j)
    plain = _world(None, E=4, seed=7)
    plain.reset()
    flat = _same_view(plain)
    assert np.abs(flat[1].astype(int) - flat[0]).max() == 0  # without it the views are the same
    w.reset([2])
    again = _same_view(w)
    assert np.abs(again[2].astype(int) - first[2]).mean() > 1.0  # a new episode, a new room
    np.testing.assert_array_equal(again[[0, 1, 3]], first[[0, 1, 3]])
    twin = _world(TRAINING_APPEARANCE, E=4, seed=7)
    twin.reset()
    np.testing.assert_array_equal(_same_view(twin), first)


@pytest.mark.slow
def test_every_setting_changes_the_frames():
    base = _world(None, E=2, seed=3, light_intensity=(1.0, 1.0))
    base.reset()
    ref = _same_view(base)
    for setting in ({"hue_shift_deg": (20.0, 40.0)}, {"random_colour": 1.0}, {"texture": 1.0},
                    {"target_saturation": (0.6, 0.8)}, {"light_yaw_deg": (30.0, 60.0)},
                    {"light_warmth_stops": (0.5, 0.8)}, {"light_intensity_stops": (0.5, 0.8)}):
        w = _world(setting, E=2, seed=3, light_intensity=(1.0, 1.0))
        w.reset()
        img = _same_view(w)
        assert np.abs(img.astype(int) - ref).max() > 10, setting


def test_the_targets_tint_colours_its_white_and_keeps_its_tags_readable():
    from tag_detect import detect_tags  # tests/tag_detect.py

    def view(appearance):
        w = _world(appearance, E=1, N=1, size=224, seed=0, light_intensity=(1.0, 1.0))
        w.reset()
        c = np.asarray(w.layout.sphere_center)  # in the open
        w.set_target(0, c, 0.0, 0.3)
        w.place_drones(np.array([[c - (0.9, 0.0, 0.0)]]), np.zeros((1, 1)))
        return w, w.render()["rgb"][0, 0]

    w, img = view({"target_saturation": (0.5, 0.5), "target_value": (0.9, 0.9)})
    tint = w.appearance.params["target_rgba"][0]
    assert rgb_to_hsv(tint[:3])[1] == pytest.approx(0.5) and rgb_to_hsv(tint[:3])[2] == pytest.approx(0.9)
    _, plain = view(None)
    for im, lo, hi in ((img, 0.3, 1.0), (plain, 0.0, 0.1)):
        centre = im[62:162, 62:162].reshape(-1, 3).astype(float) / 255
        bright = centre[centre.sum(1) >= np.quantile(centre.sum(1), 0.8)]  # the tags' white
        sat = rgb_to_hsv(bright)[:, 1]
        assert lo <= np.median(sat) <= hi
        assert detect_tags(im), "no tag found on the target"


def test_colours_stay_in_their_ranges():
    cfg = {"surfaces": ("wall", "furniture"), "hue_shift_deg": (10.0, 20.0), "saturation_stops": (0.2, 0.4),
           "value_stops": (0.1, 0.3), "target_saturation": (0.2, 0.4), "target_value": (0.6, 0.8),
           "light_yaw_deg": (10.0, 30.0), "light_elevation_deg": (5.0, 10.0), "light_warmth_stops": (0.2, 0.5),
           "light_intensity_stops": (0.1, 0.2)}
    w = _world(cfg, E=6, seed=1)
    ix, app = w.index, w.appearance
    kinds = ix.surface_kind
    on = np.isin(kinds, [CATEGORY["wall"], CATEGORY["furniture"]])
    h0, s0, v0 = rgb_to_hsv(ix.surface_rgba[:, :3]).T
    d0 = w.model.light_dir
    for _ in range(5):
        w.reset()
        p = app.params
        for e, m in enumerate(w.models):  # what was drawn is what the renderer reads
            f32 = np.float32
            np.testing.assert_array_equal(m.geom_rgba[ix.surface_geom], p["surface_rgba"][e][ix.surface_of_geom].astype(f32))
            np.testing.assert_array_equal(m.light_diffuse, p["light_diffuse"][e].astype(f32))
        rgba = p["surface_rgba"]
        np.testing.assert_array_equal(rgba[:, ~on], np.broadcast_to(ix.surface_rgba[~on], rgba[:, ~on].shape))
        h, s, v = np.moveaxis(rgb_to_hsv(rgba[:, on, :3]), -1, 0)
        grey = s0[on] == 0  # black: no hue, no saturation to change
        assert 0 < grey.sum() < 3 and np.all(s[:, grey] == 0)
        dh = 360.0 * np.abs((h - h0[on] + 0.5) % 1.0 - 0.5)
        assert np.all((dh[:, ~grey] > 10 - 1e-6) & (dh[:, ~grey] < 20 + 1e-6))
        for got, base, lo, hi in ((s[:, ~grey], s0[on][~grey], 0.2, 0.4), (v, v0[on], 0.1, 0.3)):
            stops = np.abs(np.log2(got / base))
            free = got < 1.0 - 1e-9  # not clipped at 1
            assert np.all(stops[free] > lo - 1e-6) and np.all(stops[free] < hi + 1e-6)
            assert free.mean() > 0.5
        th, ts, tv = rgb_to_hsv(p["target_rgba"][:, :3]).T
        assert np.all((ts >= 0.2 - 1e-9) & (ts <= 0.4 + 1e-9) & (tv >= 0.6 - 1e-9) & (tv <= 0.8 + 1e-9))
        dirs = p["light_dir"]
        az = np.degrees(np.abs((np.arctan2(dirs[..., 1], dirs[..., 0]) - np.arctan2(d0[:, 1], d0[:, 0]) + np.pi)
                               % (2 * np.pi) - np.pi))
        assert np.all((az > 10 - 1e-6) & (az < 30 + 1e-6))
        elev = np.degrees(np.arcsin(-dirs[..., 2]))
        assert np.all((elev >= 10 - 1e-6) & (elev <= 90 + 1e-6))
        lum = p["light_diffuse"] @ _LUMA / (w.model.light_diffuse @ _LUMA)  # the intensity factor alone
        stops = np.abs(np.log2(lum))
        assert np.all((stops > 0.1 - 1e-6) & (stops < 0.2 + 1e-6))
        rb = np.abs(np.log2(p["light_diffuse"][..., 0] / p["light_diffuse"][..., 2]))  # warmth: red over blue
        assert np.all((rb > 0.2 - 1e-6) & (rb < 0.5 + 1e-6))


def test_random_colours_stay_in_their_ranges():
    w = _world({"random_colour": 1.0, "random_saturation": (0.3, 0.5), "random_value": (0.4, 0.6)}, E=4, seed=2)
    for _ in range(3):
        w.reset()
        _, s, v = np.moveaxis(rgb_to_hsv(w.appearance.params["surface_rgba"][..., :3]), -1, 0)
        assert np.all((s >= 0.3 - 1e-9) & (s <= 0.5 + 1e-9) & (v >= 0.4 - 1e-9) & (v <= 0.6 + 1e-9))


def test_hsv_round_trip():
    rgb = np.random.default_rng(0).random((100, 3))
    np.testing.assert_allclose(hsv_to_rgb(rgb_to_hsv(rgb)), rgb, atol=1e-12)
    np.testing.assert_allclose(rgb_to_hsv(np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 0.0]])), [[0, 1, 1], [1 / 3, 1, 0.5]])


# ------------------------------------------------------------------ textures


def test_held_out_families_are_never_drawn_by_the_training_ranges():
    bank = {t.name: t.family for t in texture_bank()}
    for ranges, families in ((TRAINING_APPEARANCE, TRAINING_TEXTURE_FAMILIES), (HELD_OUT_APPEARANCE, HELD_OUT_TEXTURE_FAMILIES),
                             ("training-wide", TRAINING_TEXTURE_FAMILIES + WIDE_TEXTURE_FAMILIES)):
        w = _world(ranges, E=4, seed=0)
        seen = set()
        for _ in range(8):
            w.reset()
            seen |= {bank[n] for n in w.appearance.textures_in_use()}
            mats = np.unique(np.concatenate([m.geom_matid[w.index.surface_geom] for m in w.models]))
            names = {w.model.material(int(i)).name for i in mats if i >= 0}
            assert {bank[n] for n in names} <= set(families)
        assert seen == set(families)  # every family of the set comes up
    assert not (set(TRAINING_TEXTURE_FAMILIES) | set(WIDE_TEXTURE_FAMILIES)) & set(HELD_OUT_TEXTURE_FAMILIES)
    assert AppearanceRandomiseConfig().texture_families == TRAINING_TEXTURE_FAMILIES
    wide = AppearanceRandomiseConfig.model_validate("training-wide")
    assert wide.model_dump() == AppearanceRandomiseConfig(**{**TRAINING_APPEARANCE, "texture_families":
                                                             TRAINING_TEXTURE_FAMILIES + WIDE_TEXTURE_FAMILIES}).model_dump()


def test_the_wide_bank_leaves_earlier_episodes_as_they_were():
    """Textures past SCALE_DRAWS reuse the scale draw of texture i % SCALE_DRAWS, so the stream of draws
    (and with it every episode of a set that draws from the first families) does not depend on the bank's size;
    a state saved with the first SCALE_DRAWS textures restores the same draws."""
    w = _world({**TRAINING_APPEARANCE, "texture_scale_stops": (0.2, 1.0)}, E=4, seed=5)
    period = np.array([t.period for t in texture_bank()])
    for _ in range(3):
        w.reset()
        scale = 1.0 / (w.appearance.params["texrepeat"] * period)
        np.testing.assert_allclose(scale, np.tile(scale[:, :SCALE_DRAWS], (1, 2))[:, :N_TEXTURES])
        assert len(np.unique(scale[0, :SCALE_DRAWS].round(9))) == SCALE_DRAWS  # the first textures' draws differ
    state = w.appearance.get_state()
    legacy = {**state, "texrepeat": state["texrepeat"][:, :SCALE_DRAWS]}
    w.reset()
    w.appearance.set_state(legacy, w.models)
    for k, v in state.items():
        np.testing.assert_allclose(w.appearance.params[k], v)
    with pytest.raises(ValueError, match="texrepeat has 3 textures"):
        w.appearance.set_state({"texrepeat": state["texrepeat"][:, :3]}, w.models)


def test_held_out_ranges_lie_beyond_the_training_ranges():
    AppearanceRandomiseConfig(**TRAINING_APPEARANCE)
    AppearanceRandomiseConfig(**HELD_OUT_APPEARANCE)
    for k, v in HELD_OUT_APPEARANCE.items():
        if k == "target_value":  # darker than training's
            assert v[1] <= TRAINING_APPEARANCE[k][0]
        elif isinstance(v, tuple) and isinstance(v[0], float):
            assert v[0] >= TRAINING_APPEARANCE[k][1], k


def test_texture_shares_and_scales():
    w = _world({"texture": 0.5, "texture_scale_stops": (0.5, 1.0), "surfaces": ("floor", "furniture")}, E=8, seed=3)
    shares = []
    period = np.array([t.period for t in texture_bank()])
    for _ in range(4):
        w.reset()
        p = w.appearance.params
        kinds = w.index.surface_kind
        textured = p["surface_material"] >= 0
        assert not textured[:, (kinds == CATEGORY["wall"]) | (kinds == CATEGORY["ceiling"])].any()
        shares.append(textured[:, kinds == CATEGORY["furniture"]].mean())
        stops = np.abs(np.log2(1.0 / (p["texrepeat"] * period)))
        assert np.all((stops > 0.5 - 1e-9) & (stops < 1.0 + 1e-9))
        for e, m in enumerate(w.models):
            np.testing.assert_allclose(m.mat_texrepeat[w.index.texture_material], np.repeat(p["texrepeat"][e][:, None], 2, 1),
                                       rtol=1e-6)
    assert 0.3 < np.mean(shares) < 0.7


def test_texture_bank_is_fixed_small_and_seamless():
    bank = texture_bank()
    assert len(bank) == N_TEXTURES == VARIANTS * (len(TRAINING_TEXTURE_FAMILIES) + len(WIDE_TEXTURE_FAMILIES)
                                                  + len(HELD_OUT_TEXTURE_FAMILIES))
    assert [t.family for t in bank[:SCALE_DRAWS:VARIANTS]] == [*TRAINING_TEXTURE_FAMILIES, *HELD_OUT_TEXTURE_FAMILIES]
    assert len({t.name for t in bank}) == len(bank)
    texture_bank.cache_clear()
    again = texture_bank()
    for a, b in zip(bank, again):
        assert a.image.shape == (128, 128, 3) and a.image.dtype == np.uint8
        np.testing.assert_array_equal(a.image, b.image)
    assert sum(t.image.nbytes for t in bank) < 2**22
    for t in bank:  # periodic: the seam between the last and the first row (column) is like a pair of neighbours
        img = t.image.astype(float)
        for axis in (0, 1):
            lines = np.abs(np.diff(img, axis=axis)).mean(axis=(1 - axis, 2))  # mean change across each pair of lines
            seam = np.abs(img.take(0, axis) - img.take(-1, axis)).mean()
            assert seam <= lines.max() + 1.0, (t.name, axis, seam, lines.max())
    paint = next(t for t in bank if t.family == "paint").image
    shifted = paint[:100].astype(float)  # a piece that does not repeat fails the test
    lines = np.abs(np.diff(shifted, axis=0)).mean(axis=(1, 2))
    assert np.abs(shifted[0] - shifted[-1]).mean() > lines.max() + 1.0


def test_planar_texcoords_are_metres_along_the_faces():
    b = Box((1.0, 2.0, 0.5), (0.3, 0.2, 0.5), (1, 1, 1, 1), yaw=0.7)
    v, _, _ = merged_mesh([b])
    uv = planar_texcoords([b])
    assert uv.shape == (len(v), 2)
    for f in range(6):  # every face: the uv distances between its corners are their distances in metres
        q, t = v[4 * f:4 * f + 4], uv[4 * f:4 * f + 4]
        dq = np.linalg.norm(q[:, None] - q[None], axis=-1)
        dt = np.linalg.norm(t[:, None] - t[None], axis=-1)
        np.testing.assert_allclose(dt, dq, atol=1e-9)
    side = uv[0:4]  # the -x face: horizontal along the box's y axis, then up
    np.testing.assert_allclose(np.ptp(side, 0), [0.4, 1.0], atol=1e-9)


def test_surfaces_are_keyed_by_kind_and_colour_not_geom_order():
    lay = base_layout()
    for merge in ("colour", "none"):
        model, ix = build_model(lay, 2, merge_static=merge)
        kinds = list(ix.surface_kind)
        for k in ("wall", "floor", "ceiling"):
            assert kinds.count(CATEGORY[k]) == 1
        furniture_colours = {tuple(round(c, 4) for c in b.rgba) for b in lay.furniture_boxes()}
        assert kinds.count(CATEGORY["furniture"]) == len(furniture_colours)
        np.testing.assert_allclose(ix.surface_rgba[ix.surface_of_geom], model.geom_rgba[ix.surface_geom], atol=1e-6)
        assert len(set(ix.surface_geom)) == len(ix.surface_geom)
        assert np.all(model.geom_group[ix.surface_geom] != 3)  # the geoms that are drawn
    assert len(build_model(lay, 2)[1].surface_geom) == build_model(lay, 2)[1].n_visual_meshes


# ------------------------------------------------------------------ snapshots


def test_get_state_set_state_gives_the_same_frames():
    a = _world(TRAINING_APPEARANCE, E=3, seed=5)
    a.reset()
    _fly(a, 2)
    snap = a.get_state()
    now = a.render()["rgb"]
    a.reset([1])
    later = _fly(a, 2)
    b = _world(TRAINING_APPEARANCE, E=3, seed=99)
    b.reset()
    b.set_state(snap)
    np.testing.assert_array_equal(b.render()["rgb"], now)
    b.reset([1])
    for x, y in zip(later, _fly(b, 2)):
        np.testing.assert_array_equal(x, y)


# ------------------------------------------------------------------ configuration


@pytest.mark.parametrize(
    "appearance,expect",
    [
        ({"texture_families": ["wood", "lava"]}, r"randomise.appearance.texture_families.1: .*'wood'"),
        ({"texture_families": []}, r"randomise.appearance.texture_families: "),
        ({"texture_families": ["wood", "wood"]}, r"randomise.appearance.texture_families: .*repeat"),
        ({"hue_shift_deg": (30.0, 10.0)}, r"randomise.appearance.hue_shift_deg: .*min <= max"),
        ({"value_stops": (0.0, 9.0)}, r"randomise.appearance.value_stops: .*<= 4.0"),
        ({"texture": 1.5}, r"randomise.appearance.texture: .*\[0.0, 1.0\].*got 1.5"),
        ({"surfaces": ["walls"]}, r"randomise.appearance.surfaces.0: .*'wall'"),
        ({"hue": 3}, r"randomise.appearance.hue: unknown field \(known fields: .*hue_shift_deg"),
    ],
)
def test_config_errors_name_the_field(appearance, expect):
    with pytest.raises(ConfigError, match=expect):
        validate(SimConfig, {"randomise": {"appearance": appearance}})


def test_the_warp_backend_refuses_it_by_name():
    with pytest.raises(ConfigError, match=r"randomise.appearance"):
        validate(SimConfig, {"backend": "warp", "randomise": {"appearance": {"texture": 0.5}}})
    validate(SimConfig, {"backend": "warp", "randomise": {"appearance": {"texture_families": ["brick"]}}})  # off: fine


def test_enabled_flags():
    assert AppearanceRandomiseConfig(texture=0.1).enabled
    assert AppearanceRandomiseConfig(light_yaw_deg=(0.0, 5.0)).enabled
    assert AppearanceRandomiseConfig(target_value=(0.9, 1.0)).enabled
    assert not AppearanceRandomiseConfig(surfaces=(), hue_shift_deg=(0.0, 10.0)).enabled
    assert not AppearanceRandomiseConfig(texture_families=HELD_OUT_TEXTURE_FAMILIES).enabled


# ------------------------------------------------------------------ the robustness table


def test_appearance_sets_are_valid_and_held_out_ones_lie_beyond_training():
    from acemsl.robustness import APPEARANCE_SETS, DEFAULT_SETS, SETS

    assert set(SETS) <= set(DEFAULT_SETS) and set(APPEARANCE_SETS) <= set(DEFAULT_SETS)
    assert not set(SETS) & set(APPEARANCE_SETS)
    for name, (appearance, held_out, _) in APPEARANCE_SETS.items():
        cfg = AppearanceRandomiseConfig(**appearance)
        assert cfg.enabled, name
        if held_out:
            if cfg.textures:
                assert not set(cfg.texture_families) & set(TRAINING_TEXTURE_FAMILIES), name
            for k, v in appearance.items():
                if k in TRAINING_APPEARANCE and isinstance(v, tuple) and isinstance(v[0], float):
                    train = TRAINING_APPEARANCE[k]
                    assert (v[1] <= train[0]) if k == "target_value" else (v[0] >= train[1]), (name, k)


def test_robustness_command_runs_appearance_sets_on_the_same_episodes(tmp_path):
    import json

    from acemsl.cli import main

    out = tmp_path / "rb"
    rc = main(["robustness", "acemsl/models/acemsl-2drones.onnx", "--drones", "2", "--episodes", "2", "--envs", "2",
               "--t-max", "10", "--sets", "none", "textures-held-out", "--out", str(out), "--quiet"])
    assert rc == 0
    rows = json.loads((out / "robustness.json").read_text())
    assert [r["set"] for r in rows] == ["none", "textures-held-out"]
    assert all(r["same_targets"] for r in rows)
    assert rows[1]["appearance"]["texture_families"] == list(HELD_OUT_TEXTURE_FAMILIES) and rows[1]["held_out"]
    assert "| textures-held-out | yes |" in (out / "robustness.md").read_text()
