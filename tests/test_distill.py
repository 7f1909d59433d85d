"""Encoder distillation (acemsl.distill): paired frames of one state, the policy kept but its CNN,
resume, settings checked."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from acemsl.checkpoint import lineage, load_checkpoint
from acemsl.config import ConfigError, DistillConfig

SHIPPED = Path(__file__).resolve().parent.parent / "acemsl" / "models" / "acemsl-2drones.onnx"


def _small(**kw) -> DistillConfig:
    return DistillConfig(**{"episodes": 4, "n_envs": 2, "epochs": 2, "batch": 16, **kw})


def test_the_pairs_show_one_state_clean_and_randomised():
    from acemsl.distill import paired_frames

    pairs = paired_frames(SHIPPED, _small(randomise=(("camera", "training"),), augment=False), drones=2, log=lambda *_: None)
    clean, rand = pairs["clean"].astype(np.float32), pairs["randomised"].astype(np.float32)
    assert clean.shape == rand.shape and clean.shape[1:] == (3, 64, 64) and len(clean) > 50
    assert len(pairs["episode"]) == len(clean) and len(np.unique(pairs["episode"])) >= 4
    assert np.mean(np.abs(clean - rand).mean((1, 2, 3)) > 1.0) > 0.9  # the camera's effects changed the frames ...

    def corr(a, b):  # of the grey images, per pair (exposure and white balance do not change it much)
        a, b = a.mean(1).reshape(len(a), -1), b.mean(1).reshape(len(b), -1)
        a, b = a - a.mean(1, keepdims=True), b - b.mean(1, keepdims=True)
        return (a * b).sum(1) / np.sqrt((a * a).sum(1) * (b * b).sum(1) + 1e-9)

    assert np.median(corr(clean, rand)) > 0.9  # ... of the same view
    assert np.median(corr(clean, np.roll(rand, len(rand) // 2, axis=0))) < 0.5


def test_a_fresh_look_of_the_room_for_every_pair_or_one_per_episode():
    from acemsl.distill import paired_frames

    def change(fresh: bool) -> float:
        dc = _small(randomise=(("appearance", "training"),), fresh_appearance=fresh, n_envs=1, episodes=2, stride=1)
        p = paired_frames(SHIPPED, dc, drones=2, log=lambda *_: None)
        c, r = p["clean"][::2].astype(np.float32), p["randomised"][::2].astype(np.float32)  # drone 0's frames
        # how much the randomised frames change from one decision to the next, beside the clean ones
        return float(np.abs(np.diff(r, axis=0)).mean() / np.abs(np.diff(c, axis=0)).mean())

    assert change(True) > 2.0 * change(False)


def test_the_camera_augmentation_draws_afresh_every_call_and_is_off_without_a_camera():
    from acemsl.distill import camera_augment

    rng = np.random.default_rng(0)
    frames = rng.integers(40, 200, (8, 3, 64, 64)).astype(np.uint8)
    motion = np.zeros((8, 2), np.float32)
    fx = camera_augment(_small(), 64, 8, [0, 1])
    a, b = fx(frames, motion), fx(frames, motion)
    assert a.shape == frames.shape and a.dtype == np.uint8
    assert np.abs(a.astype(int) - frames).mean() > 1 and np.abs(a.astype(int) - b).mean() > 1
    assert camera_augment(_small(randomise=(("appearance", "training"),)), 64, 8, 0) is None
    assert camera_augment(_small(augment=False), 64, 8, 0) is None


def test_the_policy_keeps_everything_but_its_cnn_and_a_rerun_resumes(tmp_path):
    from acemsl.distill import distill
    from acemsl.trainer import stage_network

    log: list[str] = []
    final = distill(SHIPPED, tmp_path, _small(), log=log.append)
    net = load_checkpoint(final)["net"]
    ref = stage_network("acemsl", "cpu", 0, None, "stage2", SHIPPED)[3]
    ref = ref.state_dict()
    enc = [k for k in ref if "encoder" in k]
    assert enc and any(not torch.equal(net[k], ref[k]) for k in enc)
    assert all(torch.equal(net[k], ref[k]) for k in ref if k not in enc)
    phases = lineage(final)  # the shipped model's phases, then this one
    assert phases[-1]["distill"] and phases[-1]["command"].startswith("acemsl distill-encoder")
    assert phases[-2].get("onnx") and phases[-2]["checkpoint"].endswith("acemsl-2drones.onnx")
    assert any(p.get("stage") == "stage2" and p.get("teacher_bc") for p in phases[:-2])  # the shipped model's own phases
    report = json.loads((tmp_path / "distill.json").read_text())["report"]
    assert 0 <= report["distilled_on_clean"] < report["original_on_randomised"]
    first = {k: v.clone() for k, v in net.items()}
    final.unlink()  # interrupted after the last epoch: the rerun draws the same pairs and trains no more
    log.clear()
    distill(SHIPPED, tmp_path, _small(), log=log.append)
    assert any("resumed after epoch 1" in line for line in log)
    assert all(torch.equal(first[k], v) for k, v in load_checkpoint(final)["net"].items())
    with pytest.raises(ConfigError, match="distillation with other arguments"):
        distill(SHIPPED, tmp_path, _small(learning_rate=1e-3), log=log.append)


@pytest.mark.parametrize("field,value", [("episodes", 1), ("stride", 0), ("tdl", 1.5), ("randomise", ()), ("input_norm", "grey"),
                                         ("random_conv", 1.5), ("overlay", -0.1)])
def test_bad_settings_name_their_field(field, value):
    with pytest.raises(ConfigError, match=f"distill.{field}"):
        DistillConfig(**{field: value})


def test_a_missing_student_encoder_is_named(tmp_path):
    from acemsl.distill import distill

    with pytest.raises(ConfigError, match="distill.student_init: .*nothing.pt does not exist"):
        distill(SHIPPED, tmp_path, _small(student_init=str(tmp_path / "nothing.pt")), log=lambda *_: None)


def test_the_recorded_command_repeats_the_settings():
    from acemsl.cli import build_parser, distill_config
    from acemsl.distill import distill_command

    dc = DistillConfig(episodes=10, stride=3, epochs=3, augment=False, fresh_appearance=False, student_init="e.pt",
                       input_norm="channel", random_conv=0.25, overlay=0.5, randomise=(("camera", "training"),))
    cmd = distill_command("m.onnx", dc, "ppo-aec", "cpu", "stage1", ["env.t_max=50"])
    args = build_parser().parse_args(cmd.replace("OUT", "o").split()[1:])
    assert distill_config(args) == dc
    assert (args.model, args.method, args.stage, args.overrides) == ("m.onnx", "ppo-aec", "stage1", ["env.t_max=50"])


def test_random_conv_mixes_a_share_of_the_frames_each_through_its_own_kernel():
    from acemsl.distill import random_conv

    x = torch.rand(1, 3, 16, 16).repeat(64, 1, 1, 1)
    gen = torch.Generator().manual_seed(0)
    assert torch.equal(random_conv(x, 0.0, gen), x)
    y = random_conv(x, 0.5, gen)
    changed = (y - x).abs().flatten(1).amax(1) > 1e-3
    assert y.shape == x.shape and 16 < int(changed.sum()) < 48  # about half of them
    z = y[changed]
    assert (z[1:] - z[:1]).abs().flatten(1).amax(1).min() > 1e-3  # no two frames through one kernel


def test_random_overlay_blends_a_share_of_the_frames_with_patterns_of_their_own():
    from acemsl.distill import overlay_patterns, random_overlay

    gen = torch.Generator().manual_seed(0)
    bank = overlay_patterns(32, 16, gen)
    assert bank.shape == (32, 3, 16, 16) and float(bank.min()) >= 0 and float(bank.max()) <= 1
    assert float(bank.std(dim=(2, 3)).mean()) > 0.05  # patterns, not flat colours
    x = torch.full((200, 3, 16, 16), 0.5)
    assert torch.equal(random_overlay(x, 0.0, gen, bank), x)
    y = random_overlay(x, 0.5, gen, bank)
    changed = (y - x).abs().flatten(1).amax(1) > 1e-4
    assert 60 < int(changed.sum()) < 140 and float(y.min()) >= 0 and float(y.max()) <= 1
    assert float((y - x).abs().flatten(1).amax(1).max()) <= 0.25 + 1e-6  # a weight of at most 0.5 on a 0.5 grey
    assert y.shape == x.shape and random_overlay(x, 1.0, gen).shape == x.shape  # patterns made on the spot without a bank


@pytest.fixture(scope="module")
def plain_policy(tmp_path_factory) -> Path:
    """A 2-drone policy whose CNN reads the frames as rendered (net.input_norm none): freshly initialised, exported."""
    from acemsl.export import export_onnx
    from acemsl.trainer import stage_network

    path = tmp_path_factory.mktemp("plain") / "plain.onnx"
    export_onnx(stage_network("acemsl", "cpu", 0, None, "stage2")[3], path)
    import onnx

    assert any(n.op_type == "Identity" for n in onnx.load(str(path)).graph.node)  # its zero biases shared: the import follows them
    return path


@pytest.mark.parametrize("norm", ["channel", "both"])
def test_a_standardising_student_keeps_the_policy_and_its_config_says_so(tmp_path, norm, plain_policy):
    from acemsl.distill import distill
    from acemsl.evaluate import load_eval_policy
    from acemsl.export import export_onnx, import_onnx_policy, load_policy_net
    from acemsl.trainer import stage_network

    final = distill(plain_policy, tmp_path, _small(input_norm=norm, random_conv=0.5, overlay=0.5), log=lambda *_: None)
    data = load_checkpoint(final)
    assert json.loads(data["config"])["net"]["input_norm"] == norm
    assert f"--input-norm {norm} --random-conv 0.5 --overlay 0.5" in data["distill"]["command"]
    net = load_policy_net(final)
    assert net.pi_encoder.input_norm == norm and net.pi_encoder.conv[0].in_channels == (6 if norm == "both" else 3)
    if norm == "channel":
        img = torch.randint(30, 200, (2, 3, 64, 64), dtype=torch.uint8)
        gains = torch.tensor([0.8, 1.0, 1.15]).view(1, 3, 1, 1)  # a white balance and exposure change, no clipping
        with torch.no_grad():
            a = net.pi_encoder(img)
            b = net.pi_encoder(img.float() / 255.0 * gains + 0.05)
        assert torch.allclose(a, b, atol=2e-2 * float(a.abs().max()))
    export_onnx(net, tmp_path / "m.onnx")
    load_eval_policy(tmp_path / "m.onnx")  # the file passes the interface checks
    again = stage_network("acemsl", "cpu", 0, [f"net.input_norm={norm}"], "stage2", tmp_path / "m.onnx")[3]
    assert torch.allclose(again.pi_encoder.conv[0].weight, net.pi_encoder.conv[0].weight, atol=1e-6)
    cfg, _, _, read, _ = stage_network("acemsl", "cpu", 0, None, "stage2", tmp_path / "m.onnx")  # the file says how
    assert cfg.net.input_norm == norm and torch.allclose(read.pi_encoder.conv[0].weight, net.pi_encoder.conv[0].weight, atol=1e-6)
    from acemsl.registry import resolve_config

    named = resolve_config("acemsl", "cpu", 0, overrides=[f"stages.0.init_from={tmp_path / 'm.onnx'}"], stages=["stage2"])
    assert named.net.input_norm == norm  # the file named by an override of the stage, as by --init-from
    with pytest.raises(ConfigError, match=f"init_from: .*m.onnx: its CNN has input_norm '{norm}'.*config has net.input_norm='none'"):
        stage_network("acemsl", "cpu", 0, ["net.input_norm=none"], "stage2", tmp_path / "m.onnx")  # an override wins
    plain = stage_network("acemsl", "cpu", 0, None, "stage2")[3]
    with pytest.raises(ValueError, match=f"input_norm '{norm}' \\(standardises .*set net.input_norm={norm}\\)"):
        import_onnx_policy(tmp_path / "m.onnx", plain)
    with pytest.raises(ConfigError, match=f"init_from: .*final.pt was trained with net.input_norm={norm}; .*"
                                          f"\\(set net.input_norm={norm}\\)"):
        distill(final, tmp_path / "again", _small(), log=lambda *_: None)
    other = "both" if norm == "channel" else "channel"
    with pytest.raises(ConfigError, match=f"distill.input_norm: the policy's CNN has input_norm '{norm}'; give --input-norm {norm}"):
        distill(final, tmp_path / "again", _small(input_norm=other), overrides=[f"net.input_norm={norm}"], log=lambda *_: None)
    kept = distill(final, tmp_path / "again", _small(), overrides=[f"net.input_norm={norm}"], log=lambda *_: None)
    assert load_policy_net(kept).pi_encoder.input_norm == norm  # left out: the student keeps the policy's
