"""Behaviour cloning from the search teacher: it fits the teacher's actions, resumes, validates."""

import json
import os

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")

from acemsl.config import ConfigError  # noqa: E402
from acemsl.export import load_policy_net  # noqa: E402
from acemsl.imitate import CloneConfig, clone  # noqa: E402

TINY = dict(round_steps=64, epochs=20, seq_len=16, batch_seqs=8, voxel=0.1, margin=0.03, tdl=0.5, learning_rate=3e-3)


def test_clone_config_names_the_field():
    with pytest.raises(ConfigError, match=r"imitate\.tdl: 2\.0 is outside \[0\.0, 1\.0\]"):
        CloneConfig(tdl=2.0)
    with pytest.raises(ConfigError, match="imitate.round_steps: 100 must be a multiple of seq_len"):
        CloneConfig(round_steps=100, seq_len=64)


def _fit_error(net, d):
    """MSE of the policy mean against 3 x the teacher's action over a round's chunks (as in training)."""
    from acemsl.imitate import _fit

    cc = CloneConfig(**{**TINY, "epochs": 1, "learning_rate": 1e-6})
    opt = torch.optim.SGD([p for p in net.parameters() if p.requires_grad], lr=0.0)  # measures, does not move
    loss, _ = _fit(net, [d], cc, opt, torch.Generator().manual_seed(0))
    return loss


@pytest.mark.slow
def test_clone_fits_the_teacher_and_resumes(tmp_path):
    run = tmp_path / "bc"
    final = clone(run, None, preset="smoke", overrides=["env.t_max=200"], cc=CloneConfig(rounds=1, **TINY))
    rows = [json.loads(line) for line in (run / "imitate" / "rounds.jsonl").read_text().splitlines()]
    assert [r["round"] for r in rows] == [0]
    assert rows[0]["teacher_episodes"] > 0 and rows[0]["student_episodes"] == 0  # round 0: the teacher flies
    net = load_policy_net(final)
    from acemsl.train import lineage

    phase = lineage(final)[-1]  # the model card names the phase as cloning, with its command
    assert phase["imitate"] is True and phase["rounds"] == 1
    assert phase["command"].startswith("acemsl imitate RUN --method acemsl --preset smoke")  # no --init-from
    assert "--epochs 20" in phase["command"] and "--set env.t_max=200" in phase["command"]
    d = torch.load(run / "imitate" / "round_00.pt", weights_only=True)
    fitted = _fit_error(net, d["data"])
    fresh = load_policy_net(final)
    torch.manual_seed(0)
    for m in (fresh.pi.mlp, fresh.pi.lstm, fresh.mu):  # the same architecture, untrained
        for p in m.parameters():
            torch.nn.init.normal_(p, std=0.05)
    assert fitted < 0.5 * _fit_error(fresh, d["data"])
    # the encoder is frozen: its weights are those of the start (the seeded fresh network here)
    enc_before = {k: v.clone() for k, v in d["net"].items() if k.startswith("pi_encoder.")}
    # a second call with more rounds resumes after round 0: round 0's file stays, round 1 is added
    before = (run / "imitate" / "round_00.pt").read_bytes()
    clone(run, None, preset="smoke", overrides=["env.t_max=200"], cc=CloneConfig(rounds=2, **TINY))
    rows = [json.loads(line) for line in (run / "imitate" / "rounds.jsonl").read_text().splitlines()]
    assert [r["round"] for r in rows] == [0, 1]
    assert rows[1]["beta"] == 0.5
    assert (run / "imitate" / "round_00.pt").read_bytes() == before
    after = torch.load(run / "imitate" / "round_01.pt", weights_only=True)["net"]
    for k, v in enc_before.items():
        assert torch.equal(after[k], v), k
    assert not np.allclose(after["mu.weight"].numpy(), d["net"]["mu.weight"].numpy())


