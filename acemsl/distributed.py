"""Scale-out on Ray: rollout workers as actors, one learner (``acemsl train ... --ray [ADDRESS]``).

The algorithm is the single-machine trainer's (same methods, configs, run directory and metrics):
the ``cfg.env.sim.n_envs`` environments are split into ``workers`` contiguous groups; each group
lives in one Ray actor (:class:`RolloutWorker`) with its own copy of the policy on the CPU and its
own per-environment curriculum. One round is synchronous and on-policy:

1. the learner puts its weights in the object store once (``ray.put``);
2. every worker loads them and collects one block of ``time_horizon`` decision steps;
3. the learner updates the observation normaliser with the blocks' vectors (as the local trainer
   does after each block) and, once ``buffer_size`` agent steps are buffered, runs PPO's update.

With one worker this is the local trainer with the rollout moved to another process (its random
streams differ, so the numbers are not bit-identical). Worker failure: when a worker dies (its
process killed, its node lost) the learner starts a new actor for the same environment group,
with new environments (seeded from the group and the restart count) and the group's curriculum
state from the last round it reported. Lost: that worker's block of the failed round (at most
``time_horizon`` steps per environment of the group) and its unfinished episodes, which are not
counted by the curriculum. Training goes on. A worker that dies while the learner checkpoints or
resumes is restarted the same way (nothing of a block is lost then), and the call is made again
on the new actor: a checkpoint then holds the new worker's fresh environments.

Ray is imported only here, and this module only when ``--ray`` is given; without Ray installed,
:class:`RayOptions` raises :class:`~acemsl.config.ConfigError` naming the extra to install.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from acemsl.config import ConfigError

__all__ = ["RayOptions", "RolloutWorker", "RayCollector", "init_ray", "import_ray", "split_envs"]

RAY_MISSING = '--ray: Ray is not installed; install the extra with pip install -e ".[ray]"'


def import_ray():
    """The ``ray`` module, or :class:`ConfigError` (:data:`RAY_MISSING`) when it is not installed."""
    try:
        import ray
    except ModuleNotFoundError as err:
        if err.name != "ray":  # Ray is there but broken: not the user's choice of options
            raise
        raise ConfigError(RAY_MISSING) from None
    return ray


@dataclass
class RayOptions:
    """How to run on Ray. ``address``: ``None`` or ``"local"`` starts a private local instance bound
    to loopback; ``"auto"`` or ``HOST:PORT`` joins a running cluster (``ray start --head``)."""

    address: str | None = None
    workers: int = 2
    cpus_per_worker: float = 1.0
    num_cpus: int | None = None  # CPUs of a local instance (default: all of this machine)
    timeout_s: float = 600.0  # a round slower than this counts as a failed worker

    def __post_init__(self) -> None:
        import_ray()  # fail before anything starts when Ray is not installed


def split_envs(n_envs: int, workers: int) -> list[slice]:
    """Contiguous, near-equal groups of environments, one per worker."""
    if workers < 1:
        raise ConfigError(f"workers: must be >= 1, got {workers}")
    if n_envs < workers:
        raise ConfigError(f"workers: {workers} workers need at least as many environments (env.sim.n_envs = {n_envs})")
    sizes = [n_envs // workers + (i < n_envs % workers) for i in range(workers)]
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def init_ray(options: RayOptions) -> bool:
    """Connect to (or start) Ray once per process; True when this call started it."""
    ray = import_ray()

    if ray.is_initialized():
        return False
    env_vars = {k: os.environ[k] for k in ("MUJOCO_GL", "PYOPENGL_PLATFORM") if k in os.environ}
    env_vars.setdefault("MUJOCO_GL", "egl")
    kw = dict(include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env_vars})
    if options.address in (None, "", "local"):
        kw.update(num_cpus=options.num_cpus, _node_ip_address="127.0.0.1")  # a private instance on loopback
    else:
        kw.update(address=options.address)
    ray.init(**kw)
    return True


class RolloutWorker:
    """A group of environments with a CPU copy of the policy (run as a Ray actor)."""

    def __init__(self, cfg_json: str, stage_index: int, group: int, n_envs: int, seed: int,
                 reset_seed: int, curriculum_state: dict | None = None):
        os.environ.setdefault("MUJOCO_GL", "egl")
        torch.set_num_threads(1)  # small-batch inference; leaves the cores to the renderer
        from acemsl.algo.ppo import PPO
        from acemsl.config import TrainConfig, validate
        from acemsl.curriculum import make_curriculum
        from acemsl.env.cts import CTSVecEnv
        from acemsl.registry import build_net, stage_env_config

        cfg = validate(TrainConfig, json.loads(cfg_json))
        stage = cfg.stages[stage_index]
        env_cfg = stage_env_config(cfg, stage)
        env_cfg = env_cfg.model_copy(update={"sim": env_cfg.sim.model_copy(update={"n_envs": n_envs})})
        self.group = group
        torch.manual_seed(seed)
        self.env = CTSVecEnv(env_cfg, seed=seed)
        self.curriculum = make_curriculum(stage.curriculum, self.env.E)
        if curriculum_state is not None:
            # episodes that were running when the previous worker died are lost, not failed
            self.curriculum.load_state_dict({**curriculum_state, "running": [False] * self.env.E})
        self.curriculum.attach(self.env)
        self.net = build_net(cfg, stage, env_cfg)
        self.ppo = PPO(self.net, cfg.ppo, "cpu", seed=seed)
        self.version = -1
        obs, _ = self.env.reset(seed=reset_seed)
        self.ppo.start(self.env, obs)

    def info(self) -> dict:
        import socket

        return {"group": self.group, "pid": os.getpid(), "host": socket.gethostname(), "n_envs": self.env.E}

    def collect(self, weights, version: int):
        """Load ``weights`` (unless already at ``version``), collect one block; return it with the
        curriculum's per-environment arrays and state."""
        if version != self.version:
            self.net.load_state_dict(weights)
            self.version = version
        t0 = time.perf_counter()
        block = self.ppo.collect(self.env)
        cur = self.curriculum
        summary = {"epsilon": cur.epsilon.copy(), "success_count": cur.success_count.copy(),
                   "finished_count": cur.finished_count.copy(), "state": cur.state_dict(),
                   "collect_s": time.perf_counter() - t0}
        return block, summary

    def get_state(self) -> dict:
        return {"env": self.env.get_state(), "curriculum": self.curriculum.state_dict(),
                "memory": [m.clone() for m in self.ppo.mem], "gen": self.ppo.gen.get_state(),
                "torch_rng": torch.get_rng_state()}

    def set_state(self, state: dict) -> None:
        self.ppo.obs = self.env.set_state(state["env"])
        self.curriculum.load_state_dict(state["curriculum"])
        self.ppo.mem = tuple(m.clone() for m in state["memory"])
        self.ppo.gen.set_state(state["gen"])
        torch.set_rng_state(state["torch_rng"])

    def close(self) -> None:
        self.env.close()


