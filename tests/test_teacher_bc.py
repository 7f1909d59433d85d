"""ppo.teacher (an extension): a behaviour-cloning loss toward the scripted search teacher kept
during PPO. The loss pulls the policy to the teacher's labels, its weight follows its schedule, a
paused run resumes the teacher's routes exactly, and misuse is refused by name."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")

import acemsl  # noqa: E402
from acemsl.algo.ppo import PPO  # noqa: E402
from acemsl.config import ConfigError, PPOConfig  # noqa: E402
from acemsl.nn import ActorCritic, NetConfig  # noqa: E402
from acemsl.teacher import SearchTeacher  # noqa: E402
from acemsl.train import Trainer, load_checkpoint, resolve_config, train  # noqa: E402


@pytest.mark.slow
def test_bc_loss_pulls_the_policy_to_the_teachers_actions():
    torch.manual_seed(0)
    env = acemsl.make_env({"sim": {"n_envs": 3, "n_drones": 2, "image_size": 36}, "t_max": 60, "epsilon": 0.5}, seed=1)
    net = ActorCritic(NetConfig(image_size=36, vector_size=env.vector_size, hidden_units=64, memory_size=64))
    cfg = PPOConfig(batch_size=64, buffer_size=128, learning_rate=1e-3, time_horizon=32, sequence_length=16,
                    teacher={"weight": 5.0})
    ppo = PPO(net, cfg, seed=0)
    obs, _ = env.reset(seed=1)
    ppo.start(env, obs)
    with pytest.raises(ValueError, match="needs a teacher attached"):
        ppo.collect(env)
    ppo.teacher = SearchTeacher(env, voxel=0.1, margin=0.03)
    ppo.teacher.reset_envs(np.arange(env.E))
    # the labels are the teacher's actions in the states the student visits: replay them by hand
    probe = SearchTeacher(env, voxel=0.1, margin=0.03)
    first = probe.act()  # reads the state, moves nothing
    block = ppo.collect(env)
    assert block.teacher.shape == (32, 6, 4)
    assert torch.allclose(block.teacher[0], torch.from_numpy(first.reshape(6, 4)))
    assert float(block.teacher.abs().max()) <= 1.0 and float(block.teacher.abs().sum()) > 0
    losses = [ppo.update([block])["bc_loss"] for _ in range(15)]
    assert losses[-1] < 0.5 * losses[0], losses
    # the schedule: constant, or falling linearly to 0 over max_steps
    assert ppo.teacher_weight() == 5.0
    lin = PPO(net, cfg.model_copy(update={"teacher": cfg.teacher.model_copy(update={"schedule": "linear"}),
                                          "max_steps": 1000}), seed=0)
    lin.steps = 250
    assert lin.teacher_weight() == pytest.approx(3.75)
    lin.steps = 2000
    assert lin.teacher_weight() == 0.0
    env.close()


SMOKE = ["ppo.max_steps=512", "ppo.buffer_size=128", "env.t_max=30", "ppo.teacher.weight=1.0", "ppo.teacher.voxel=0.1"]


def _rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k not in ("wall_s", "steps_per_s")} for r in csv.DictReader(f)]


@pytest.mark.slow
def test_a_run_with_the_teacher_logs_its_loss_and_resumes_exactly(tmp_path):
    cfg = resolve_config("direct", "smoke", seed=5, overrides=SMOKE)  # one stage, two drones
    ref = train(cfg, tmp_path / "ref", quiet=True)
    run = tmp_path / "paused"
    train(cfg, run, quiet=True, until=200)
    stage = cfg.stages[0].name
    last = sorted((run / stage / "checkpoints").glob("ckpt_*.pt"))[-1]
    saved = load_checkpoint(last)["teacher"]
    assert tuple(saved["step_i"]["__ndarray__"].shape) == (cfg.env.sim.n_envs, 2)
    # a restore gives the teacher back its routes' progress (an untrained student seldom gets far
    # along them in the test's few steps: the state is set by hand here)
    data = load_checkpoint(last)
    step_i = np.arange(2 * cfg.env.sim.n_envs).reshape(-1, 2) % 4
    diverted = step_i == 1
    data["teacher"] = {"step_i": {"__ndarray__": torch.from_numpy(step_i)}, "diverted": {"__ndarray__": torch.from_numpy(diverted)}}
    trainer = Trainer(cfg, cfg.stages[0], run, 0, quiet=True)
    try:
        trainer.restore(data)
        assert np.array_equal(trainer.learner.teacher.step_i, step_i) and np.array_equal(trainer.learner.teacher.diverted, diverted)
    finally:
        trainer.close()
    train(cfg, run, resume=True, quiet=True)
    a, b = load_checkpoint(ref / stage / "final.pt")["net"], load_checkpoint(run / stage / "final.pt")["net"]
    for k, v in a.items():
        assert torch.equal(v, b[k]), k
    rows = _rows(ref / stage / "metrics.csv")
    assert rows == _rows(run / stage / "metrics.csv")
    assert all(np.isfinite(float(r["bc_loss"])) and float(r["bc_loss"]) > 0 for r in rows)
    assert "search teacher ready" in (ref / stage / "events.log").read_text()
    from acemsl.train import lineage

    # (the lineage entry keeps the name it had before ppo.teacher was a sub-config: model cards read it)
    assert lineage(ref / stage / "final.pt")[-1]["teacher_bc"] == {"weight": 1.0, "schedule": "constant", "speed": 0.6}


def test_the_teacher_is_refused_where_it_cannot_run(tmp_path):
    with pytest.raises(ConfigError, match=r"ppo.teacher: stage 'stage1' trains SAC"):
        resolve_config("sac-aec", "smoke", overrides=["ppo.teacher.weight=1.0"])
    with pytest.raises(ConfigError, match=r"ppo.teacher.weight: .*\(0, 100\]"):
        resolve_config("direct", "smoke", overrides=["ppo.teacher.weight=0"])
    with pytest.raises(ConfigError, match=r"ppo.teacher.weight: .*\(0, 100\]"):
        resolve_config("direct", "smoke", overrides=["ppo.teacher_bc=-1"])  # the legacy key, migrated
    with pytest.raises(ConfigError, match="ppo.teacher.schedule"):
        resolve_config("direct", "smoke", overrides=["ppo.teacher.weight=1", "ppo.teacher.schedule=cosine"])
    with pytest.raises(ConfigError, match=r"ppo.teacher_speed: .*ppo.teacher \(ppo.teacher.speed\); set ppo.teacher.weight"):
        resolve_config("direct", "smoke", overrides=["ppo.teacher_speed=1.0"])  # legacy, and the teacher is off


def test_the_legacy_teacher_keys_still_resolve():
    new = resolve_config("direct", "smoke", overrides=SMOKE + ["ppo.teacher.schedule=linear"])
    old = resolve_config("direct", "smoke", overrides=["ppo.max_steps=512", "ppo.buffer_size=128", "env.t_max=30",
                                                       "ppo.teacher_bc=1.0", "ppo.teacher_voxel=0.1",
                                                       "ppo.teacher_bc_schedule=linear"])
    assert old == new and new.ppo.teacher.voxel == 0.1 and new.ppo.teacher.schedule == "linear"
    assert resolve_config("direct", "smoke", overrides=["ppo.teacher_bc=0", "ppo.teacher_speed=0.6"]).ppo.teacher is None


@pytest.mark.slow
def test_training_across_rooms_with_the_teacher_and_randomisation_resumes_exactly(tmp_path):
    """The rooms experiment's environment (a room per episode, camera and appearance randomised)
    trains with the teacher's loss, and an interrupted run resumes to the same weights."""
    over = SMOKE + ["env.sim.layout_pool=[1, 3]", "env.sim.randomise.camera=training", "env.sim.randomise.appearance=training"]
    cfg = resolve_config("direct", "smoke", seed=2, overrides=over)
    assert cfg.env.sim.layout_pool == (1, 3)
    ref = train(cfg, tmp_path / "ref", quiet=True)
    run = tmp_path / "run"
    train(cfg, run, quiet=True, until=256)
    train(cfg, run, resume=True, quiet=True)
    stage = cfg.stages[-1].name
    a = load_checkpoint(ref / stage / "final.pt")["net"]
    b = load_checkpoint(run / stage / "final.pt")["net"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
