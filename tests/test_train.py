"""Training: config resolution, checkpoints, exact resume after kill -9, learning on tasks."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from acemsl.config import ConfigError, TrainConfig, validate
from acemsl.train import METHODS, PRESETS, lineage, load_checkpoint, resolve_config, save_checkpoint, train


def test_registry_has_every_method_and_preset():
    assert set(METHODS) == {"ppo-aec", "ppo-aec-sw", "ppo-no-aec", "td-a3c", "sac-aec", "acemsl", "cm3", "direct"}
    assert set(PRESETS) == {"paper", "cpu", "smoke"}
    acemsl = resolve_config("acemsl", "paper")
    assert [s.n_drones for s in acemsl.stages] == [1, 2] and acemsl.stages[1].init_from == "stage1"
    assert acemsl.env.sim.image_size == 224 and acemsl.env.sim.n_envs == 18 and acemsl.ppo.buffer_size == 10240
    cm3, acemsl = resolve_config("cm3", "cpu"), resolve_config("acemsl", "cpu")
    assert cm3.stages[0] == acemsl.stages[0]  # the paper: the same stage 1 as ACEMSL
    assert cm3.stages[1].curriculum.kind == "fixed" and cm3.stages[1].curriculum.epsilon0 == 0.3
    assert acemsl.stages[1].curriculum.kind == "aec"
    assert resolve_config("direct", "cpu").stages[0].n_drones == 2
    assert resolve_config("td-a3c", "cpu").stages[0].observation == "visual"
    assert resolve_config("ppo-aec-sw", "cpu").stages[0].curriculum.window == 1000


def test_bad_config_values_are_rejected_with_the_field():
    with pytest.raises(ConfigError, match="method: unknown 'ppo'"):
        resolve_config("ppo", "cpu")
    with pytest.raises(ConfigError, match=r"ppo.batch_size.*\[16, 1000000\]"):
        resolve_config("ppo-aec", "cpu", overrides=["ppo.batch_size=1"])
    with pytest.raises(ConfigError, match="stages.0.curriculum.kind"):
        resolve_config("ppo-aec", "cpu", overrides=["stages.0.curriculum.kind=magic"])
    with pytest.raises(ConfigError, match="not an index"):
        resolve_config("ppo-aec", "cpu", overrides=["stages.5.n_drones=2"])


def test_checkpoints_are_atomic_and_load_without_code(tmp_path):
    path = tmp_path / "c.pt"
    save_checkpoint(path, {"format": "acemsl-checkpoint-1", "x": torch.ones(3)})
    assert load_checkpoint(path)["x"].sum() == 3
    assert not list(tmp_path.glob(".*tmp*"))
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not an acemsl checkpoint"):
        load_checkpoint(tmp_path / "other.pt")

    class Evil:
        def __reduce__(self):
            return (os.system, ("echo pwned",))

    torch.save({"format": "acemsl-checkpoint-1", "evil": Evil()}, tmp_path / "evil.pt")
    with pytest.raises(Exception, match="(?i)weights_only|unpickl"):
        load_checkpoint(tmp_path / "evil.pt")


SMOKE = ["ppo.max_steps=512", "ppo.buffer_size=128", "env.t_max=30"]


def _weights(run: Path, stage: str) -> dict:
    return load_checkpoint(run / stage / "final.pt")["net"]


def _rows(run: Path, stage: str) -> list[list[str]]:
    import csv

    with open(run / stage / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    return [[r[k] for k in r if k not in ("wall_s", "steps_per_s")] for r in rows]


@pytest.mark.slow
def test_two_stage_run_and_kill_minus_9_resume_match_an_uninterrupted_run(tmp_path):
    cfg = resolve_config("acemsl", "smoke", seed=3, overrides=SMOKE)
    ref = train(cfg, tmp_path / "ref", quiet=True)
    w1, w2 = _weights(ref, "stage1"), _weights(ref, "stage2")
    # stage 2 started from stage 1's weights and moved on from them
    assert any(not torch.equal(w1[k], w2[k]) for k in w1)
    assert len(list((ref / "stage1" / "checkpoints").glob("ckpt_*.pt"))) == 4
    # the interrupted run: kill -9 once stage 2 has written its second checkpoint
    run = tmp_path / "killed"
    args = [sys.executable, "-m", "acemsl.cli", "train", "--method", "acemsl", "--preset", "smoke", "--seed", "3",
            "--run-dir", str(run), "--quiet"] + [a for o in SMOKE for a in ("--set", o)]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((run / "stage2" / "checkpoints").glob("ckpt_*.pt"))) < 2:
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    killed = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert killed, "the run finished before it could be killed; make it longer"
    assert not (run / "stage2" / "final.pt").exists()
    train(cfg, run, resume=True, quiet=True)
    for k, v in _weights(ref, "stage2").items():
        assert torch.equal(v, _weights(run, "stage2")[k]), k
    assert _rows(ref, "stage2") == _rows(run, "stage2")
    assert _rows(ref, "stage1") == _rows(run, "stage1")


@pytest.mark.slow
def test_until_pauses_a_stage_at_a_step_budget_and_resume_finishes_it_exactly(tmp_path):
    cfg = resolve_config("acemsl", "smoke", seed=4, overrides=SMOKE)
    ref = train(cfg, tmp_path / "ref", quiet=True)
    run = tmp_path / "budget"
    # 2 blocks of 64 steps per update: a budget of 150 is reached in the middle of the third update's
    # collection, which must still be trained on before the pause
    train(cfg, run, quiet=True, until=150)
    assert not (run / "stage1" / "final.pt").exists() and not (run / "stage2").exists()
    steps = [int(r[1]) for r in _rows(run, "stage1")]
    assert steps == [128, 256]  # stopped after the first update at or beyond the budget
    last = sorted((run / "stage1" / "checkpoints").glob("ckpt_*.pt"))[-1]
    assert load_checkpoint(last)["ppo"]["steps"] == steps[-1]
    assert "paused at" in (run / "stage1" / "events.log").read_text()
    train(cfg, run, resume=True, quiet=True, until=150)  # the same budget again: nothing more
    assert [int(r[1]) for r in _rows(run, "stage1")] == steps
    train(cfg, run, resume=True, quiet=True)  # no budget: both stages to the end, as if never paused
    for k, v in _weights(ref, "stage2").items():
        assert torch.equal(v, _weights(run, "stage2")[k]), k
    assert _rows(ref, "stage1") == _rows(run, "stage1") and _rows(ref, "stage2") == _rows(run, "stage2")
    log = (run / "stage1" / "events.log").read_text()  # the log tells the pause, the resumes and the end apart
    assert f"resumed from {last.name} at {steps[-1]} steps" in log
    assert log.index("paused at") < log.rindex("resumed from") < log.index("finished at")


@pytest.mark.slow
def test_a_stage_can_start_from_another_runs_checkpoint(tmp_path):
    src = train(resolve_config("ppo-aec", "smoke", seed=1, overrides=SMOKE), tmp_path / "s1", quiet=True)
    ckpt = sorted((src / "stage1" / "checkpoints").glob("ckpt_*.pt"))[-1]  # a periodic checkpoint, not final.pt
    init = load_checkpoint(ckpt)["ppo"]["net"]
    tiny = SMOKE + ["ppo.learning_rate=1e-12"]  # Adam moves weights by about lr per step: they stay at init
    cfg = resolve_config("acemsl", "smoke", seed=2, overrides=tiny, stages=["stage2"], init_from=str(ckpt))
    assert [s.name for s in cfg.stages] == ["stage2"] and cfg.stages[0].init_from == str(ckpt)
    assert cfg.stages[0].n_drones == 2
    # overrides index the stages kept: stages.0 is the first stage run
    picked = resolve_config("acemsl", "smoke", overrides=["stages.0.max_steps=7", "stages.0.curriculum.window=20"],
                            stages=["stage2"], init_from=str(ckpt))
    assert picked.stages[0].max_steps == 7 and picked.stages[0].curriculum.window == 20
    w = _weights(train(cfg, tmp_path / "s2", quiet=True), "stage2")
    # the checkpoint knows how it was made: both phases, with the commands that reproduce them
    phases = lineage(tmp_path / "s2" / "stage2" / "final.pt")
    assert [(p["stage"], p["drones"]) for p in phases] == [("stage1", 1), ("stage2", 2)]
    assert phases[0]["steps"] == load_checkpoint(ckpt)["ppo"]["steps"]
    assert phases[0]["command"].startswith("acemsl train --method ppo-aec --preset smoke --seed 1 ")
    cmd = phases[1]["command"]
    assert f"--stages stage2 --init-from {ckpt}" in cmd and "--set ppo.learning_rate=1e-12" in cmd
    assert "--set env.t_max=30" in cmd and "--set ppo.max_steps=512" in cmd
    params = [k for k in init if "normalizer" not in k]
    assert params and all(torch.allclose(w[k], init[k], atol=1e-6) for k in params)
    fresh = _weights(train(resolve_config("acemsl", "smoke", seed=2, overrides=tiny, stages=["stage1"]),
                           tmp_path / "fresh", quiet=True), "stage1")
    assert not all(torch.allclose(fresh[k], init[k], atol=1e-3) for k in params)
    # stage 2 alone needs the weights its method starts it from
    with pytest.raises(ConfigError, match="init_from.*--init-from"):
        resolve_config("acemsl", "smoke", stages=["stage2"])
    with pytest.raises(ConfigError, match="stages: unknown"):
        resolve_config("acemsl", "smoke", stages=["stage3"])
    with pytest.raises(ConfigError, match="init_from.*does not exist"):
        resolve_config("acemsl", "smoke", stages=["stage2"], init_from=str(tmp_path / "missing.pt"))


@pytest.mark.slow
def test_a_stage_can_start_from_an_exported_policy(tmp_path):
    from acemsl.export import export_onnx, load_policy_net

    src = train(resolve_config("ppo-aec", "smoke", seed=1, overrides=SMOKE), tmp_path / "s1", quiet=True)
    onnx_path = export_onnx(load_policy_net(src), tmp_path / "shipped" / "policy.onnx")
    (onnx_path.with_suffix(".json")).write_text('{"phases": [{"stage": "stage1", "steps": 512, "drones": 1}]}')
    ref = load_checkpoint(src / "stage1" / "final.pt")["net"]
    tiny = SMOKE + ["ppo.learning_rate=1e-12"]  # the weights stay where the file put them
    cfg = resolve_config("acemsl", "smoke", seed=2, overrides=tiny, stages=["stage2"], init_from=str(onnx_path))
    w = _weights(train(cfg, tmp_path / "s2", quiet=True), "stage2")
    policy = [k for k in ref if k.startswith(("pi", "mu", "log_std"))]
    assert policy and all(torch.allclose(w[k], ref[k], atol=1e-5) for k in policy)
    assert torch.allclose(w["v.mlp.0.weight"], ref["pi.mlp.0.weight"], atol=1e-5)  # critic trunk from the policy's
    phases = lineage(tmp_path / "s2" / "stage2" / "final.pt")
    assert [p.get("stage") for p in phases] == ["stage1", None, "stage2"] and phases[1]["onnx"] is True
    assert f"--init-from {onnx_path}" in phases[2]["command"]
    # the lineage is the one recorded at the start: replacing the file and its card later changes nothing
    onnx_path.with_suffix(".json").write_text('{"lineage": [{"stage": "other", "steps": 1, "drones": 1}]}')  # an older card
    assert lineage(tmp_path / "s2" / "stage2" / "final.pt") == phases and len(phases[1]["sha256"]) == 64
    # a network configured otherwise than the file is refused before any training, naming the parameter
    wider = resolve_config("acemsl", "smoke", overrides=tiny + ["net.hidden_units=48"], stages=["stage2"],
                           init_from=str(onnx_path))
    with pytest.raises(ConfigError, match=r"stages\[0\].init_from: .*pi_encoder.dense.0.weight has shape"):
        train(wider, tmp_path / "s3", quiet=True)
    with pytest.raises(ConfigError, match=r"init_from: .*\(\*.pt\) or an exported policy \(\*.onnx\)"):
        resolve_config("acemsl", "smoke", stages=["stage2"], init_from=str(tmp_path / "weights.bin"))


@pytest.mark.slow
def test_resume_refuses_a_different_config(tmp_path):
    cfg = resolve_config("ppo-aec", "smoke", overrides=["ppo.max_steps=128", "ppo.buffer_size=128"])
    train(cfg, tmp_path, quiet=True)
    other = resolve_config("ppo-aec", "smoke", seed=9, overrides=["ppo.max_steps=128", "ppo.buffer_size=128"])
    with pytest.raises(ConfigError, match="different configuration"):
        train(other, tmp_path, resume=True, quiet=True)


def test_resume_after_a_refused_start_takes_the_corrected_config(tmp_path):
    # a start refused before any update (here: its init_from is missing) leaves config.yaml and nothing else;
    # the corrected command with --resume trains there instead of refusing the "different configuration"
    bad = resolve_config("ppo-aec", "smoke", overrides=["ppo.max_steps=64", "ppo.buffer_size=64", "env.t_max=10"],
                         init_from=str(tmp_path / "missing.pt"), init_must_exist=False)
    with pytest.raises(ConfigError, match="does not exist"):
        train(bad, tmp_path / "run", resume=True, quiet=True)
    assert (tmp_path / "run" / "config.yaml").is_file()
    good = resolve_config("ppo-aec", "smoke", overrides=["ppo.max_steps=64", "ppo.buffer_size=64", "env.t_max=10"])
    train(good, tmp_path / "run", resume=True, quiet=True)
    assert (tmp_path / "run" / "stage1" / "final.pt").is_file()
    saved = validate(TrainConfig, yaml.safe_load((tmp_path / "run" / "config.yaml").read_text()))
    assert saved.model_dump() == good.model_dump()
    # once it has trained, a different configuration is refused again, also one whose stages are others
    with pytest.raises(ConfigError, match="different configuration"):
        train(bad, tmp_path / "run", resume=True, quiet=True)
    two = resolve_config("acemsl", "smoke", overrides=["ppo.max_steps=64", "ppo.buffer_size=64", "env.t_max=10"],
                         stages=["stage2"], init_from=str(tmp_path / "run" / "stage1" / "final.pt"))
    with pytest.raises(ConfigError, match="different configuration"):
        train(two, tmp_path / "run", resume=True, quiet=True)


@pytest.mark.slow
def test_plot_draws_the_four_panels(tmp_path):
    from acemsl.plot import plot_runs

    cfg = resolve_config("ppo-aec", "smoke", overrides=["ppo.max_steps=384", "ppo.buffer_size=128"])
    train(cfg, tmp_path / "r", quiet=True)
    out = plot_runs([tmp_path / "r", tmp_path / "r"], tmp_path / "c.png")
    import matplotlib.image as mpimg

    img = mpimg.imread(out)
    assert img.shape[0] > 400 and img.std() > 0.05
    from acemsl.plot import cut_at, read_metrics

    steps = read_metrics(tmp_path / "r")[1]["steps"]
    assert len(steps) == 3
    assert cut_at({"steps": steps}, int(steps[1]) - 1)["steps"].tolist() == steps[:2].tolist()  # first row at/after
    assert cut_at({"steps": steps}, int(steps[1]))["steps"].tolist() == steps[:2].tolist()
    assert len(cut_at({"steps": steps}, 10**9)["steps"]) == 3
    assert os.path.getsize(plot_runs([tmp_path / "r"], tmp_path / "cut.png", max_steps=int(steps[0]))) > 10_000
    # bands of quantities in [0, 1] stay there; the reward's does not
    from acemsl.plot import band_limits

    lo, hi = band_limits("tdl_mean", np.array([0.1, 0.9]), np.array([0.3, 0.3]))
    assert lo.tolist() == pytest.approx([0.0, 0.6]) and hi.tolist() == pytest.approx([0.4, 1.0])
    assert band_limits("reward", np.array([0.1]), np.array([0.3]))[0].tolist() == pytest.approx([-0.2])


@pytest.mark.slow
def test_ppo_lstm_learns_a_task_that_needs_memory():
    """A cue shown only at the first step decides the reward three steps later: without memory
    the success rate stays near 0.5; PPO + LSTM must exceed 0.9."""
    from acemsl.algo.ppo import PPO
    from toy_env import MemoryCueEnv  # tests/toy_env.py
    from acemsl.config import PPOConfig
    from acemsl.nn import ActorCritic, NetConfig

    torch.manual_seed(0)
    torch.set_num_threads(os.cpu_count() or 1)  # do not inherit another test's setting
    env = MemoryCueEnv(n_envs=32, delay=3)
    net = ActorCritic(NetConfig(image_size=36, vector_size=2, hidden_units=64, memory_size=64, shared_encoder=True))
    ppo = PPO(net, PPOConfig(batch_size=256, buffer_size=1024, learning_rate=1e-3, time_horizon=32, sequence_length=16,
                             max_steps=30000, beta=0.001), seed=0)
    obs, _ = env.reset(seed=0)
    ppo.start(env, obs)
    blocks, history = [], []
    while ppo.steps < 14000:
        b = ppo.collect(env)
        blocks.append(b)
        history += [e["success"] for e in b.episodes]
        if sum(x.steps for x in blocks) >= 1024:
            ppo.update(blocks)
            blocks = []
    assert np.mean(history[:200]) < 0.65
    assert np.mean(history[-300:]) > 0.9


@pytest.mark.slow
def test_ppo_learns_to_reach_a_visible_target_on_a_small_cts(tmp_path):
    """Target always in plain view (epsilon = 0), 36x36 images, 10 s episodes: an untrained policy
    almost never reaches it; after 32k agent steps the success rate must be clearly higher."""
    cfg = resolve_config("ppo-no-aec", "smoke", seed=0, overrides=[
        "env.sim.n_envs=16", "env.t_max=100", "stages.0.curriculum.epsilon0=0.0", "ppo.max_steps=32768",
        "ppo.buffer_size=2048", "ppo.batch_size=512", "ppo.num_epoch=3", "ppo.time_horizon=64",
        "net.hidden_units=64", "net.memory_size=64"])
    run = train(cfg, tmp_path / "run", quiet=True)
    import csv

    with open(run / "stage1" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    success = [float(r["success"]) if r["success"] not in ("", "nan") else 0.0 for r in rows]
    assert np.mean(success[:2]) < 0.05
    assert np.mean(success[-3:]) > 0.2  # seen: 0.26 (1 torch thread) to 0.5 (2 threads)


@pytest.mark.slow
def test_sac_aec_trains_through_the_same_pipeline(tmp_path):
    cfg = resolve_config("sac-aec", "smoke", overrides=["sac.max_steps=300", "sac.log_every=100", "sac.hidden_units=32",
                                                        "sac.warmup_steps=64"])
    run = train(cfg, tmp_path / "sac", quiet=True)
    ck = load_checkpoint(run / "stage1" / "final.pt")
    assert ck["steps"] >= 300 and "log_entcoef" in ck["net"]
    rows = _rows(run, "stage1")
    assert len(rows) >= 2  # one row per 100 steps, at collection granularity (256 steps)
    from acemsl.evaluate import evaluate_cell, load_eval_policy

    policy = load_eval_policy(run)
    kw = dict(tdl=0.3, drones=1, room="5x5x3", episodes=2, seed=0, n_envs=2, t_max=10)
    first, again = [], []
    res = evaluate_cell(policy, **kw, record=first)
    torch.randn(100)  # the global generator moved on: a cell's sampling still follows its own seed only
    assert evaluate_cell(policy, **kw, record=again) == res and again == first and res.episodes == 2
    other = []
    evaluate_cell(policy, **{**kw, "seed": 1}, record=other)
    assert other != first


@pytest.mark.slow
def test_sac_on_a_frozen_pretrained_encoder_trains_evaluates_and_resumes(tmp_path):
    from acemsl.evaluate import evaluate_cell, load_eval_policy
    from acemsl.nn import NatureCNN
    from acemsl.train import save_encoder

    over = ["sac.max_steps=300", "sac.log_every=100", "sac.hidden_units=32", "sac.warmup_steps=64"]
    base = resolve_config("sac-aec", "smoke", overrides=over)
    size, width = base.env.sim.image_size, base.net.hidden_units
    torch.manual_seed(5)
    enc = NatureCNN(size, width)
    save_encoder(tmp_path / "enc.pt", enc, size)
    cfg = resolve_config("sac-aec", "smoke", overrides=over + [f"net.encoder.init={tmp_path / 'enc.pt'}", "net.encoder.freeze=true"])
    run = train(cfg, tmp_path / "sac", quiet=True, until=150)
    train(cfg, run, resume=True, quiet=True)
    assert "resumed from" in (run / "stage1" / "events.log").read_text()
    net = load_checkpoint(run / "stage1" / "final.pt")["net"]
    for k, v in enc.state_dict().items():
        assert torch.equal(net["encoder." + k], v), k  # the file's encoder, never trained
    assert not any(".cnn." in k for k in net)  # actor and twin Q read its features
    ck = load_checkpoint(sorted((run / "stage1" / "checkpoints").glob("ckpt_*.pt"))[-1])
    buffer = ck["ppo"]["buffer"]  # the learner's state (PPO's or, here, SAC's) under its historical key
    assert buffer["feat"].shape[1:] == (width,) and "image" not in buffer and "next_image" not in buffer
    res = evaluate_cell(load_eval_policy(run), tdl=0.3, drones=1, room="5x5x3", episodes=2, seed=0, n_envs=2, t_max=10)
    assert res.episodes == 2


@pytest.mark.slow
def test_start_near_episodes_are_logged_apart_and_an_older_metrics_file_keeps_its_columns(tmp_path):
    import csv

    over = ["ppo.max_steps=512", "ppo.buffer_size=128", "env.t_max=20", "env.sim.start_near.share=1.0",
            "stages.0.curriculum.kind=fixed", "stages.0.curriculum.epsilon0=1.0"]
    cfg = resolve_config("ppo-aec", "smoke", seed=2, overrides=over)
    run = tmp_path / "near"
    train(cfg, run, quiet=True, until=256)
    path = run / "stage1" / "metrics.csv"
    with open(path) as f:
        rows = list(csv.DictReader(f))
    assert "start_near_sr" in rows[0]
    near = [float(r["start_near_sr"]) for r in rows if r["start_near_sr"] not in ("", "nan")]
    assert near and all(0.0 <= v <= 1.0 for v in near)  # every target hidden, (nearly) every team started near it
    # a run begun before the columns start_near_sr, aux_loss and bc_loss existed: on resume its file
    # takes the new columns, empty in the old rows
    with open(path) as f:
        old = [",".join(line.split(",")[:-3]) for line in f.read().splitlines()]
    path.write_text("\n".join(old) + "\n")
    train(cfg, run, resume=True, quiet=True)
    with open(path) as f:
        table = list(csv.reader(f))
    assert table[0][-3:] == ["start_near_sr", "aux_loss", "bc_loss"] and len(table) > len(old)
    assert {len(r) for r in table} == {len(table[0])}
    assert [r[-3:] for r in table[1:len(old)]] == [["", "", ""]] * (len(old) - 1)
    assert any(r[-3] not in ("", "nan") for r in table[len(old):])


@pytest.mark.slow
def test_aux_target_head_learns_the_labels_and_stays_out_of_the_export(tmp_path):
    """ppo.aux_target (an extension): the head's loss falls on a fixed block; a run with it starts
    from a checkpoint without it, logs aux_loss, and exports the same policy graph as without it."""
    import acemsl
    from acemsl.algo.ppo import PPO
    from acemsl.config import PPOConfig
    from acemsl.export import OnnxPolicy, export_onnx, load_policy_net
    from acemsl.nn import ActorCritic, NetConfig

    torch.manual_seed(0)
    env = acemsl.make_env({"sim": {"n_envs": 4, "image_size": 36}, "t_max": 40, "epsilon": 0.5}, seed=0)
    net = ActorCritic(NetConfig(image_size=36, vector_size=17, hidden_units=64, memory_size=64, aux_dim=4))
    ppo = PPO(net, PPOConfig(batch_size=64, buffer_size=128, learning_rate=1e-3, time_horizon=32, sequence_length=16,
                             aux_target={"weight": 1.0}), seed=0)
    obs, _ = env.reset(seed=0)
    ppo.start(env, obs)
    block = ppo.collect(env)
    assert block.aux.shape == (32, 4, 4) and np.isfinite(block.aux.numpy()).all()
    losses = [ppo.update([block])["aux_loss"] for _ in range(12)]
    assert losses[-1] < 0.5 * losses[0], losses
    with pytest.raises(ValueError, match="no auxiliary head"):
        ActorCritic(NetConfig(image_size=36, hidden_units=64, memory_size=64)).forward_aux(None, None, None)

    plain = train(resolve_config("ppo-aec", "smoke", seed=1, overrides=SMOKE), tmp_path / "plain", quiet=True)
    init = load_checkpoint(plain / "stage1" / "final.pt")["net"]
    assert not any(k.startswith("aux_head.") for k in init)  # checkpoints without the extension are unchanged
    cfg = resolve_config("acemsl", "smoke", seed=2, overrides=SMOKE + ["ppo.aux_target.weight=0.5"], stages=["stage2"],
                         init_from=str(plain / "stage1" / "final.pt"))
    run = train(cfg, tmp_path / "aux", quiet=True)
    w = _weights(run, "stage2")
    assert w["aux_head.weight"].shape == (4, cfg.net.memory_size // 2)  # on the policy LSTM output
    import csv

    with open(run / "stage2" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert all(np.isfinite(float(r["aux_loss"])) and float(r["aux_loss"]) >= 0 for r in rows)
    with open(plain / "stage1" / "metrics.csv") as f:
        assert all(r["aux_loss"] == "nan" for r in csv.DictReader(f))
    # the exported graph has the policy only: the same inputs and outputs as a run without the head
    a = OnnxPolicy(export_onnx(load_policy_net(run), tmp_path / "aux.onnx", deterministic=True))
    b = OnnxPolicy(export_onnx(load_policy_net(plain), tmp_path / "plain.onnx", deterministic=True))
    assert [i.name for i in a.session.get_outputs()] == [i.name for i in b.session.get_outputs()]


@pytest.mark.slow
def test_a_pretrained_encoder_starts_both_cnns_and_bad_files_are_refused(tmp_path):
    """net.encoder.init (an extension): a fresh run's policy and critic CNNs start from the file;
    a missing file, another format or another image size is refused naming the field."""
    from acemsl.config import ConfigError
    from acemsl.nn import NatureCNN
    from acemsl.train import load_encoder, save_encoder

    smoke = resolve_config("ppo-aec", "smoke")
    size, width = smoke.env.sim.image_size, smoke.net.hidden_units
    torch.manual_seed(3)
    enc = NatureCNN(size, width)
    save_encoder(tmp_path / "enc.pt", enc, size, note="test")
    runs = {}
    for name, extra in (("pre", [f"net.encoder.init={tmp_path / 'enc.pt'}"]), ("plain", [])):
        cfg = resolve_config("ppo-aec", "smoke", seed=1, overrides=SMOKE + ["net.shared_encoder=false"] + extra)
        run = train(cfg, tmp_path / name, quiet=True, until=0)  # paused before the first update
        ckpt = sorted((run / "stage1" / "checkpoints").glob("ckpt_*.pt"))[-1]
        runs[name] = load_checkpoint(ckpt)["ppo"]["net"]
    want = enc.state_dict()
    for prefix in ("pi_encoder.", "v_encoder."):
        for k, v in want.items():
            assert torch.equal(runs["pre"][prefix + k], v)
    assert not torch.equal(runs["plain"]["pi_encoder.dense.0.weight"], want["dense.0.weight"])
    with pytest.raises(ConfigError, match=r"net.encoder.init: .* does not exist"):
        load_encoder(tmp_path / "missing.pt", size, width)
    with pytest.raises(ConfigError, match="not an acemsl encoder file"):
        load_encoder(sorted((tmp_path / "plain" / "stage1" / "checkpoints").glob("ckpt_*.pt"))[-1], size, width)
    save_encoder(tmp_path / "enc64.pt", NatureCNN(64, width), 64)
    with pytest.raises(ConfigError, match=r"64x64 images; this run renders .*env.sim.image_size"):
        load_encoder(tmp_path / "enc64.pt", size, width)
    # frozen (net.encoder.freeze): PPO trains the rest and leaves both CNNs as they started
    cfg = resolve_config("ppo-aec", "smoke", seed=1, overrides=SMOKE + [
        "net.shared_encoder=false", f"net.encoder.init={tmp_path / 'enc.pt'}", "net.encoder.freeze=true"])
    final = _weights(train(cfg, tmp_path / "frozen", quiet=True), "stage1")
    for prefix in ("pi_encoder.", "v_encoder."):
        for k, v in want.items():
            assert torch.equal(final[prefix + k], v)
    assert not torch.equal(final["mu.weight"], runs["pre"]["mu.weight"])
    with pytest.raises(ConfigError, match="net.encoder: stage 'stage1' trains SAC.*must be frozen"):  # refused on load
        resolve_config("sac-aec", "smoke", seed=1, overrides=[f"net.encoder.init={tmp_path / 'enc.pt'}"])
    with pytest.raises(ConfigError, match="net.critic_target: stage 'stage1' trains SAC"):
        resolve_config("sac-aec", "smoke", seed=1, overrides=["net.critic_target=true"])
    with pytest.raises(ConfigError, match=rf"of {width} outputs; this run's is {width + 1} \(net.hidden_units\)"):
        load_encoder(tmp_path / "enc.pt", size, width + 1)


@pytest.mark.slow
def test_an_asymmetric_critic_reads_the_target_and_the_policy_does_not(tmp_path):
    """net.critic_target (an extension): the critic's value moves with the privileged label and
    the policy's action does not; PPO feeds the labels and trains their weights; a run with it
    starts from a checkpoint and from an ONNX file without it (the critic keeps its old weights,
    the new columns start at 0), resumes, and exports the policy graph of a run without it."""
    import acemsl
    from acemsl.algo.ppo import PPO
    from acemsl.config import PPOConfig
    from acemsl.export import OnnxPolicy, export_onnx, load_policy_net
    from acemsl.nn import ActorCritic, NetConfig
    from acemsl.train import CRITIC_INPUT, build_net, fit_extensions, stage_env_config

    torch.manual_seed(0)
    cfg = NetConfig(image_size=36, vector_size=17, hidden_units=64, memory_size=64, critic_extra=4)
    net = ActorCritic(cfg)
    with torch.no_grad():
        net.v.mlp[0].weight[:, -4:].normal_()
    img = torch.randint(0, 255, (1, 3, 3, 36, 36), dtype=torch.uint8)
    vec = torch.randn(1, 3, 17)
    state = net.initial_state(3)
    lab_a, lab_b = torch.zeros(1, 3, 4), torch.ones(1, 3, 4)
    mu_a, _, v_a, _ = net(img, vec, state, privileged=lab_a)
    mu_b, _, v_b, _ = net(img, vec, state, privileged=lab_b)
    assert torch.equal(mu_a, mu_b) and not torch.allclose(v_a, v_b)
    assert torch.allclose(net.value(img, vec, state, privileged=lab_b)[0], v_b)
    with pytest.raises(ValueError, match="critic_extra"):
        net(img, vec, state)
    with pytest.raises(ValueError, match="critic_extra"):
        ActorCritic(NetConfig(image_size=36, hidden_units=64, memory_size=64)).value(img, vec, state, privileged=lab_a)

    env = acemsl.make_env({"sim": {"n_envs": 4, "image_size": 36}, "t_max": 12, "epsilon": 0.5}, seed=0)
    ppo = PPO(ActorCritic(cfg), PPOConfig(batch_size=64, buffer_size=128, learning_rate=1e-3, time_horizon=32,
                                          sequence_length=16), seed=0)
    obs, _ = env.reset(seed=0)
    ppo.start(env, obs)
    block = ppo.collect(env)  # t_max 12 < 32 steps: truncated episodes take the final labels
    assert block.truncated.any() and block.aux.shape == (32, 4, 4)
    before = ppo.net.v.mlp[0].weight[:, -4:].clone()
    ppo.update([block])
    assert not torch.equal(before, ppo.net.v.mlp[0].weight[:, -4:])

    plain = train(resolve_config("ppo-aec", "smoke", seed=1, overrides=SMOKE), tmp_path / "plain", quiet=True)
    init = _weights(plain, "stage1")
    run_cfg = resolve_config("acemsl", "smoke", seed=2, overrides=SMOKE + ["net.critic_target=true"], stages=["stage2"],
                             init_from=str(plain / "stage1" / "final.pt"))
    base = run_cfg.net.hidden_units + 17
    fitted = fit_extensions(build_net(run_cfg, run_cfg.stages[0], stage_env_config(run_cfg, run_cfg.stages[0])), init)
    assert torch.equal(fitted[CRITIC_INPUT][:, :base], init[CRITIC_INPUT]) and not fitted[CRITIC_INPUT][:, base:].any()
    paused = train(run_cfg, tmp_path / "asym", quiet=True, until=1)  # one update from the plain checkpoint
    assert not (paused / "stage2" / "final.pt").exists()
    resumed = train(run_cfg, tmp_path / "asym", quiet=True, resume=True)
    assert _weights(resumed, "stage2")[CRITIC_INPUT].shape == (init[CRITIC_INPUT].shape[0], base + 4)
    assert (resumed / "stage2" / "final.pt").is_file()
    a = OnnxPolicy(export_onnx(load_policy_net(resumed), tmp_path / "asym.onnx", deterministic=True))
    b = OnnxPolicy(export_onnx(load_policy_net(plain), tmp_path / "plain.onnx", deterministic=True))
    assert [i.name for i in a.session.get_inputs()] == [i.name for i in b.session.get_inputs()]
    assert [i.name for i in a.session.get_outputs()] == [i.name for i in b.session.get_outputs()]
    # from an ONNX file: the critic copies the policy's first layer and the label columns are 0
    onnx_cfg = resolve_config("acemsl", "smoke", seed=2, overrides=SMOKE + ["net.critic_target=true"],
                              stages=["stage2"], init_from=str(tmp_path / "plain.onnx"))
    from acemsl.train import onnx_init_weights

    ow = onnx_init_weights(onnx_cfg, onnx_cfg.stages[0], tmp_path / "plain.onnx")
    assert torch.equal(ow[CRITIC_INPUT][:, :base], ow["pi.mlp.0.weight"]) and not ow[CRITIC_INPUT][:, base:].any()


def test_the_built_networks_architecture_is_the_configs():
    """NetConfig takes the architecture from NetworkConfig (the same fields, the same defaults)."""
    from dataclasses import fields

    from acemsl.config import NetworkConfig
    from acemsl.nn import NetConfig

    shared = [f for f in fields(NetConfig) if f.name in NetworkConfig.model_fields]
    assert {f.name for f in shared} == {"hidden_units", "num_layers", "memory_size", "use_lstm", "shared_encoder", "normalize",
                                        "input_norm"}
    assert all(f.default == NetworkConfig.model_fields[f.name].default for f in shared)
    net = NetworkConfig(hidden_units=64, num_layers=1, memory_size=32, shared_encoder=True, normalize=False, input_norm="both")
    got = NetConfig.of(net, image_size=36, vector_size=14)
    assert (got.hidden_units, got.num_layers, got.memory_size, got.shared_encoder, got.normalize, got.input_norm) == \
        (64, 1, 32, True, False, "both")
    assert (got.image_size, got.vector_size, got.lstm_hidden) == (36, 14, 16)


def test_runs_logged_at_different_steps_are_averaged_at_the_same_steps():
    from acemsl.plot import group_curve

    a = {"steps": np.array([0.0, 10.0, 20.0]), "tdl_mean": np.array([0.0, 1.0, 2.0]), "tdl_std": np.array([0.1, 0.2, 0.3])}
    b = {"steps": np.array([0.0, 5.0, 15.0, 30.0]), "tdl_mean": np.array([0.0, 5.0, 15.0, 30.0])}
    x, mean, band = group_curve([a, b], "tdl_mean", "tdl_std")
    assert x.tolist() == [0.0, 10.0, 20.0]  # the first run's steps, to where the shorter run ends
    assert mean.tolist() == pytest.approx([0.0, (1 + 10) / 2, (2 + 20) / 2])  # b interpolated at 10 and 20
    assert band.tolist() == pytest.approx([0.0, 4.5, 9.0])  # the std over the two runs
    x, mean, band = group_curve([b, a], "tdl_mean")
    assert x.tolist() == [0.0, 5.0, 15.0]  # a ends at 20: b's 30 is cut
    x, mean, band = group_curve([a], "tdl_mean", "tdl_std")
    assert band.tolist() == [0.1, 0.2, 0.3]  # one run: its spread over environments


def test_last_stage_must_name_a_stage(tmp_path):
    cfg = resolve_config("acemsl", "smoke")
    with pytest.raises(ConfigError, match=r"last_stage: 'stage3' is not a stage of this configuration \(\['stage1', 'stage2'\]\)"):
        train(cfg, tmp_path / "r", last_stage="stage3")
    assert not (tmp_path / "r").exists()  # refused before anything is written
