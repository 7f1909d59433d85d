"""The multistage training pipeline: one stage at a time (collection, learner updates, curriculum,
metrics, checkpoints), the stages of a method in order.

Run directory::

    RUN/config.yaml                  the resolved configuration (acemsl.registry)
    RUN/STAGE/checkpoints/ckpt_*.pt  the newest ``keep_checkpoints`` checkpoints (atomic writes)
    RUN/STAGE/final.pt               the stage's final weights (marks the stage as done)
    RUN/STAGE/metrics.csv            one row per update (curves for ``acemsl plot``)
    RUN/STAGE/tb/                    TensorBoard scalars

Checkpoints hold the network, optimiser, normaliser, curriculum, environment and world state and
every generator state, so ``--resume`` continues exactly where the last checkpoint left off: a
resumed run reproduces the uninterrupted one with the same seed (:mod:`acemsl.checkpoint`).

The learner is :class:`acemsl.algo.ppo.PPO` or :class:`acemsl.algo.sac.SAC`, both of the
:class:`acemsl.algo.Learner` interface; the trainer holds it as ``Trainer.learner``.
"""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from acemsl.checkpoint import (CKPT_FORMAT, ONNX_LINEAGE, _from_torch, _to_torch, atomic_write, load_checkpoint,
                               load_encoder, onnx_lineage, save_checkpoint)
from acemsl.config import ConfigError, StageConfig, TrainConfig, is_weights_file, validate
from acemsl.registry import build_net, stage_env_config

__all__ = ["Trainer", "train", "load_init_weights", "onnx_init_weights", "fit_extensions", "CRITIC_INPUT", "METRIC_FIELDS"]


METRIC_FIELDS = [
    "stage", "steps", "total_steps", "updates", "episodes", "wall_s", "steps_per_s",
    "reward", "episode_length", "success", "tdl_mean", "tdl_std", "cum_sr_mean", "cum_sr_std", "moving_sr",
    "policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "learning_rate",
    "hidden_sr", "coverage", "start_near_sr", "aux_loss", "bc_loss",
]


def _mean(values) -> float:
    """Mean of a list of numbers (NaN when empty)."""
    return float(np.mean(values)) if len(values) else float("nan")


def onnx_init_weights(cfg: TrainConfig, stage: StageConfig, path: str | Path, field: str = "init_from") -> dict:
    """Initial weights for ``stage`` from an exported policy (e.g. a shipped model): the policy from
    the file (:func:`acemsl.export.import_onnx_policy`), the critic a copy of its trunk with a
    fresh value head (seeded by ``cfg.seed``). The optimiser starts fresh, as from a ``*.pt``."""
    from acemsl.export import import_onnx_policy

    if stage.algo != "ppo":
        raise ConfigError(f"{field}: an ONNX policy can start a PPO stage only (stage {stage.name!r} uses {stage.algo})")
    if not cfg.net.use_lstm:
        raise ConfigError(f"{field}: an ONNX policy is recurrent; the config has net.use_lstm=false")
    with torch.random.fork_rng():
        torch.manual_seed(cfg.seed)
        net = build_net(cfg, stage, stage_env_config(cfg, stage))
    try:
        import_onnx_policy(path, net)
    except ValueError as e:
        raise ConfigError(f"{field}: {e}") from None
    return net.state_dict()


def load_init_weights(cfg: TrainConfig, stage: StageConfig, src: str | Path, field: str = "init_from") -> dict:
    """The network weights a stage starts from: an exported policy (``*.onnx``, see
    :func:`onnx_init_weights`), a ``final.pt`` or a ``ckpt_*.pt``."""
    src = Path(src)
    if src.suffix == ".onnx":
        return onnx_init_weights(cfg, stage, src, field)
    try:
        data = load_checkpoint(src)
    except ConfigError as err:
        raise ConfigError(f"{field}: {err}") from None
    theirs = json.loads(data["config"]).get("net", {}).get("input_norm", "none") if isinstance(data.get("config"), str) else None
    if theirs is not None and theirs != cfg.net.input_norm:  # the same weights' shapes, another network (NetworkConfig.input_norm)
        raise ConfigError(f"{field}: {src} was trained with net.input_norm={theirs}; the config has "
                          f"net.input_norm={cfg.net.input_norm} (set net.input_norm={theirs})")
    return data["net"] if "net" in data else data["ppo"]["net"]


