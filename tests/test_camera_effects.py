"""Camera effects on the frames (acemsl.sim.camera_effects) and the robustness table (acemsl.robustness)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

import acemsl
from acemsl.config import CameraRandomiseConfig, ConfigError, EnvConfig, validate
from acemsl.sim.camera_effects import TRAINING_CAMERA, CameraEffects, image_motion, jpeg_round_trip


def _effects(E=2, N=1, size=32, seed=0, **cfg) -> CameraEffects:
    fx = CameraEffects(CameraRandomiseConfig(**cfg), E, N, size, rng=np.random.default_rng(seed))
    fx.draw(np.arange(E))
    return fx


def _flat(E=2, N=1, size=32, value=128) -> np.ndarray:
    return np.full((E, N, 3, size, size), value, np.uint8)


def _scene(E=2, N=1, size=64, seed=0) -> np.ndarray:
    """Smooth random colours with a few sharp edges."""
    rng = np.random.default_rng(seed)
    base = torch.tensor(rng.normal(size=(E * N, 3, 6, 6)), dtype=torch.float32)
    img = torch.nn.functional.interpolate(base, size=(size, size), mode="bicubic", align_corners=False)
    img = ((img - img.min()) / (img.max() - img.min()) * 180 + 30).numpy().astype(np.uint8)
    img[:, :, size // 4: size // 2, size // 3: size // 3 + 4] = 240
    return img.reshape(E, N, 3, size, size)


def _env(camera=None, E=2, N=2, size=32, seed=0):
    sim = {"n_envs": E, "n_drones": N, "image_size": size}
    if camera is not None:
        sim["randomise"] = {"camera": camera}
    return acemsl.make_env({"sim": sim}, seed=seed)


def test_off_by_default_and_frames_unchanged():
    assert not CameraRandomiseConfig().enabled
    assert EnvConfig().sim.randomise.camera == CameraRandomiseConfig()
    env, zero = _env(), _env({"noise_sigma": (0.0, 0.0), "jpeg_quality": None})
    assert env.camera is None and zero.camera is None
    obs, _ = env.reset(seed=3)
    raw = env.world.render(depth=False, segmentation=False, channels_first=True)["rgb"]
    np.testing.assert_array_equal(obs["image"], raw)  # the renderer's frames, byte for byte
    obs2, _ = zero.reset(seed=3)
    np.testing.assert_array_equal(obs["image"], obs2["image"])
    a = np.random.default_rng(0).uniform(-1, 1, (2, 2, 4))
    for e in (env, zero):  # after a step too: the frames are the renderer's own
        img = e.step(a)[0]["image"]
        np.testing.assert_array_equal(img, e.world.render(depth=False, segmentation=False, channels_first=True)["rgb"])
    env.close()
    zero.close()


def test_config_validates_ranges():
    with pytest.raises(ConfigError, match="noise_sigma"):
        validate(EnvConfig, {"sim": {"randomise": {"camera": {"noise_sigma": (5.0, 1.0)}}}})
    with pytest.raises(ConfigError, match="jpeg_quality"):
        validate(EnvConfig, {"sim": {"randomise": {"camera": {"jpeg_quality": (0, 50)}}}})
    assert CameraRandomiseConfig(**TRAINING_CAMERA).enabled


def test_gains_scale_channel_means():
    fx = _effects(exposure_stops=(0.1, 0.1))
    img = _flat(value=100)
    fx.params["exposure"][:] = 1.0
    fx.params["white_balance"][:] = [1.2, 1.0, 0.8]
    means = fx.apply(img).astype(float).mean((0, 1, 3, 4))
    np.testing.assert_allclose(means, [120, 100, 80], atol=0.51)
    fx.params["white_balance"][:] = 1.0
    fx.params["exposure"][:] = 1.5
    assert fx.apply(img).mean() == pytest.approx(150, abs=0.51)


def test_gamma_and_brightness_directions():
    fx = _effects(gamma_stops=(0.2, 0.2))
    img = _flat(value=128)
    fx.params["gamma"][:] = 1.5  # out = in ** 1.5 on [0, 1]: darker mid-tones
    assert fx.apply(img).mean() == pytest.approx(255 * (128 / 255) ** 1.5, abs=0.51)
    fx.params["gamma"][:] = 1.0
    fx.params["brightness"][:] = -20
    assert fx.apply(img).mean() == pytest.approx(108, abs=0.51)


def test_noise_raises_variance_keeps_mean():
    fx = _effects(noise_sigma=(8.0, 8.0))
    img = _flat(value=128)
    out = fx.apply(img).astype(float)
    assert out.std() == pytest.approx(8.0, rel=0.1)
    assert out.mean() == pytest.approx(128, abs=0.5)
    again = fx.apply(img).astype(float)
    assert np.abs(again - out).mean() > 3  # fresh noise per frame


def test_motion_blur_lowers_energy_along_the_motion():
    size = 48
    cols = ((np.arange(size) // 2) % 2 * 160 + 40).astype(np.uint8)
    img = np.broadcast_to(cols[None, None, None, None, :], (2, 1, 3, size, size)).copy()  # stripes across the columns
    fx = _effects(size=size, exposure_time=(0.02, 0.02))
    horiz = fx.apply(img, motion=np.array([[[150.0, 0.0]], [[150.0, 0.0]]]))  # 3 px along the rows
    vert = fx.apply(img, motion=np.array([[[0.0, 150.0]], [[0.0, 150.0]]]))  # along the stripes
    energy = lambda x: np.abs(np.diff(x.astype(float), axis=-1)).mean()  # noqa: E731
    assert energy(horiz) < 0.5 * energy(img)
    assert energy(vert) == pytest.approx(energy(img), rel=0.02)
    np.testing.assert_array_equal(fx.apply(img), img)  # still cameras: no blur
    assert horiz.astype(float).mean() == pytest.approx(img.mean(), abs=1.0)


def test_defocus_blurs_everywhere():
    img = _scene(size=32)
    fx = _effects(size=32, defocus_sigma=(1.0, 1.0))
    out = fx.apply(img).astype(float)
    for axis in (-1, -2):
        assert np.abs(np.diff(out, axis=axis)).mean() < np.abs(np.diff(img.astype(float), axis=axis)).mean()


def _reference_blur(img: np.ndarray, w_rows: np.ndarray, w_cols: np.ndarray) -> np.ndarray:
    """Per image and plane, in float64: the 1-D kernels along the rows, then the columns, edges replicated."""
    out = img.astype(np.float64)
    for axis, w in ((-1, w_rows), (-2, w_cols)):
        r = w.shape[1] // 2
        n = out.shape[axis]
        idx = np.clip(np.arange(n)[:, None] + np.arange(-r, r + 1)[None, :], 0, n - 1)  # [n, K]: clamped sources
        taken = np.take(out, idx, axis=axis)  # [..., n, K] (or [..., n, K, n] along the columns)
        if axis == -1:
            out = np.einsum("bcynk,bk->bcyn", taken, w)
        else:
            out = np.einsum("bcnkx,bk->bcnx", taken, w)
    return out


@pytest.mark.parametrize("size, speed", [(32, 300.0), (16, 3000.0)])  # 16 px: kernels wider than the frame
def test_blur_is_each_frames_own_kernel_with_replicated_edges(size, speed):
    from acemsl.sim.camera_effects import _kernel_1d

    E = 4
    fx = _effects(E=E, size=size, defocus_sigma=(0.0, 1.5), exposure_time=(0.0, 0.02))
    fx.params["defocus_sigma"][:, 0] = [0.0, 0.3, 1.5, 0.8]
    fx.params["exposure_time"][:, 0] = [0.0, 0.02, 0.01, 0.02]
    motion = np.array([[[0.0, 0.0]], [[speed, 0.0]], [[0.0, -speed / 2]], [[speed / 3, speed / 4]]])
    img = _scene(E=E, size=size, seed=3)
    fx.apply(255 - img, motion=motion)  # a frame before: nothing of it may remain in the next
    out = fx.apply(img, motion=motion).reshape(E, 3, size, size).astype(float)
    np.testing.assert_array_equal(out[0], img[0, 0])  # still and in focus: untouched
    line = np.abs(motion[:, 0] * fx.params["exposure_time"]).copy()
    sigma = fx.params["defocus_sigma"][:, 0].copy()
    line[0], sigma[0] = 0.0, 0.0  # the frame that needs no blur gets a delta
    ref = _reference_blur(img.reshape(E, 3, size, size), _kernel_1d(line[:, 0], sigma), _kernel_1d(line[:, 1], sigma))
    diff = np.abs(out - np.round(ref))
    assert diff.max() <= 1 and (diff > 0).mean() < 1e-3  # float32 against float64: ties only
    assert np.abs(out[2] - img[2, 0]).mean() > 1  # the others did blur


def test_per_camera_parameters_reach_their_own_frames():
    E, N = 2, 3
    fx = _effects(E=E, N=N, size=48, exposure_stops=(0.5, 0.5), gamma_stops=(0.3, 0.3), brightness=(5.0, 5.0),
                  noise_sigma=(1.0, 1.0))
    gains = np.array([[0.5, 1.0, 1.5], [0.8, 1.2, 0.6]])
    gammas = np.array([[1.0, 0.8, 1.2], [1.1, 0.9, 1.0]])
    offsets = np.array([[0.0, 5.0, -5.0], [10.0, 0.0, -10.0]])
    sigmas = np.array([[1.0, 4.0, 8.0], [12.0, 2.0, 6.0]])
    fx.params["exposure"][:] = gains
    fx.params["white_balance"][:] = 1.0
    fx.params["gamma"][:] = gammas
    fx.params["brightness"][:] = offsets
    fx.params["noise_sigma"][:] = sigmas
    active = np.array([[True, True, True], [True, False, True]])
    out = fx.apply(_flat(E=E, N=N, size=48, value=100), active=active).astype(float)
    for e in range(E):
        for n in range(N):
            if not active[e, n]:
                assert out[e, n].max() == 0
                continue
            tone = 255 * min(gains[e, n] * 100 / 255, 1.0) ** gammas[e, n] + offsets[e, n]
            assert out[e, n].mean() == pytest.approx(tone, abs=0.6), (e, n)
            assert out[e, n].std() == pytest.approx(sigmas[e, n], rel=0.1), (e, n)
    # noise independent between the frames of one step
    a, b = out[0, 1] - out[0, 1].mean(), out[0, 2] - out[0, 2].mean()
    assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.05


def test_inactive_frames_leave_the_others_unchanged():
    fx = _effects(E=3, N=2, size=32, exposure_stops=(0.0, 0.5), gamma_stops=(0.0, 0.3), defocus_sigma=(0.2, 0.7),
                  exposure_time=(0.01, 0.02))
    img, motion = _scene(E=3, N=2, size=32, seed=1), np.full((3, 2, 2), 80.0)
    every = fx.apply(img, motion=motion)
    active = np.array([[True, False], [False, False], [True, True]])
    some = fx.apply(img, motion=motion, active=active)
    np.testing.assert_array_equal(some[active], every[active])
    assert some[~active].max() == 0


def test_codec_per_image_quality_and_images_without_codec():
    fx = _effects(E=2, N=2, size=32, jpeg_quality=(30, 90))
    fx.params["jpeg_quality"][:] = [[30, 0], [90, 55]]  # 0: this camera has no codec
    img = _scene(E=2, N=2, size=32, seed=2)
    out = fx.apply(img)
    np.testing.assert_array_equal(out[0, 1], img[0, 1])
    for e, n in ((0, 0), (1, 0), (1, 1)):
        alone = jpeg_round_trip(torch.from_numpy(img[e, n][None]), [fx.params["jpeg_quality"][e, n]]).numpy()[0]
        assert np.abs(out[e, n].astype(int) - alone).max() <= 1, (e, n)
        assert np.abs(out[e, n].astype(int) - img[e, n]).mean() > 0.2, (e, n)  # it did go through the codec


def test_image_motion_of_yaw_and_sideways_flight():
    q0 = np.array([1.0, 0, 0, 0])
    yaw = 0.1
    q1 = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    m = image_motion(np.zeros(3), q0, np.zeros(3), q1, 0.1, focal=60.0, depth=2.0)
    assert m[0] == pytest.approx(60.0 * yaw / 0.1, rel=0.01) and abs(m[1]) < 1e-6
    m = image_motion(np.zeros(3), q0, np.array([0, 0.2, 0.0]), q0, 0.1, focal=60.0, depth=2.0)
    assert m[0] == pytest.approx(60.0 * 0.2 / 2.0 / 0.1) and abs(m[1]) < 1e-9


def test_jpeg_round_trip_lossy_but_close_to_libjpeg():
    img = _scene(E=4, size=64).reshape(4, 3, 64, 64)
    for q in (30, 75):
        ours = jpeg_round_trip(torch.from_numpy(img), np.full(4, q)).numpy().astype(int)
        ref = np.stack([cv2.imdecode(cv2.imencode(".jpg", np.ascontiguousarray(im[::-1].transpose(1, 2, 0)),
                                                  [cv2.IMWRITE_JPEG_QUALITY, q])[1], 1).transpose(2, 0, 1)[::-1] for im in img])
        err, ref_err = np.abs(ours - img).mean(), np.abs(ref.astype(int) - img).mean()
        assert 0 < err < 10
        assert err == pytest.approx(ref_err, abs=1.5)
        assert np.abs(ours - ref).mean() < 3.0
    hi = jpeg_round_trip(torch.from_numpy(img), np.full(4, 95)).numpy().astype(float)
    assert np.abs((hi - img).mean((2, 3))).max() < 0.2  # no bias: every plane keeps its mean
    low = np.abs(jpeg_round_trip(torch.from_numpy(img), np.full(4, 10)).numpy().astype(int) - img).mean()
    assert low > err  # lower quality, more loss
    odd = _scene(E=1, size=36).reshape(1, 3, 36, 36)  # sizes that are not multiples of 16
    assert jpeg_round_trip(torch.from_numpy(odd), [50]).shape == (1, 3, 36, 36)


@pytest.mark.parametrize("size", [64, 40, 144])
def test_codec_rounding_paths_agree(size):
    """The CPU's fused sum-and-round into uint8 gives what the device-generic float path gives."""
    from acemsl.sim.camera_effects import _jpeg, _to_uint8, _Workspace

    img = torch.from_numpy(_scene(E=3, size=size, seed=4).reshape(3, 3, size, size))
    x = img.permute(1, 2, 0, 3).float().contiguous()
    q = np.array([35, 60, 92])
    fused = _jpeg(x, q, _Workspace(), into=torch.empty((3, size, 3, size), dtype=torch.uint8))
    plain = _to_uint8(_jpeg(x, q, _Workspace()).clone())
    assert fused.dtype == torch.uint8 and torch.equal(fused, plain)


