"""The probes of experiments/probes/ that hold logic of their own (loaded by path)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import acemsl

SCRIPTS = Path(__file__).resolve().parents[1] / "experiments" / "probes"
if str(SCRIPTS) not in sys.path:  # the probes import their sibling modules (ridge.py), as when run as scripts
    sys.path.insert(0, str(SCRIPTS))


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_straight_line_oracle_reaches_the_targets_in_plain_view():
    oracle = _load("oracle_approach")
    env = acemsl.make_env({"sim": {"n_envs": 4, "n_drones": 1, "image_size": 16}, "t_max": 120, "epsilon": 0.0,
                           "autoreset": False}, seed=3)
    env.reset(seed=3)
    a = oracle.straight_at_target(env.world, 0.5)
    assert a.shape == (4, 1, 4) and np.all(np.abs(a) <= 1.0)
    np.testing.assert_allclose(np.linalg.norm(a[..., :3], axis=-1), 0.5)  # 0.5 m/s at v_max = 1 m/s
    ends = {}
    for _ in range(120):
        *_, info = env.step(oracle.straight_at_target(env.world, 0.5))
        ends.update({ep["env"]: ep for ep in info["episodes"]})
        if len(ends) == 4:
            break
    # B lies in open space ahead of the start: a straight line gets there, in about 2.4 m / 0.5 m/s
    assert [ends[e]["end"] for e in range(4)] == ["success"] * 4
    assert all(20 <= ends[e]["ttr_steps"] <= 80 for e in range(4))


@pytest.mark.slow
def test_the_feature_probe_reads_features_labels_and_the_aux_head(tmp_path):
    from acemsl.train import resolve_config, train

    from ridge import ridge_fit, ridge_predict

    from acemsl.encoder import r_squared

    probe = _load("probe_features")
    lab = np.array([[0.0, 1.0], [1.0, 3.0], [2.0, 5.0]])
    np.testing.assert_allclose(r_squared(lab, lab), [1.0, 1.0])
    np.testing.assert_allclose(r_squared(np.broadcast_to(lab.mean(0), lab.shape), lab), [0.0, 0.0])
    # a nearly unregularised ridge recovers an exact linear map with its intercept
    X = np.array([[0.0], [1.0], [2.0]])
    np.testing.assert_allclose(ridge_predict(ridge_fit(X, lab, 1e-9), X), lab, atol=1e-6)
    cfg = resolve_config("ppo-aec", "smoke", seed=1, overrides=["ppo.max_steps=128", "ppo.buffer_size=128",
                                                                 "env.t_max=30", "ppo.aux_target.weight=0.5"])
    run = train(cfg, tmp_path / "r", quiet=True)
    F, L, where, P = probe.collect(str(run / "stage1" / "final.pt"), drones=1, envs=2, episodes=2, tdl=0.3, seed=0,
                                   t_max=12)
    assert F.shape == (len(L), cfg.net.memory_size // 2) and P.shape == L.shape == (len(L), 4)
    # one episode per environment, at most 12 steps each, at least its first observation
    assert sorted(set(where.tolist())) == [0, 1] and 2 <= len(L) <= 2 * 12
    np.testing.assert_allclose(np.linalg.norm(L[:, :3], axis=1), 1.0, atol=1e-5)
    assert probe.main([str(run / "stage1" / "final.pt"), "--envs", "2", "--episodes", "2", "--t-max", "6"]) == 0


@pytest.mark.slow
def test_the_encoder_probe_labels_what_the_camera_sees(tmp_path):
    probe = _load("probe_encoder")
    truth = np.array([True, True, False, False, False])
    # 1 of 2 in view found, 2 of 3 not in view found: (1/2 + 2/3) / 2
    assert abs(probe.balanced_accuracy(np.array([True, False, False, True, False]), truth) - 7 / 12) < 1e-12
    images, pixels, centroid, labels, scene, hidden, _ = probe.render_dataset(frames=96, size=36, epsilon=0.0, seed=2, envs=16)
    seen = pixels >= 4
    assert not hidden.any()  # epsilon 0: every target in plain view
    assert images.shape == (96, 3, 36, 36) and images.dtype == np.uint8 and labels.shape == (96, 4)
    assert scene.tolist() == [0] * 64 + [1] * 32  # a new target every 4 batches of poses
    np.testing.assert_allclose(np.linalg.norm(labels[:, :3], axis=1), 1.0, atol=1e-5)
    assert 0 < seen.sum() < 96  # half the poses face the targets in plain view, the others anywhere
    # a target in the camera's segmentation is ahead of the camera, within the field of view
    assert np.all(labels[seen, 0] > 0.5)
    # and where its pixels lie says which way: left in the image (column < 0) is left of the camera
    assert np.all(np.abs(centroid[seen]) <= 1.0) and np.all(centroid[pixels == 0] == 0.0)
    big = (pixels >= 20) & (np.abs(labels[:, 1]) > 0.05)  # clearly in view, clearly off the centre
    assert big.sum() >= 5 and np.all(np.sign(centroid[big, 0]) == -np.sign(labels[big, 1]))
    enc = tmp_path / "enc.pt"
    assert probe.main(["--frames", "160", "--size", "36", "--epochs", "1", "--save", str(enc)]) == 0
    assert probe.main(["--frames", "160", "--size", "36", "--epochs", "0", "--near", "1", "--encoder", str(enc)]) == 0
    with pytest.raises(SystemExit):
        probe.main(["--frames", "160", "--near", "1.5"])


def test_the_encoder_probe_can_put_the_camera_near_hidden_targets():
    probe = _load("probe_encoder")
    _, _, _, labels, _, hidden, _ = probe.render_dataset(frames=64, size=36, epsilon=1.0, seed=4, envs=16, near=1.0, face=1.0)
    assert hidden.all()  # epsilon 1: every target on a spot of C
    dist = labels[:, 3] * 5.0  # metres
    # 0.5-2 m horizontally, at most 0.8 m above or 0.2 m below (or the room's free fallback where none fits)
    assert np.mean((dist >= 0.5) & (dist <= np.hypot(2.0, 0.8) + 1e-6)) > 0.9
    # facing the target: it is ahead of the camera (forward component) in nearly every frame
    assert np.mean(labels[:, 0] > 0.35) > 0.9


def test_the_encoders_frames_can_be_randomised_as_training_sees_them():
    from acemsl.encoder import render_dataset

    plain = render_dataset(frames=32, size=32, epsilon=0.0, seed=5, envs=16)
    rand = render_dataset(frames=32, size=32, epsilon=0.0, seed=5, envs=16,
                          randomise={"camera": "training", "appearance": "training"})
    assert rand[0].shape == plain[0].shape and rand[3].shape == plain[3].shape
    # textures, sensor noise and the codec: many more distinct colours in a frame than the flat-shaded room's
    colours = lambda images: np.mean([len(np.unique(im.reshape(3, -1), axis=1).T) for im in images])  # noqa: E731
    assert colours(rand[0]) > 2 * colours(plain[0])


def test_the_depth_grid_keeps_the_nearest_surface_of_each_cell_clipped_and_in_order():
    from acemsl.config import ConfigError
    from acemsl.encoder import DEPTH_MAX, coarse_depth

    d = np.full((2, 4, 4), 10.0)  # two frames, everything beyond the clip
    d[0, 0, 3] = 0.6  # top row, right column: the top-right cell of a 2x2 grid
    d[0, 3, 0], d[0, 2, 1] = 2.4, 1.2  # bottom-left cell: its nearest is 1.2 m
    d[1] = 1.5
    g = coarse_depth(d, 2)
    assert g.shape == (2, 4) and g.dtype == np.float32
    np.testing.assert_allclose(g[0], [1.0, 0.6 / DEPTH_MAX, 1.2 / DEPTH_MAX, 1.0])  # row-major, top row first
    np.testing.assert_allclose(g[1], 1.5 / DEPTH_MAX)
    assert coarse_depth(d, 1).shape == (2, 1) and np.isclose(coarse_depth(d, 1)[0, 0], 0.6 / DEPTH_MAX)
    with pytest.raises(ConfigError, match="--depth-grid.*3.*4x4"):
        coarse_depth(d, 3)


@pytest.mark.slow
def test_the_encoder_learns_the_depth_of_the_room_as_well_as_the_target():
    import torch

    from acemsl.encoder import pretrain_encoder, render_dataset

    *_, depth = render_dataset(frames=32, size=32, epsilon=0.0, seed=5, envs=16, depth_grid=4)
    assert depth.shape == (32, 16) and (depth >= 0).all() and (depth <= 1).all()
    # walls and furniture are nearer than 3 m somewhere in almost every frame of a 5x5x3 room, and the
    # nearest surface differs from frame to frame
    assert np.mean(depth.min(1) < 1.0) > 0.9 and depth.std(0).mean() > 0.05
    assert render_dataset(frames=16, size=32, epsilon=0.0, seed=5, envs=16)[6].shape == (16, 0)
    enc, rep = pretrain_encoder(size=36, frames=640, epochs=20, seed=1, depth_grid=4, log=lambda *_: None)
    assert rep.depth_grid == 4 and rep.depth_r2 > 0.15  # better than the cells' mean on held-out scenes (0.33 here)
    assert any("depth on a 4x4 grid" in line for line in rep.lines())
    assert enc(torch.zeros(1, 3, 36, 36, dtype=torch.uint8)).shape == (1, 512)


@pytest.mark.slow
def test_encoder_pretraining_resumes_where_it_stopped_with_the_same_result(tmp_path):
    import torch

    from acemsl.config import ConfigError
    from acemsl.encoder import pretrain_encoder, render_dataset, train_encoder

    images, pixels, _, labels, _, _, depth = render_dataset(frames=64, size=36, epsilon=0.0, seed=3, envs=16, depth_grid=2)
    args = (images, pixels >= 4, labels[:, 1:].astype(np.float32), np.ones(64, bool), 36)
    whole, _ = train_encoder(*args, epochs=3, seed=1, batch=16, depth=depth)
    ck, logs = tmp_path / "training.pt", []
    train_encoder(*args, epochs=2, seed=1, batch=16, depth=depth, checkpoint=ck)  # stopped after epoch 2
    resumed, _ = train_encoder(*args, epochs=3, seed=1, batch=16, depth=depth, checkpoint=ck, log=logs.append)
    assert "resumed after epoch 2 of 3" in logs
    for (k, a), b in zip(whole.state_dict().items(), resumed.state_dict().values()):
        torch.testing.assert_close(a, b, msg=k)
    # the whole command: frames kept per layout, and a second call renders and trains nothing
    work, logs = tmp_path / "work", []
    first, _ = pretrain_encoder(size=36, frames=320, epochs=1, seed=1, layout_seeds=(0, 1), work_dir=work, log=logs.append)
    assert sorted(p.name for p in work.iterdir()) == ["arguments.json", "frames_000.npz", "frames_001.npz", "training.pt"]
    logs.clear()
    again, _ = pretrain_encoder(size=36, frames=320, epochs=1, seed=1, layout_seeds=(0, 1), work_dir=work, log=logs.append)
    assert not any("rendered" in line for line in logs)
    for a, b in zip(first.state_dict().values(), again.state_dict().values()):
        assert torch.equal(a, b)
    with pytest.raises(ConfigError, match=f"{work}: holds the work of a pretraining with other arguments"):
        pretrain_encoder(size=36, frames=320, epochs=2, seed=1, layout_seeds=(0, 1), work_dir=work)


class _Fixed:
    """A policy that gives every drone the same normalised action ``act``, whatever it sees."""

    mode, image_size, vector_size, name = "scripted", 16, 17, "fixed"

    def __init__(self, act):
        self.act = np.asarray(act, np.float32)

    def initial_memory(self, batch):
        return np.zeros((batch, 1), np.float32)

    def __call__(self, image, vector, memory):
        return np.tile(self.act, (len(image), 1)), memory


def test_the_crash_probe_counts_what_the_drones_hit():
    crashes = _load("crashes")
    res = crashes.crash_counts(lambda: _Fixed([0.0, 0.0, -1.0, 0.0]), 2, 0.5, 4, [0], "5x5x3", 0)  # down into the floor
    assert res["plain"]["episodes"] + res["hidden"]["episodes"] == 4
    for o in res.values():  # both drones of every episode end on the floor, descending, within 10 s
        if o["episodes"]:
            assert o["hit"] == {"floor": 2 * o["episodes"]} and o["early"] == o["episodes"]
            assert len(o["steps"]) == len(o["z"]) == 2 * o["episodes"] and all(o["down"])
            assert max(o["z"]) < 0.2


def test_the_depth_shield_slows_only_forward_flight_toward_a_near_surface():
    shield_mod = _load("depth_shield")
    import torch

    from acemsl.nn import NatureCNN

    enc = NatureCNN(36)
    head = torch.nn.Linear(512, 20)
    with torch.no_grad():
        head.weight.zero_()
        head.bias.fill_(1.0)  # 3 m everywhere ...
    constant = _Fixed([0.8, 0.3, -0.2, 0.1])
    shield = shield_mod.Shielded(constant, enc, head, stop=0.4, slow=0.9)
    img = np.zeros((2, 3, 36, 36), np.uint8)
    np.testing.assert_allclose(shield(img, None, None)[0], constant(img, None, None)[0])
    with torch.no_grad():
        head.bias[4 + 5] = 0.65 / 3.0  # ... but 0.65 m in one central cell: half speed ahead
    act = shield(img, None, None)[0]
    np.testing.assert_allclose(act[:, 0], 0.4, atol=1e-5)
    np.testing.assert_allclose(act[:, 1:], [[0.3, -0.2, 0.1]] * 2, atol=1e-6)
    with torch.no_grad():
        head.bias[4 + 5] = 0.2 / 3.0  # nearer than stop: no forward flight; backward flight is let through
    assert np.all(shield(img, None, None)[0][:, 0] == 0.0)
    shield.policy = lambda image, vector, memory: (np.array([[-0.5, 0, 0, 0]] * 2, np.float32), memory)
    assert np.all(shield(img, None, None)[0][:, 0] == -0.5)


def test_the_map_shield_stops_a_dive_into_the_floor_and_lets_level_flight_through():
    shield_mod = _load("map_shield")
    env = acemsl.make_env({"sim": {"n_envs": 2, "n_drones": 1, "image_size": 16}, "epsilon": 0.0, "autoreset": False}, seed=0)
    env.reset(seed=0)
    shield = shield_mod.MapShielded(_Fixed([0.3, 0.0, -1.0, 0.2]), ahead=0.3, voxel=0.1)
    shield.start(env, np.arange(2))
    w = env.world
    # drone 0 at 1 m (the dive is free for 0.3 s), drone 1 at 0.2 m (the floor is within 0.3 s)
    w.place_drones(np.array([[[-1.5, 0.0, 1.0]], [[-1.5, 0.0, 0.2]]]), np.zeros((2, 1)))
    act = shield(np.zeros((2, 3, 16, 16), np.uint8), None, None)[0]
    np.testing.assert_allclose(act[0], [0.3, 0.0, -1.0, 0.2])
    np.testing.assert_allclose(act[1], [0.3, 0.0, 0.0, 0.2])  # the descent dropped, the rest kept
    crashes, img = 0, np.zeros((2, 3, 16, 16), np.uint8)  # the policy does not look at its images
    for _ in range(30):  # 3 s of the dive with the shield on: neither drone reaches the floor
        *_, info = env.step(shield(img, None, None)[0].reshape(2, 1, 4))
        crashes += int(np.asarray(info["crashed"]).sum())
    assert crashes == 0
    env.close()


def test_the_crash_probe_says_where_the_contact_was():
    crashes = _load("crashes")
    res = crashes.crash_counts(lambda: _Fixed([0.0, 0.0, -1.0, 0.0]), 1, 0.5, 2, [0], "5x5x3", 0)  # straight down
    below = [b for o in res.values() for b in o["below"]]
    ahead = [a for o in res.values() for a in o["ahead"]]
    assert len(below) == 2 and all(below) and not any(ahead)


def test_the_tof_shield_stops_a_descent_only_where_the_ranger_reads_little():
    shield_mod = _load("tof_shield")
    env = acemsl.make_env({"sim": {"n_envs": 2, "n_drones": 1, "image_size": 16}, "epsilon": 0.0, "autoreset": False}, seed=0)
    env.reset(seed=0)
    shield = shield_mod.TofShielded(_Fixed([0.3, 0.0, -1.0, 0.2]), clearance=0.3)
    shield.start(env, np.arange(2))
    # drone 0 at 1 m over the floor, drone 1 at 0.2 m over it
    env.world.place_drones(np.array([[[-1.5, 0.0, 1.0]], [[-1.5, 0.0, 0.2]]]), np.zeros((2, 1)))
    img = np.zeros((2, 3, 16, 16), np.uint8)
    act = shield(img, None, None)[0]
    np.testing.assert_allclose(act[0], [0.3, 0.0, -1.0, 0.2])
    np.testing.assert_allclose(act[1], [0.3, 0.0, 0.0, 0.2])
    shield.policy = _Fixed([0.0, 0.0, 0.5, 0.0])  # a climb is let through
    np.testing.assert_allclose(shield(img, None, None)[0][:, 2], 0.5)
    env.close()


def test_the_reach_probe_counts_spots_left_without_a_reach_point():
    probe = _load("reach_margin")
    spots, none_at_default = probe.unreached(0, 0.02)
    _, none_wide = probe.unreached(0, 0.3)
    assert spots == 9 and none_wide > none_at_default  # the base room's 9 spots; a wide berth leaves some out