#: the critic's first dense layer, whose input widens with privileged inputs (NetworkConfig.critic_target)
CRITIC_INPUT = "v.mlp.0.weight"


def fit_extensions(net, weights: dict) -> dict:
    """``weights`` fitted to ``net``'s training-only extensions, so that a run with or without them
    can start from a network trained the other way:

    * the auxiliary head (``PPOConfig.aux_target``): a network trained without the head starts one
      freshly initialised, and the head of one trained with it is dropped when this run has none;
    * the asymmetric critic (``NetworkConfig.critic_target``): the critic's first layer keeps the
      weights of the inputs both networks have; the columns of privileged inputs this run adds
      start at zero (so the critic starts as the one it came from), and those it lacks are dropped.

    Any other mismatch is left to ``load_state_dict``."""
    from acemsl.nn import copy_leading_columns

    own = net.state_dict()
    out = {k: v for k, v in weights.items() if not k.startswith("aux_head.") or k in own}
    out.update({k: v for k, v in own.items() if k.startswith("aux_head.") and k not in out})
    w, mine = out.get(CRITIC_INPUT), own.get(CRITIC_INPUT)
    if w is not None and mine is not None and w.shape != mine.shape and w.shape[0] == mine.shape[0]:
        base = net.cfg.hidden_units + net.cfg.vector_size  # the columns of the CNN features and the vector
        if min(w.shape[1], mine.shape[1]) >= base:  # only the privileged columns differ
            out[CRITIC_INPUT] = copy_leading_columns(torch.zeros_like(mine), w[:, :base])
    return out


def start_weights(net, cfg: TrainConfig, image_size: int, init_weights: dict | None) -> None:
    """A fresh network's first weights: ``init_weights`` (fitted to its extensions), or else the
    pretrained CNNs of ``net.encoder.init`` when that is set, or else its own initialisation."""
    if init_weights is not None:
        net.load_state_dict(fit_extensions(net, init_weights))
    elif cfg.net.encoder is not None and cfg.net.encoder.init:
        enc = load_encoder(cfg.net.encoder.init, image_size, cfg.net.hidden_units)
        for cnn in net.encoders():
            cnn.load_state_dict(enc)


def stage_network(method: str, preset: str, seed: int, overrides, stage: str | None, init_from=None):
    """One stage of a method as a network with the encoders frozen (``net.encoder.freeze``) and its first
    weights (:func:`start_weights`; from ``init_from``, a checkpoint or exported policy, when given) ->
    ``(config, stage config, its env config, network, the stage's name if it is not the method's last)``.
    ``stage`` None: the method's last. With ``init_from`` the config holds that stage only. For the
    methods that train on an existing policy outside PPO (``acemsl imitate``, ``acemsl distill-encoder``)."""
    from acemsl.registry import build_net, resolve_config, stage_env_config

    over = ["net.encoder.freeze=true", *(overrides or [])]
    cfg = resolve_config(method, preset, seed, overrides=over)  # the whole method (kept for a fresh network)
    names = [s.name for s in cfg.stages]
    stage = names[-1] if stage is None else stage
    if stage not in names:
        raise ConfigError(f"stage: unknown {stage!r} for method {method!r} (allowed: {names})")
    if init_from is not None:
        cfg = resolve_config(method, preset, seed, overrides=over, stages=[stage], init_from=str(init_from))
    st = next(s for s in cfg.stages if s.name == stage)
    env_cfg = stage_env_config(cfg, st)
    net = build_net(cfg, st, env_cfg)
    start_weights(net, cfg, env_cfg.sim.image_size, None if init_from is None else load_init_weights(cfg, st, init_from))
    return cfg, st, env_cfg, net, (stage if stage != names[-1] else None)