def test_parameters_stay_in_their_ranges():
    cfg = {"exposure_stops": (0.2, 0.5), "white_balance_stops": (0.1, 0.3), "gamma_stops": (0.0, 0.3),
           "brightness": (5.0, 10.0), "noise_sigma": (1.0, 4.0), "exposure_time": (0.0, 0.02),
           "defocus_sigma": (0.2, 0.7), "jpeg_quality": (40, 60)}
    fx = _effects(E=500, N=2, **cfg)
    p = fx.params
    inband = lambda v, lohi: np.all((v >= lohi[0] - 1e-12) & (v <= lohi[1] + 1e-12))  # noqa: E731
    assert inband(np.abs(np.log2(p["exposure"])), cfg["exposure_stops"])
    assert inband(np.abs(np.log2(p["white_balance"])), cfg["white_balance_stops"])
    assert inband(np.abs(np.log2(p["gamma"])), cfg["gamma_stops"])
    assert inband(np.abs(p["brightness"]), cfg["brightness"])
    for k in ("noise_sigma", "exposure_time", "defocus_sigma"):
        assert inband(p[k], cfg[k])
    assert inband(p["jpeg_quality"], cfg["jpeg_quality"]) and set(np.unique(p["jpeg_quality"])) == set(range(40, 61))
    assert (p["exposure"] > 1).mean() == pytest.approx(0.5, abs=0.06)  # both signs
    assert len(np.unique(p["white_balance"][:, 0])) > 100  # per camera and channel