class RayCollector:
    """The learner's side: starts the workers, runs rounds, restarts dead workers."""

    def __init__(self, cfg, stage_index: int, options: RayOptions, run_dir: Path, log=print):
        ray = import_ray()

        self.ray, self.cfg, self.stage_index, self.opt, self.log = ray, cfg, stage_index, options, log
        stage = cfg.stages[stage_index]
        if stage.algo != "ppo":
            raise ConfigError(f"stages[{stage_index}].algo: --ray runs PPO stages only, got {stage.algo!r}")
        self.groups = split_envs(cfg.env.sim.n_envs, options.workers)
        self.dir = Path(run_dir)
        self.cfg_json = cfg.model_dump_json()
        self.restarts = [0] * len(self.groups)
        self.lost_steps = 0
        self.version = 0
        self._weights_ref = None
        init_ray(options)
        self._remote = ray.remote(num_cpus=options.cpus_per_worker)(RolloutWorker)
        self.summaries: list[dict | None] = [None] * len(self.groups)
        self.workers = [None] * len(self.groups)
        self.collect_s = [0.0] * len(self.groups)

    # -- workers
    def _seeds(self, g: int) -> tuple[int, int]:
        ss = np.random.SeedSequence([self.cfg.seed, self.stage_index, 1000 + g, self.restarts[g]])
        a, b = ss.generate_state(2)
        return int(a), int(b)

    def _spawn(self, g: int, curriculum_state: dict | None = None):
        seed, reset_seed = self._seeds(g)
        sl = self.groups[g]
        w = self._remote.remote(self.cfg_json, self.stage_index, g, sl.stop - sl.start,
                                                   seed, reset_seed, curriculum_state)
        self.workers[g] = w
        return w

    def start(self) -> None:
        for g in range(len(self.groups)):
            self._spawn(g)
        self._write_workers()

    def _write_workers(self) -> None:
        infos = self.ray.get([w.info.remote() for w in self.workers], timeout=self.opt.timeout_s)
        for i, r in zip(infos, self.restarts):
            i["restarts"] = r
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = self.dir / ".ray_workers.json.tmp"
        tmp.write_text(json.dumps(infos, indent=1))
        os.replace(tmp, self.dir / "ray_workers.json")

    def _restart(self, g: int, err: Exception, during_round: bool = True) -> None:
        self.restarts[g] += 1
        sl = self.groups[g]
        if during_round:
            self.lost_steps += (sl.stop - sl.start) * self.cfg.stages[self.stage_index].n_drones * self.cfg.ppo.time_horizon
            lost = "its block of this round is lost"
        else:
            lost = "its unfinished episodes are lost"
        self.log(f"ray worker {g} (environments {sl.start}-{sl.stop - 1}) failed ({type(err).__name__}); "
                 f"restart {self.restarts[g]}, {lost}")
        try:
            self.ray.kill(self.workers[g], no_restart=True)
        except Exception:  # already gone
            pass
        state = self.summaries[g]["state"] if self.summaries[g] is not None else None
        self._spawn(g, state)
        try:
            self._write_workers()
        except Exception as err2:  # another worker is failing too: its own round will restart it
            self.log(f"ray workers: could not list the workers after the restart ({type(err2).__name__})")

    def _failures(self) -> tuple[type[Exception], ...]:
        e = self.ray.exceptions
        return (e.RayActorError, e.GetTimeoutError, e.WorkerCrashedError, e.ObjectLostError)

    def _call_each(self, method: str, args: list[tuple] | None = None) -> list:
        """Call ``method`` on every worker (outside a round: checkpoint, resume). A worker that dies
        meanwhile is restarted (from the curriculum state of its last round) and asked once more."""
        args = args or [()] * len(self.workers)
        futures = [getattr(w, method).remote(*a) for w, a in zip(self.workers, args)]
        out = []
        for g, f in enumerate(futures):
            try:
                out.append(self.ray.get(f, timeout=self.opt.timeout_s))
            except self._failures() as err:
                self._restart(g, err, during_round=False)
                out.append(self.ray.get(getattr(self.workers[g], method).remote(*args[g]), timeout=self.opt.timeout_s))
        return out

    # -- rounds
    def collect(self, net) -> list:
        """One round: every live worker's block (a failed worker's block is dropped)."""
        ray = self.ray
        state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
        self._weights_ref = ray.put(state)
        self.version += 1
        futures = [w.collect.remote(self._weights_ref, self.version) for w in self.workers]
        blocks = []
        for g, f in enumerate(futures):
            try:
                block, summary = ray.get(f, timeout=self.opt.timeout_s)
            except self._failures() as err:
                self._restart(g, err)
                continue
            self.summaries[g] = summary
            self.collect_s[g] = summary["collect_s"]
            blocks.append(block)
        return blocks

    def curriculum_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        got = [s for s in self.summaries if s is not None]
        if not got:
            z = np.zeros(0)
            return z, z, z
        cat = lambda k: np.concatenate([s[k] for s in got])  # noqa: E731
        return cat("epsilon"), cat("success_count"), cat("finished_count")

    def get_state(self) -> list[dict]:
        return self._call_each("get_state")

    def set_state(self, states: list[dict]) -> None:
        if len(states) != len(self.workers):
            raise ConfigError(f"--workers: the checkpoint holds {len(states)} worker groups, this run has "
                              f"{len(self.workers)}; resume with --workers {len(states)}")
        self._call_each("set_state", [(s,) for s in states])
        self.summaries = [{"epsilon": np.array(s["curriculum"]["epsilon"]),
                           "success_count": np.array(s["curriculum"]["success_count"]),
                           "finished_count": np.array(s["curriculum"]["finished_count"]),
                           "state": s["curriculum"], "collect_s": 0.0} for s in states]

    def close(self) -> None:
        for w in self.workers:
            if w is not None:
                try:
                    self.ray.get(w.close.remote(), timeout=30)
                    self.ray.kill(w, no_restart=True)
                except Exception:
                    pass