# ---------------------------------------------------------------------------- the trainer
class Trainer:
    """Runs one stage: collection, PPO updates, curriculum, metrics and checkpoints."""

    def __init__(self, cfg: TrainConfig, stage: StageConfig, run_dir: Path, stage_index: int, quiet: bool = False,
                 ray=None):
        from acemsl.algo.ppo import PPO
        from acemsl.curriculum import make_curriculum
        from acemsl.env.cts import CTSVecEnv

        self.cfg, self.stage, self.quiet = cfg, stage, quiet
        self.teacher = None  # the scripted search teacher of ppo.teacher
        # (the PPO-only extensions with SAC stages are refused by TrainConfig itself)
        if cfg.ppo.teacher is not None and ray is not None:
            raise ConfigError("ppo.teacher: the scripted teacher runs beside local collection only; train without --ray")
        self.dir = Path(run_dir) / stage.name
        self.ckpt_dir = self.dir / "checkpoints"
        self.device = "cuda" if cfg.device == "auto" and torch.cuda.is_available() else ("cpu" if cfg.device == "auto" else cfg.device)
        self.env_cfg = stage_env_config(cfg, stage)
        seed = int(np.random.SeedSequence([cfg.seed, stage_index]).generate_state(1)[0])
        torch.manual_seed(seed)
        self.ray = None
        if ray is not None:  # environments and curricula live in the Ray workers
            from acemsl.distributed import RayCollector

            self.env = self.curriculum = None
            self.ray = RayCollector(cfg, stage_index, ray, self.dir, log=self._log)
            self.ray.start()
        else:
            self.env = CTSVecEnv(self.env_cfg, seed=seed)
            self.curriculum = make_curriculum(stage.curriculum, self.env.E)
            self.curriculum.attach(self.env)
        if stage.algo == "sac":
            from acemsl.algo.sac import SAC, SACNet

            sac_cfg = cfg.sac if stage.max_steps is None else cfg.sac.model_copy(update={"max_steps": stage.max_steps})
            self.net = SACNet.for_run(cfg, self.env_cfg, sac_cfg)  # net.encoder.freeze: one shared frozen encoder
            self.learner = SAC(self.net, sac_cfg, self.device, seed=seed)  # same driver interface as PPO
            self.max_steps = sac_cfg.max_steps
            self.report_every = cfg.sac.log_every
        else:
            self.net = build_net(cfg, stage, self.env_cfg)
            if cfg.net.encoder is not None and cfg.net.encoder.freeze:
                for cnn in self.net.encoders():
                    cnn.requires_grad_(False)
            ppo_cfg = cfg.ppo if stage.max_steps is None else cfg.ppo.model_copy(update={"max_steps": stage.max_steps})
            self.learner = PPO(self.net, ppo_cfg, self.device, seed=seed)
            self.max_steps = ppo_cfg.max_steps
            tc = ppo_cfg.teacher
            if tc is not None:  # built fresh with every trainer: its routes start where episodes start
                from acemsl.teacher import SearchTeacher

                t0 = time.time()
                self.teacher = self.learner.teacher = SearchTeacher(
                    self.env, arrive=tc.arrive, voxel=tc.voxel, speed=tc.speed, lookahead=tc.lookahead,
                    teammate_clearance=tc.clearance, route=tc.route, sweep_spacing=tc.sweep_spacing, spin=tc.spin)
                self._log(f"search teacher ready in {time.time() - t0:.0f} s (ppo.teacher.weight = {tc.weight:g}, "
                          f"spots without a reach point: {self.teacher.skipped or 'none'})")
            self.report_every = cfg.ppo.buffer_size
        self.episodes = 0
        self.recent: list[bool] = []
        self.wall = 0.0
        self.rows = 0

    def _log(self, msg: str) -> None:
        print(msg, flush=True)
        self.dir.mkdir(parents=True, exist_ok=True)
        with open(self.dir / "events.log", "a") as f:
            f.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {msg}\n")

    # -- state
    def checkpoint_payload(self) -> dict:
        if self.ray is not None:
            where = {"ray_workers": [_to_torch(w) for w in self.ray.get_state()]}
        else:
            where = {"ppo_memory": [m.cpu() for m in self.learner.mem], "env": _to_torch(self.env.get_state()),
                     "curriculum": self.curriculum.state_dict()}
            if self.teacher is not None:
                where["teacher"] = _to_torch(self.teacher.state_dict())
        return {
            "format": CKPT_FORMAT,
            "method": self.cfg.method,
            "stage": self.stage.name,
            "config": self.cfg.model_dump_json(),
            "ppo": self.learner.state_dict(),
            **where,
            "episodes": self.episodes,
            "recent": list(self.recent),
            "wall": self.wall,
            "rows": self.rows,
            "torch_rng": torch.get_rng_state(),
        }

    def restore(self, data: dict) -> None:
        if ("ray_workers" in data) != (self.ray is not None):
            made = "with --ray" if "ray_workers" in data else "without --ray"
            raise ConfigError(f"--resume: the last checkpoint was written by a run {made}; resume it the same way")
        self.learner.load_state_dict(data["ppo"])
        if self.ray is not None:
            self.ray.set_state([_from_torch(w) for w in data["ray_workers"]])
        else:
            obs = self.env.set_state(_from_torch(data["env"]))
            self.curriculum.load_state_dict(data["curriculum"])
            self.learner.obs = obs
            self.learner.mem = tuple(m.to(self.device) for m in data["ppo_memory"])
            if self.teacher is not None and "teacher" in data:  # else (a run without it): routes from the start
                self.teacher.load_state_dict(_from_torch(data["teacher"]))
        self.episodes = int(data["episodes"])
        self.recent = [bool(x) for x in data["recent"]]
        self.wall = float(data["wall"])
        self.rows = int(data["rows"])
        torch.set_rng_state(data["torch_rng"])

    def latest_checkpoint(self) -> Path | None:
        files = sorted(self.ckpt_dir.glob("ckpt_*.pt"))
        return files[-1] if files else None

    def _save(self) -> Path:
        path = self.ckpt_dir / f"ckpt_{self.learner.steps:012d}.pt"
        save_checkpoint(path, self.checkpoint_payload())
        for old in sorted(self.ckpt_dir.glob("ckpt_*.pt"))[: -self.cfg.keep_checkpoints]:
            old.unlink()
        return path

    # -- metrics
    def _csv_truncate(self) -> None:
        """On resume, drop rows written after the checkpoint (they will be produced again). The file
        is rewritten with today's columns: a file begun by an older version gets the new ones empty."""
        path = self.dir / "metrics.csv"
        if not path.exists():
            return
        with open(path) as f:
            rows = list(csv.DictReader(f))[: self.rows]
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=METRIC_FIELDS)
            w.writeheader()
            w.writerows(rows)

    def _write_row(self, row: dict) -> None:
        path = self.dir / "metrics.csv"
        new = not path.exists()
        with open(path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=METRIC_FIELDS)
            if new:
                w.writeheader()
            w.writerow({k: row.get(k, "") for k in METRIC_FIELDS})
        self.rows += 1
        if self.tb is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)) and k not in ("steps", "stage"):
                    self.tb.add_scalar(k, v, row["steps"])

    # -- the loop
    def run(self, resume: bool = False, init_weights: dict | None = None, total_offset: int = 0, progress=None,
            until: int | None = None) -> Path:
        """Train the stage to ``max_steps`` and write ``final.pt``; with ``until``, pause instead after the
        first update at or beyond ``until`` agent steps (a checkpoint, no ``final.pt``), so that
        methods can be compared at an equal step budget and a later ``--resume`` continues exactly.
        ``self.paused`` tells which of the two happened."""
        self.dir.mkdir(parents=True, exist_ok=True)
        self.paused = False
        ckpt = self.latest_checkpoint() if resume else None
        if ckpt is not None:
            self.restore(load_checkpoint(ckpt, self.device))
            self._csv_truncate()
            self._log(f"resumed from {ckpt.name} at {self.learner.steps} steps")
        else:
            if (self.dir / "metrics.csv").exists():  # rows of a start that wrote no checkpoint are stale too
                (self.dir / "metrics.csv").unlink()
            start_weights(self.net, self.cfg, self.env_cfg.sim.image_size, init_weights)
            if self.ray is None:
                obs, _ = self.env.reset(seed=int(np.random.SeedSequence([self.cfg.seed, 7]).generate_state(1)[0]))
                self.learner.start(self.env, obs)
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(self.dir / "tb"), purge_step=self.learner.steps if ckpt else None)
        except Exception:  # pragma: no cover - tensorboard missing or unwritable
            self.tb = None
        blocks, buffered = [], 0
        ep_returns, ep_lengths, ep_success, ep_hidden, ep_cover, ep_near = [], [], [], [], [], []
        t_last, steps_last = time.perf_counter(), self.learner.steps
        task = progress.add_task(self.stage.name, total=self.max_steps, completed=self.learner.steps) if progress else None
        n_threads = torch.get_num_threads()
        while self.learner.steps < self.max_steps:
            if until is not None and buffered == 0 and self.learner.steps >= until:
                self.paused = True  # only between updates: nothing collected is left untrained
                break
            if self.ray is not None:
                new = [b.to(self.device) for b in self.ray.collect(self.net)]
                for block in new:
                    self.learner.absorb(block)
            else:
                if self.cfg.collect_threads:
                    torch.set_num_threads(self.cfg.collect_threads)
                new = [self.learner.collect(self.env)]
                torch.set_num_threads(n_threads)
            for block in new:
                blocks.append(block)
                buffered += block.steps
                for ep in block.episodes:
                    ep_returns.append(float(np.mean(ep["returns"])))
                    ep_lengths.append(ep["length"])
                    ep_success.append(bool(ep["success"]))
                    near = bool(ep.get("start_near", False))  # SimConfig.start_near: not the task the tables measure
                    ep_hidden.append(bool(ep["success"]) if ep["hidden"] and not near else None)
                    ep_near.append(bool(ep["success"]) if near else None)
                    ep_cover.append(ep.get("coverage", np.nan))
            if buffered < self.report_every:
                continue
            stats = self.learner.update(blocks)
            blocks, buffered = [], 0
            now = time.perf_counter()
            self.wall += now - t_last
            rate = (self.learner.steps - steps_last) / max(now - t_last, 1e-9)
            t_last, steps_last = now, self.learner.steps
            self.episodes += len(ep_success)
            self.recent = (self.recent + ep_success)[-100:]
            if self.ray is not None:
                eps_now, succ, fin = self.ray.curriculum_arrays()
            else:
                eps_now, succ, fin = self.curriculum.epsilon, self.curriculum.success_count, self.curriculum.finished_count
            cum_sr = succ / np.maximum(fin, 1)
            row = {
                "stage": self.stage.name, "steps": self.learner.steps, "total_steps": total_offset + self.learner.steps,
                "updates": self.learner.updates, "episodes": self.episodes, "wall_s": round(self.wall, 2),
                "steps_per_s": round(rate, 1),
                "reward": _mean(ep_returns), "episode_length": _mean(ep_lengths), "success": _mean(ep_success),
                "tdl_mean": float(np.mean(eps_now)), "tdl_std": float(np.std(eps_now)),
                "cum_sr_mean": float(np.mean(cum_sr)), "cum_sr_std": float(np.std(cum_sr)),
                "moving_sr": float(np.mean(self.recent)) if self.recent else float("nan"),
                **{k: stats[k] for k in ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "learning_rate")},
                "aux_loss": stats.get("aux_loss", float("nan")),
                "bc_loss": stats.get("bc_loss", float("nan")),
                "hidden_sr": _mean([h for h in ep_hidden if h is not None]),
                "coverage": _mean(ep_cover),
                "start_near_sr": _mean([h for h in ep_near if h is not None]),
            }
            ep_returns, ep_lengths, ep_success, ep_hidden, ep_cover, ep_near = [], [], [], [], [], []
            self._write_row(row)
            if self.rows % self.cfg.checkpoint_every == 0:
                self._save()
            if progress is not None:
                progress.update(task, completed=self.learner.steps,
                                description=f"{self.stage.name} {rate:5.0f} steps/s SR {row['moving_sr']:.2f} TDL {row['tdl_mean']:.2f}")
        last = self._save()
        if self.paused:
            self._log(f"paused at {self.learner.steps} steps (--until {until}); --resume continues")
        else:
            save_checkpoint(self.dir / "final.pt", {
                "format": CKPT_FORMAT, "method": self.cfg.method, "stage": self.stage.name,
                "config": self.cfg.model_dump_json(), "net": self.net.state_dict(),
                "steps": self.learner.steps, "episodes": self.episodes})
            self._log(f"finished at {self.learner.steps} steps: {self.dir / 'final.pt'}")
        if self.tb is not None:
            self.tb.close()
        self.close()
        return last

    def close(self) -> None:
        if self.ray is not None:
            self.ray.close()
        elif self.env is not None:
            self.env.close()