@pytest.mark.slow
def test_same_seed_same_images_and_resume():
    cam = dict(TRAINING_CAMERA)
    a, b, c = _env(cam, seed=1), _env(cam, seed=1), _env(cam, seed=2)
    oa, ob, oc = a.reset(seed=5)[0], b.reset(seed=5)[0], c.reset(seed=6)[0]
    np.testing.assert_array_equal(oa["image"], ob["image"])
    assert not np.array_equal(oa["image"], oc["image"])
    rng = np.random.default_rng(0)
    for _ in range(3):
        act = rng.uniform(-1, 1, (2, 2, 4))
        oa, ob = a.step(act)[0], b.step(act)[0]
        np.testing.assert_array_equal(oa["image"], ob["image"])
    state = a.get_state()
    act = rng.uniform(-1, 1, (2, 2, 4))
    after = a.step(act)[0]["image"]
    b.set_state(state)
    np.testing.assert_array_equal(b.step(act)[0]["image"], after)
    # the world (targets, light, drones) is the same with or without the camera's effects
    plain = _env(None, seed=1)
    plain.reset(seed=5)
    d = _env(cam, seed=1)
    d.reset(seed=5)
    np.testing.assert_array_equal(plain.world.target_pos, d.world.target_pos)
    for e in (a, b, c, plain, d):
        e.close()


