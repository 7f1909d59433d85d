"""The MuJoCo Warp backend (``SimConfig.backend = "warp"``) against the CPU backend, on Warp's CPU device.

Same drone poses: segmentation agrees on >= 95 % of pixels, depth within a few centimetres where both
see the same object; same commands: the same trajectories and collision reports; the environment,
PPO training and its resume work on top. Needs the ``gpu`` extra (part of ``test``): without it these
tests fail, they are not skipped. The first run compiles Warp's kernels (about a minute), cached after.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from acemsl.config import SimConfig
from acemsl.env.cts import make_env
from acemsl.sim.model import CATEGORY
from tag_detect import detect_tags  # tests/tag_detect.py
from acemsl.sim.warp import require_warp
from acemsl.sim.warp.world import WarpWorld
from acemsl.sim.world import World

require_warp()  # an ImportError here says how to install the gpu extra


def _pair(**kw) -> tuple[World, WarpWorld]:
    cfg = SimConfig(collision_broadphase=False, **kw)
    a, b = World(cfg, seed=1), WarpWorld(cfg, seed=1, device="cpu")
    a.reset()
    b.reset()
    return a, b


def _free_poses(w: World, rng, E: int, N: int):
    """Random drone positions in free space and random headings."""
    W, L, H = w.layout.size
    pos = np.zeros((E, N, 3))
    for e in range(E):
        for n in range(N):
            while True:
                p = rng.uniform((-W / 2 + 0.3, -L / 2 + 0.3, 0.3), (W / 2 - 0.3, L / 2 - 0.3, H - 0.3))
                if not w.near_static(p[None])[0]:
                    break
            pos[e, n] = p
    return pos, rng.uniform(-math.pi, math.pi, (E, N))


def _compare_images(a: World, b: WarpWorld):
    oa = a.render(depth=True, segmentation=True)
    ob = b.render(depth=True, segmentation=True)
    sa, sb = oa["segmentation"], ob["segmentation"].numpy()
    agree = (sa == sb).mean()
    same = (sa == sb) & (sa >= 0)
    err = np.abs(oa["depth"] - ob["depth"].numpy())[same]
    return agree, err, oa, ob


@pytest.fixture(scope="module")
def pair64():
    return _pair(n_envs=4, n_drones=2, image_size=64, render_depth=True, render_segmentation=True)


def test_segmentation_and_depth_agree_with_the_cpu_backend(pair64):
    a, b = pair64
    rng = np.random.default_rng(0)
    for trial in range(3):
        pos, yaw = _free_poses(a, rng, a.E, a.N)
        if trial == 0:  # environment 0: drone 0 looks at its target from 1 m, drone 1 beside it
            t = a.target_pos[0]
            pos[0, 0] = t - (1.0, 0.0, 0.0)
            pos[0, 1] = t - (0.8, 0.5, 0.0)
            yaw[0] = (0.0, 0.0)
        a.place_drones(pos, yaw)
        b.place_drones(pos, yaw)
        agree, err, oa, ob = _compare_images(a, b)
        assert agree >= 0.95, (trial, agree)
        assert np.percentile(err, 99) < 0.01 and err.max() < 0.05, (trial, err.max())
        if trial == 0:
            tgt = oa["segmentation"][0, 0] == a.index.target_geom
            assert tgt.sum() > 20 and (ob["segmentation"][0, 0].numpy() == a.index.target_geom).sum() > 20
    # RGB: the same scene under the same light
    diff = np.abs(oa["rgb"].astype(int) - ob["rgb"].numpy().astype(int))
    assert np.median(diff) <= 2 and diff.mean() < 8


def test_tilted_cameras_and_light_intensity_agree():
    a, b = _pair(n_envs=2, n_drones=2, image_size=48, dynamics="quadrotor", light_intensity=(0.3, 1.0))
    rng = np.random.default_rng(3)
    pos, yaw = _free_poses(a, rng, 2, 2)
    axis = rng.normal(size=(2, 2, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    ang = rng.uniform(0.2, 0.5, (2, 2, 1))
    tilt = np.concatenate([np.cos(ang / 2), np.sin(ang / 2) * axis], -1)
    turn = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], -1)
    from acemsl.sim.dynamics import quat_multiply

    q = quat_multiply(turn, tilt)
    for w in (a, b):
        w.place_drones(pos, yaw)
        w.dynamics.set_state(pos=pos, vel=np.zeros_like(pos), quat=q, omega=np.zeros_like(pos))
        w._sync(None)
    agree, err, oa, ob = _compare_images(a, b)
    assert agree >= 0.95 and err.max() < 0.05
    diff = np.abs(oa["rgb"].astype(int) - ob["rgb"].numpy().astype(int))
    assert np.median(diff) <= 2 and diff.mean() < 8  # the light intensity I_v of each environment is applied


@pytest.mark.parametrize("size", [224])
def test_apriltag_id_is_read_in_a_close_up(size):
    w = WarpWorld(SimConfig(n_envs=1, n_drones=1, image_size=size, light_intensity=(0.6, 0.6)), seed=0, device="cpu")
    w.reset()
    tp = np.array([0.4, 0.0, 1.3])
    w.set_target(0, tp, 0.0, 0.25)
    for off, yaw, tag in [((-0.7, 0, 0), 0.0, 1), ((0.7, 0, 0), math.pi, 0), ((0, -0.7, 0), math.pi / 2, 3), ((0, 0.7, 0), -math.pi / 2, 2)]:
        w.place_drones((tp + np.asarray(off))[None, None], np.array([[yaw]]))
        assert detect_tags(w.render()["rgb"][0, 0].numpy()) == [tag]


@pytest.mark.parametrize("dynamics", ["velocity", "quadrotor"])
def test_same_commands_give_the_same_trajectories_and_collision_reports(dynamics):
    E, N = 12, 3
    a, b = _pair(n_envs=E, n_drones=N, image_size=16, dynamics=dynamics)
    rng = np.random.default_rng(5)
    W, L, H = a.layout.size
    pos = rng.uniform((-W / 2 + 0.3, -L / 2 + 0.3, 0.2), (W / 2 - 0.3, L / 2 - 0.3, H - 0.2), (E, N, 3))
    yaw = rng.uniform(-3, 3, (E, N))
    a.place_drones(pos, yaw)
    b.place_drones(pos, yaw)
    crashes, cats = 0, set()
    for _ in range(50):
        cmd = rng.uniform(-1, 1, (E, N, 4)) * (1.2, 1.2, 1.2, 2.0)
        ra, rb = a.step(cmd), b.step(cmd)
        np.testing.assert_array_equal(ra.collided, rb.collided)
        np.testing.assert_array_equal(ra.substep, rb.substep)
        np.testing.assert_array_equal(ra.contact_category, rb.contact_category)
        np.testing.assert_array_equal(ra.contact_geom, rb.contact_geom)
        np.testing.assert_allclose(ra.contact_pos, rb.contact_pos, atol=1e-6)
        np.testing.assert_allclose(a.drone_pos, b.drone_pos, atol=1e-9)
        np.testing.assert_allclose(a.drone_quat, b.drone_quat, atol=1e-9)
        np.testing.assert_allclose(a.drone_vel, b.drone_vel, atol=1e-9)
        np.testing.assert_array_equal(a.active, b.active)
        crashes += ra.collided.sum()
        cats |= set(ra.contact_category[ra.collided].tolist())
    assert crashes >= 10 and {CATEGORY["furniture"], CATEGORY["wall"]} <= cats


def test_every_kind_of_collision_is_reported_alike():
    """Wall, floor, ceiling, teammate, target and furniture, one per environment."""
    a, b = _pair(n_envs=6, n_drones=2, image_size=16)
    W, L, H = a.layout.size
    bed = next(x for x in a.layout.static_boxes() if x.label == "mattress")
    pos = np.tile(np.array([-2.0, 1.5, 1.0]), (6, 2, 1))  # drone 1 idles in the start area
    yaw = np.zeros((6, 2))
    cmd = np.zeros((6, 2, 4))
    pos[0, 0], yaw[0, 0], cmd[0, 0, 0] = (-W / 2 + 0.3, -1.0, 1.0), math.pi, 1.0  # start wall
    pos[1, 0], cmd[1, 0, 2] = (-1.8, -1.0, 0.25), -1.0  # floor
    pos[2, 0], cmd[2, 0, 2] = (-1.8, -1.0, H - 0.25), 1.0  # ceiling
    pos[3], yaw[3], cmd[3, :, 0] = ((-1.8, -0.4, 1.0), (-1.8, 0.4, 1.0)), (math.pi / 2, -math.pi / 2), 1.0  # each other
    pos[4, 0], cmd[4, 0, 0] = (-1.6, -1.0, 1.0), 1.0  # target
    pos[5, 0], cmd[5, 0, 2] = (bed.center[0], bed.center[1], bed.center[2] + bed.half[2] + 0.3), -1.0  # furniture
    for w in (a, b):
        w.set_target(4, (-1.0, -1.0, 1.0), 0.3, 0.25)
        w.place_drones(pos, yaw)
    seen = np.zeros((6, 2), bool)
    cat = np.zeros((6, 2), np.int64)
    for _ in range(15):
        ra, rb = a.step(cmd), b.step(cmd)
        for f in ("collided", "substep", "contact_category", "contact_geom"):
            np.testing.assert_array_equal(getattr(ra, f), getattr(rb, f))
        np.testing.assert_allclose(ra.contact_pos, rb.contact_pos, atol=1e-6)
        cat[ra.collided] = ra.contact_category[ra.collided]
        seen |= ra.collided
    expect = ["wall", "floor", "ceiling", "drone", "target", "furniture"]
    assert [a.category_name(c) for c in cat[:, 0]] == expect
    assert seen[3, 1] and a.category_name(cat[3, 1]) == "drone" and not seen[[0, 1, 2, 4, 5], 1].any()


def test_images_are_torch_tensors_on_the_device_and_snapshots_resume_exactly():
    w = WarpWorld(SimConfig(n_envs=2, n_drones=2, image_size=32), seed=4, device="cpu")
    w.reset()
    rep, out = w.step_render(np.zeros((2, 2, 4)), channels_first=True)
    img = out["rgb"]
    assert isinstance(img, torch.Tensor) and img.device == w.torch_device and img.dtype == torch.uint8
    assert img.shape == (2, 2, 3, 32, 32) and img.float().std() > 5
    assert out["rgb"].data_ptr() != w.render(channels_first=True)["rgb"].data_ptr()  # a fresh tensor per call
    rng = np.random.default_rng(0)
    cmds = rng.uniform(-1, 1, (10, 2, 2, 4))
    snap = w.get_state()
    first = [w.step(c).collided.copy() for c in cmds]
    pos1, img1 = w.drone_pos.copy(), w.render()["rgb"].clone()
    w.set_state(snap)
    second = [w.step(c).collided.copy() for c in cmds]
    np.testing.assert_array_equal(np.array(first), np.array(second))
    np.testing.assert_array_equal(pos1, w.drone_pos)
    assert torch.equal(img1, w.render()["rgb"])


def test_the_environment_runs_alike_on_both_backends():
    def run(backend):
        env = make_env({"sim": {"n_envs": 3, "n_drones": 2, "image_size": 32, "backend": backend}, "t_max": 30}, seed=3)
        obs, _ = env.reset(seed=3)
        rng = np.random.default_rng(0)
        rewards, ends = [], 0
        for _ in range(70):
            obs, r, _, _, info = env.step(rng.uniform(-1, 1, (3, 2, 4)))
            rewards.append(r)
            ends += len(info["episodes"])
            if info["episodes"]:
                assert info["final_obs"]["image"].shape == obs["image"].shape
        state = env.get_state()
        env.set_state(state)
        return np.array(rewards), ends, obs

    ra, ea, oa = run("mujoco")
    rb, eb, ob = run("warp")
    assert isinstance(ob["image"], torch.Tensor) and ea == eb and ea >= 3
    np.testing.assert_allclose(ra, rb, atol=1e-5)
    np.testing.assert_allclose(oa["vector"], ob["vector"], atol=1e-5)
    agree = (np.abs(oa["image"].astype(int) - ob["image"].numpy().astype(int)) <= 8).mean()
    assert agree > 0.9


@pytest.mark.slow
def test_nothing_imports_warp_unless_the_backend_is_chosen():
    code = ("import sys, numpy as np; from acemsl.env.cts import make_env; import acemsl.train, acemsl.evaluate; "
            "e = make_env({'sim': {'n_envs': 1, 'image_size': 16}}); e.reset(seed=0); e.step(np.zeros((1, 1, 4))); "
            "assert 'warp' not in sys.modules and 'mujoco_warp' not in sys.modules, 'warp imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.slow
def test_ppo_trains_and_resumes_on_the_warp_backend(tmp_path):
    from acemsl.train import resolve_config, train

    cfg = resolve_config("ppo-aec", "smoke", overrides=["env.sim.backend=warp", "ppo.max_steps=256"])
    run = tmp_path / "run"
    train(cfg, run, quiet=True, until=128)
    assert not (run / "stage1" / "final.pt").exists() and list((run / "stage1" / "checkpoints").glob("*.pt"))
    train(cfg, run, resume=True, quiet=True)
    assert (run / "stage1" / "final.pt").exists()


@pytest.mark.slow
def test_the_gpu_bench_runs_on_the_cpu_device():
    from pathlib import Path

    bench = Path(__file__).resolve().parents[1] / "bench" / "gpu.py"
    out = subprocess.run([sys.executable, str(bench), "--quick", "--sizes", "32", "--envs", "4", "--cpu-envs", "4",
                          "--presets", "cpu", "--buffer", "64", "--ppo-envs", "1"],
                         check=True, capture_output=True, text=True, timeout=900).stdout
    assert "# warp device " in out
    rows = [line.split() for line in out.splitlines() if line.split()[:1] in (["mujoco"], ["warp"])]
    assert [r[0] for r in rows] == ["mujoco", "warp", "mujoco", "warp"]  # frames/s, then PPO, each beside the CPU backend
    assert all(float(r[-1]) > 0 for r in rows)