def _trained_anything(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a checkpoint of any stage, whatever the configuration names (a start
    refused before its first update, e.g. for a setting its ``init_from`` file contradicts, leaves only
    ``config.yaml``)."""
    return any(run_dir.glob("*/final.pt")) or any(run_dir.glob("*/checkpoints/ckpt_*.pt"))


def train(cfg: TrainConfig, run_dir: str | Path, resume: bool = False, quiet: bool = False, ray=None,
          until: int | None = None, last_stage: str | None = None) -> Path:
    """Run every stage of ``cfg`` in ``run_dir``; with ``resume`` skip finished stages and continue
    the unfinished one from its last checkpoint. Returns the run directory.

    ``until`` pauses the stage being trained once it has that many agent steps (see
    :meth:`Trainer.run`); the later stages are not started. ``last_stage`` (a stage's name) stops
    once that stage is finished: the later stages are not started.

    ``ray`` (an :class:`acemsl.distributed.RayOptions`) collects the rollouts in Ray actors
    instead of this process (see :mod:`acemsl.distributed`)."""
    run_dir = Path(run_dir)
    if last_stage is not None and last_stage not in [s.name for s in cfg.stages]:
        raise ConfigError(f"last_stage: {last_stage!r} is not a stage of this configuration ({[s.name for s in cfg.stages]})")
    run_dir.mkdir(parents=True, exist_ok=True)
    cfg_path = run_dir / "config.yaml"
    if resume and cfg_path.exists() and _trained_anything(run_dir):  # else a refused start left only its config
        saved = validate(TrainConfig, yaml.safe_load(cfg_path.read_text()))
        if saved.model_dump() != cfg.model_dump():
            raise ConfigError(f"{cfg_path}: --resume with a different configuration; use the saved one or a new run directory")
    cfg_path.write_text(yaml.safe_dump(json.loads(cfg.model_dump_json()), sort_keys=False))
    torch.set_num_threads(cfg.torch_threads or os.cpu_count() or 1)  # never inherit the process's setting
    started_ray = False
    if ray is not None:
        from acemsl.distributed import init_ray

        started_ray = init_ray(ray)
    progress = None
    if not quiet:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
        progress.start()
    try:
        weights: dict[str, dict] = {}
        offset = 0
        for i, stage in enumerate(cfg.stages):
            final = run_dir / stage.name / "final.pt"
            init = weights.get(stage.init_from) if stage.init_from else None
            if stage.init_from and init is None:
                src = Path(stage.init_from) if is_weights_file(stage.init_from) else run_dir / stage.init_from / "final.pt"
                if not src.is_file():
                    raise ConfigError(f"stages[{i}].init_from: checkpoint {src} does not exist")
                init = load_init_weights(cfg, stage, src, f"stages[{i}].init_from")
                if src.suffix == ".onnx":
                    rec = run_dir / stage.name / ONNX_LINEAGE
                    if not rec.exists():  # a resumed run keeps what it recorded when it started
                        text = json.dumps(onnx_lineage(src), indent=1).encode()
                        atomic_write(rec, lambda f: f.write(text))
            if resume and final.exists():
                data = load_checkpoint(final)
                weights[stage.name] = data["net"]
                offset += int(data["steps"])
                if stage.name == last_stage:
                    break
                continue
            trainer = Trainer(cfg, stage, run_dir, i, quiet=quiet, ray=ray)
            try:
                trainer.run(resume=resume, init_weights=init, total_offset=offset, progress=progress, until=until)
            except BaseException:
                trainer.close()
                raise
            if trainer.paused:
                break
            weights[stage.name] = trainer.net.state_dict()
            offset += trainer.learner.steps
            if stage.name == last_stage:
                break
    finally:
        if progress is not None:
            progress.stop()
        if started_ray:
            import ray as _ray

            _ray.shutdown()
    return run_dir