def test_inactive_drones_stay_black():
    fx = _effects(N=2, brightness=(20.0, 20.0), noise_sigma=(5.0, 5.0))
    fx.params["brightness"][:] = 20.0
    img = _flat(N=2, value=0)
    out = fx.apply(img, active=np.array([[True, False], [False, True]]))
    assert out[0, 1].max() == 0 and out[1, 0].max() == 0 and out[0, 0].mean() > 10


def test_render_scale_resizes_as_the_deployment():
    from acemsl.deploy.fly import square_crop_resize

    fx = _effects(E=1, size=32, render_scale=3)
    big = _scene(E=1, size=96)
    out = fx.apply(big)
    assert out.shape == (1, 1, 3, 32, 32)
    ref = square_crop_resize(np.ascontiguousarray(big[0, 0].transpose(1, 2, 0)), 32) * 255.0
    assert np.abs(out[0, 0].astype(float) - ref).max() <= 1.01
    env = _env({"render_scale": 2}, E=1, N=1, size=24)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (1, 1, 3, 24, 24) and env.world.render(channels_first=True)["rgb"].shape[-1] == 48
    env.close()


def test_held_out_sets_lie_beyond_the_training_ranges():
    from acemsl.robustness import SETS

    for name, (camera, held_out, _) in SETS.items():
        CameraRandomiseConfig(**camera)  # valid
        if not held_out:
            continue
        for k, v in camera.items():
            if k == "jpeg_quality":
                assert v[1] < TRAINING_CAMERA[k][0], (name, k)
            elif isinstance(v, tuple):
                assert v[0] >= TRAINING_CAMERA[k][1], (name, k)