@pytest.mark.slow
def test_clone_into_a_one_drone_stage(tmp_path):
    """``stage`` picks another of the method's stages: ACEMSL's stage 1 clones one drone, writes
    RUN/stage1/final.pt and names the stage in the recorded command; an unknown stage names the
    allowed ones."""
    with pytest.raises(ConfigError, match=r"stage: unknown 'stage3' for method 'acemsl' \(allowed: \['stage1', 'stage2'\]\)"):
        clone(tmp_path / "x", None, preset="smoke", cc=CloneConfig(rounds=1, **TINY), stage="stage3")
    run = tmp_path / "bc1"
    cc = CloneConfig(**{**TINY, "rounds": 1, "epochs": 1})
    final = clone(run, None, preset="smoke", overrides=["env.t_max=200"], cc=cc, stage="stage1")
    assert final == run / "stage1" / "final.pt"
    d = torch.load(run / "imitate" / "round_00.pt", weights_only=True)["data"]
    assert d["target"].shape[1] == 2  # [T, B, 4]: B = 2 environments x 1 drone
    from acemsl.train import lineage

    phase = lineage(final)[-1]
    assert phase["drones"] == 1 and phase["stage"] == "stage1"
    assert "--stage stage1" in phase["command"]


@pytest.mark.slow
def test_clone_across_rooms_flies_every_episode_in_a_layout_of_the_pool(tmp_path):
    """With env.sim.layout_pool the teacher maps every room of the pool and the episodes of a
    round take place in several of them."""
    cc = CloneConfig(rounds=1, **{**TINY, "epochs": 1, "round_steps": 96})
    run = tmp_path / "rooms"
    logs = []
    clone(run, None, method="ppo-aec", preset="smoke", overrides=["env.t_max=30", "env.sim.layout_pool=[1, 3]"], cc=cc,
          log=logs.append)
    row = json.loads((run / "imitate" / "rounds.jsonl").read_text().splitlines()[0])
    assert row["teacher_episodes"] >= 4 and len(row["layouts"]) >= 2 and set(row["layouts"]) <= {1, 2, 3}
    rec = json.loads((run / "imitate" / "clone_config.json").read_text())
    assert "--set env.sim.layout_pool=[1, 3]" in rec["command"]


def test_acemsl_imitate_passes_every_option_to_the_clone(monkeypatch, tmp_path):
    """``acemsl imitate``: each option lands in its CloneConfig field, the rest keep CloneConfig's defaults."""
    import acemsl.imitate
    from acemsl.cli import main

    seen = {}

    def fake_clone(run_dir, init_from, method, preset, seed, overrides, cc, stage=None):
        seen.update(run_dir=run_dir, init_from=init_from, method=method, preset=preset, seed=seed,
                    overrides=overrides, cc=cc, stage=stage)
        return tmp_path / "final.pt"

    monkeypatch.setattr(acemsl.imitate, "clone", fake_clone)
    assert main(["imitate", str(tmp_path / "r"), "--init-from", "m.onnx", "--method", "ppo-aec", "--stage", "stage1",
                 "--seed", "3", "--rounds", "12", "--beta-decay", "0.7", "--teammate-clearance", "0.6",
                 "--set", "env.sim.layout_pool=[1,32]"]) == 0
    assert seen["init_from"] == "m.onnx" and seen["method"] == "ppo-aec" and seen["stage"] == "stage1"
    assert seen["seed"] == 3 and seen["overrides"] == ["env.sim.layout_pool=[1,32]"]
    want = CloneConfig(rounds=12, beta_decay=0.7, teammate_clearance=0.6)
    assert seen["cc"] == want and want.epochs == CloneConfig().epochs


@pytest.mark.slow
def test_a_fresh_student_starts_from_the_pretrained_encoder_it_is_given(tmp_path, capsys):
    """Without --init-from the student is fresh but its frozen CNNs are net.encoder.init's; the
    command line refuses a start with neither, by name."""
    from acemsl.checkpoint import save_encoder
    from acemsl.cli import main
    from acemsl.nn import NatureCNN
    from acemsl.registry import resolve_config

    cfg = resolve_config("acemsl", "smoke", 0)
    size = cfg.env.sim.image_size
    torch.manual_seed(5)
    enc = NatureCNN(size, cfg.net.hidden_units)
    save_encoder(tmp_path / "enc.pt", enc, size, note="test")
    run = tmp_path / "bc"
    final = clone(run, None, preset="smoke", overrides=["env.t_max=100", f"net.encoder.init={tmp_path / 'enc.pt'}"],
                  cc=CloneConfig(rounds=1, **{**TINY, "epochs": 1}))
    net = load_policy_net(final)
    for cnn in net.encoders():
        for k, v in enc.state_dict().items():
            assert torch.equal(cnn.state_dict()[k], v), k
    assert main(["imitate", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--init-from MODEL or --set net.encoder.init=FILE" in err[0]
    assert not (tmp_path / "none").exists()  # refused before anything is written
