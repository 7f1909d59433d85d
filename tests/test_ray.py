"""Scale-out on a local Ray instance (loopback, 2 CPUs): training, worker failure, resume."""

from __future__ import annotations

import csv
import json
import os
import signal
import threading
import time

import pytest
import ray

from acemsl.config import ConfigError
from acemsl.distributed import RayOptions, split_envs
from acemsl.train import load_checkpoint, resolve_config, train

pytestmark = pytest.mark.slow  # a Ray instance and training runs

SMOKE = ["ppo.buffer_size=128", "env.t_max=30", "env.sim.n_envs=2"]


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, _node_ip_address="127.0.0.1",
             runtime_env={"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}})
    yield RayOptions(workers=2)
    ray.shutdown()


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_split_envs_covers_every_environment_once():
    groups = split_envs(18, 4)
    assert [g.stop - g.start for g in groups] == [5, 5, 4, 4]
    assert groups[0].start == 0 and groups[-1].stop == 18
    assert all(a.stop == b.start for a, b in zip(groups, groups[1:]))
    with pytest.raises(ConfigError, match="workers"):
        split_envs(2, 3)


def test_two_workers_train_and_survive_a_killed_worker(local_ray, tmp_path):
    cfg = resolve_config("ppo-aec", "smoke", seed=1, overrides=SMOKE + ["ppo.max_steps=1536"])
    run = tmp_path / "run"
    info = run / "stage1" / "ray_workers.json"
    metrics = run / "stage1" / "metrics.csv"
    killed = {}

    def killer():  # SIGKILL worker 0's process once the run has written its first metric row
        deadline = time.time() + 300
        while time.time() < deadline:
            if info.exists() and metrics.exists() and len(_rows(metrics)) >= 1:
                pid = json.loads(info.read_text())[0]["pid"]
                os.kill(pid, signal.SIGKILL)
                killed["pid"] = pid
                return
            time.sleep(0.05)

    t = threading.Thread(target=killer)
    t.start()
    train(cfg, run, quiet=True, ray=local_ray)
    t.join()
    assert "pid" in killed, "the run ended before a worker could be killed"
    workers = json.loads(info.read_text())
    assert [w["group"] for w in workers] == [0, 1] and [w["n_envs"] for w in workers] == [1, 1]
    assert workers[0]["restarts"] == 1 and workers[0]["pid"] != killed["pid"]
    assert workers[1]["restarts"] == 0
    assert "ray worker 0 (environments 0-0) failed" in (run / "stage1" / "events.log").read_text()
    final = load_checkpoint(run / "stage1" / "final.pt")
    assert final["steps"] >= 1536
    rows = _rows(metrics)
    assert len(rows) >= 6 and int(rows[-1]["steps"]) == final["steps"]
    assert all(0.0 <= float(r["tdl_mean"]) <= 1.0 for r in rows)
    ckpt = load_checkpoint(sorted((run / "stage1" / "checkpoints").glob("ckpt_*.pt"))[-1])
    assert len(ckpt["ray_workers"]) == 2 and "env" not in ckpt  # per-worker env and curriculum state

    from acemsl.plot import plot_runs

    png = plot_runs([run], tmp_path / "curves.png")
    assert os.path.getsize(png) > 10_000


def test_a_ray_run_resumes_from_its_checkpoint_and_refuses_the_local_trainer(local_ray, tmp_path):
    cfg = resolve_config("ppo-aec", "smoke", seed=2, overrides=SMOKE + ["ppo.max_steps=512"])
    run = train(cfg, tmp_path / "run", quiet=True, ray=local_ray)
    ckpts = sorted((run / "stage1" / "checkpoints").glob("ckpt_*.pt"))
    assert len(ckpts) == 4
    # as if the run had been interrupted after its second checkpoint
    for p in ckpts[2:] + [run / "stage1" / "final.pt"]:
        p.unlink()
    with pytest.raises(ConfigError, match="with --ray"):
        train(cfg, run, resume=True, quiet=True)
    with pytest.raises(ConfigError, match="--workers 2"):
        train(cfg, run, resume=True, quiet=True, ray=RayOptions(workers=1))
    train(cfg, run, resume=True, quiet=True, ray=local_ray)
    rows = _rows(run / "stage1" / "metrics.csv")
    assert [int(r["updates"]) for r in rows] == [1, 2, 3, 4]
    assert load_checkpoint(run / "stage1" / "final.pt")["steps"] == int(rows[-1]["steps"])


def test_a_worker_that_dies_during_a_checkpoint_is_restarted_and_asked_again(local_ray, tmp_path):
    from acemsl.distributed import RayCollector

    cfg = resolve_config("ppo-aec", "smoke", seed=3, overrides=SMOKE)
    logged = []
    col = RayCollector(cfg, 0, local_ray, tmp_path, log=logged.append)
    try:
        col.start()
        pid = json.loads((tmp_path / "ray_workers.json").read_text())[0]["pid"]
        os.kill(pid, signal.SIGKILL)
        states = col.get_state()
        assert len(states) == 2 and all(set(s) >= {"env", "curriculum", "memory"} for s in states)
        assert col.restarts == [1, 0] and col.lost_steps == 0
        assert "ray worker 0 (environments 0-0) failed" in logged[0] and "unfinished episodes" in logged[0]
        workers = json.loads((tmp_path / "ray_workers.json").read_text())
        assert workers[0]["pid"] != pid and workers[0]["restarts"] == 1
        # resuming from those states works on the live workers
        col.set_state(states)
        assert len(col.collect(_net(cfg))) == 2
    finally:
        col.close()


def _net(cfg):
    from acemsl.train import build_net, stage_env_config

    stage = cfg.stages[0]
    return build_net(cfg, stage, stage_env_config(cfg, stage))