def test_torch_tensors_in_torch_tensors_out():
    fx = _effects(**TRAINING_CAMERA)
    img = _scene(E=2, size=32)
    out = fx.apply(torch.from_numpy(img), motion=np.full((2, 1, 2), 50.0))
    assert isinstance(out, torch.Tensor) and out.dtype == torch.uint8 and out.shape == img.shape


def test_robustness_command_same_episodes_every_set(tmp_path):
    from acemsl.cli import main

    out = tmp_path / "rb"
    rc = main(["robustness", "acemsl/models/acemsl-2drones.onnx", "--drones", "2", "--episodes", "3", "--envs", "3",
               "--t-max", "15", "--sets", "none", "colour", "all-held-out", "--out", str(out), "--quiet"])
    assert rc == 0
    rows = json.loads((out / "robustness.json").read_text())
    assert [r["set"] for r in rows] == ["none", "colour", "all-held-out"]
    assert all(r["same_targets"] for r in rows) and len({r["targets"] for r in rows}) == 1
    assert all(r["episodes"] == 3 and 0 <= r["sr_ci"][0] <= r["sr"] <= r["sr_ci"][1] <= 100 for r in rows)
    md = (out / "robustness.md").read_text()
    assert "| all-held-out | yes |" in md and "hidden SR" in md
    assert rows[0]["delta_sr_ci"] is None
    for r in rows[1:]:  # the change with its interval over the paired episodes
        lo, hi = r["delta_sr_ci"]
        assert lo <= r["delta_sr"] <= hi and f"{r['delta_sr']:+.1f} [{lo:+.0f}, {hi:+.0f}]" in md
    from acemsl.robustness import rewrite_robustness

    (out / "robustness.md").write_text(md.replace("hidden SR", "old"))
    rewrite_robustness(out)  # written again from the rows alone, the command kept
    assert (out / "robustness.md").read_text() == md
    old = [{k: v for k, v in r.items() if k != "delta_sr_ci"} for r in json.loads((out / "robustness.json").read_text())]
    (out / "robustness.json").write_text(json.dumps(old))  # rows of a file written before the interval was kept
    rewrite_robustness(out)
    assert (out / "robustness.md").read_text() == md
    assert [r["delta_sr_ci"] for r in json.loads((out / "robustness.json").read_text())] == [r["delta_sr_ci"] for r in rows]


def test_a_paired_change_has_an_interval_that_narrows_with_the_pairing():
    from acemsl.robustness import paired_change

    assert paired_change("VVhh", "VVh") is None and paired_change(None, "V") is None
    d, lo, hi = paired_change("VVVVhhhhVV" * 20, "VVVVVhhhVV" * 20)  # 20 of 200 episodes lost, none gained
    assert d == -10.0 and -15 < lo < -10 < hi < -5
    same = paired_change("VhVh" * 50, "VhVh" * 50)
    assert same == (0.0, 0.0, 0.0)
