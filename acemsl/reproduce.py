"""Experiment grids: ``acemsl reproduce CONFIG`` trains every arm of a YAML file to its budget,
resumably, then evaluates the finished arms and writes the results.

CONFIG (e.g. ``configs/experiments/paper.yaml``)::

    name: paper                     # run directories go to runs/NAME/ARM (--runs to change)
    defaults: {preset: cpu, overrides: [net.encoder.freeze=true, ...]}
    evaluation: {episodes: 500, tdls: [0.3, 0.5, 0.7, 0.9], ...}
    arms:
      - {name: ppo-aec-s0, method: ppo-aec, seed: 0}
      - {name: cm3-s0, method: cm3, seed: 0, share: {stage1: acemsl-s0}}
      - {name: ppo-aec-e2e-s0, method: ppo-aec, seed: 0, overrides: [], replace_overrides: true, group: ppo-aec-e2e}

* An arm's budget per stage is its method file's ``max_steps`` (the paper's), unless the arm gives
  ``budget: {STAGE: STEPS}``.
* ``share: {STAGE: ARM}`` takes that stage's final weights from another arm instead of training it
  again (the paper trains CM3's stage 1 as ACEMSL's and starts both stage 2 runs from the same
  policy); the arm waits until the other arm's stage is done.
* Arms train one at a time, in the file's order (one heavy job on a small machine). Stopped at
  any point (Ctrl-C, SIGTERM, a lost machine) and started again with the same command, every arm
  goes on from its last checkpoint (written after every PPO update, atomically); finished stages
  are skipped, nothing is trained twice. A run directory keeps its resolved configuration: a
  resumed arm trains with the configuration it started with, whatever the code's defaults are now.
* Evaluation (``evaluation``): for every finished arm, Table performance (``tdls`` x the arm's
  last-stage swarm size, 5x5x3) and, for arms with ``tests: true``, Table tests (``tests_drones`` x
  ``tests_rooms`` at ``tests_tdl``); ``episodes`` per cell; with ``held_out_layouts``, the rooms
  never seen (:mod:`acemsl.generalisation`: base and held-out layouts of ``held_out_rooms``). Results of an arm are written once, to
  ``RUN/eval/*.json``; ``--plan`` shows what is done. Every table, stopped half-way, keeps its
  finished cells (``RUN/eval/TABLE.partial.json``, with the model file and the settings that made
  them) and goes on from the next cell, with the same results as a run without a stop.
"""

from __future__ import annotations

import fcntl
import json
import time
from pathlib import Path
import yaml
from pydantic import Field

from acemsl.config import ConfigError, TrainConfig, _Strict, load_config, validate

__all__ = ["ExperimentConfig", "ArmConfig", "load_experiment", "arm_status", "plan", "run", "arm_config"]


class ArmDefaults(_Strict):
    preset: str = "cpu"
    overrides: list[str] = []


class ArmConfig(_Strict):
    """One arm: a method trained with one seed under a preset."""

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    method: str
    seed: int = Field(0, ge=0)
    preset: str | None = None  # default: the experiment's
    overrides: list[str] = []  # after the experiment's defaults (or instead of them: replace_overrides)
    replace_overrides: bool = False
    budget: dict[str, int] = {}  # stage -> agent steps (default: the method file's max_steps)
    share: dict[str, str] = {}  # stage -> the arm whose final weights of that stage this arm starts from
    tests: bool = False  # also evaluate Table tests (swarm size x room)
    train: bool = True  # False: not trained by this grid (an arm kept for its shared stage only)
    # the results page's row it is pooled into with the other seeds of its group (default: its
    # method's); a variant of a method (the end-to-end control) names a group of its own
    group: str | None = Field(None, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class EvaluationConfig(_Strict):
    episodes: int = Field(500, ge=1)
    tdls: list[float] = [0.3, 0.5, 0.7, 0.9]
    tests_tdl: float = 0.3
    tests_drones: list[int] = [1, 2, 3]
    tests_rooms: list[str] = ["5x5x3", "8x8x3", "10x10x3"]
    n_envs: int = Field(16, ge=1)
    seed: int = 0
    # rooms never seen (acemsl.generalisation): every finished arm also runs ``tdls`` in each of
    # ``held_out_rooms``, in the base layout (``episodes``) and in every held-out layout seed
    # (``held_out_episodes`` each; seeds from acemsl.generalisation.FIRST_HELD_OUT on); none: skipped
    held_out_layouts: list[int] = []
    held_out_episodes: int = Field(20, ge=1)
    held_out_rooms: list[str] = ["5x5x3"]


class ExperimentConfig(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    results_dir: str = "docs"  # where --results writes results.md and results/results.json
    # results.md also shows the shipped models' tables (acemsl.results.STANDALONE): the project's page
    shipped_tables: bool = False
    defaults: ArmDefaults = ArmDefaults()
    evaluation: EvaluationConfig = EvaluationConfig()
    arms: list[ArmConfig]

    def arm(self, name: str) -> ArmConfig:
        for a in self.arms:
            if a.name == name:
                return a
        raise ConfigError(f"arm {name!r} is not in the experiment (arms: {', '.join(a.name for a in self.arms)})")


def load_experiment(path: str | Path) -> ExperimentConfig:
    """Load and check an experiment file: unique arm names, known methods and presets, shared
    stages that name an earlier arm's stage of the same method's stage list."""
    from acemsl.registry import METHODS, PRESETS

    from acemsl.generalisation import FIRST_HELD_OUT

    exp = load_config(path, ExperimentConfig)
    low = [k for k in exp.evaluation.held_out_layouts if k < FIRST_HELD_OUT]
    if low:
        raise ConfigError(f"{path}: evaluation.held_out_layouts: seeds from {FIRST_HELD_OUT} on (below it training "
                          f"pools may draw them), got {low}")
    names = [a.name for a in exp.arms]
    if len(set(names)) != len(names):
        raise ConfigError(f"{path}: arms: names must be unique, got {names}")
    for i, a in enumerate(exp.arms):
        where = f"{path}: arms[{i}] ({a.name})"
        if a.method not in METHODS:
            raise ConfigError(f"{where}.method: unknown {a.method!r} (allowed: {', '.join(METHODS)})")
        preset = a.preset or exp.defaults.preset
        if preset not in PRESETS:
            raise ConfigError(f"{where}.preset: unknown {preset!r} (allowed: {', '.join(PRESETS)})")
        for stage, other in a.share.items():
            if other not in names[:i]:
                raise ConfigError(f"{where}.share.{stage}: {other!r} is not an earlier arm")
    return exp


#: what a rehearsal (:func:`rehearsal`) sets in every arm, after the arm's own overrides
REHEARSAL_OVERRIDES = ("env.sim.n_envs=2", "env.t_max=30", "ppo.buffer_size=256", "ppo.batch_size=128",
                       "ppo.time_horizon=32", "ppo.sequence_length=16", "sac.log_every=128", "sac.warmup_steps=64",
                       "sac.time_horizon=32")


def rehearsal(exp: ExperimentConfig, steps: int = 256) -> ExperimentConfig:
    """The experiment at the size of a rehearsal: every arm as it is (method, preset, overrides,
    shared stages, tables), but each stage of its own trained for ``steps`` agent steps, with 2
    environments, episodes of 30 decisions and a PPO buffer of 256 (:data:`REHEARSAL_OVERRIDES`),
    and every table of 2 episodes per cell (1 held-out layout of 1 episode). Minutes on a CPU: it
    runs every code path a long campaign will, so that a broken arm fails now and not hours in."""
    arms = []
    for arm in exp.arms:
        own = [s for s in _stage_names(arm.method, arm.preset or exp.defaults.preset) if s not in arm.share]
        arms.append(arm.model_copy(update={"budget": {s: steps for s in own},
                                           "overrides": [*arm.overrides, *REHEARSAL_OVERRIDES]}))
    ev = exp.evaluation
    evaluation = ev.model_copy(update={"episodes": 2, "n_envs": 2, "held_out_layouts": ev.held_out_layouts[:1],
                                       "held_out_episodes": 1})
    return exp.model_copy(update={"arms": arms, "evaluation": evaluation})


def _stage_names(method: str, preset: str) -> list[str]:
    from acemsl.registry import resolve_config

    return [s.name for s in resolve_config(method, preset).stages]


def arm_config(exp: ExperimentConfig, arm: ArmConfig, root: Path, require_shared: bool = True) -> TrainConfig:
    """The arm's resolved configuration: the one its run directory keeps when it has started (so a
    resumed arm trains as it began), else resolved anew from its method, preset and overrides.
    ``require_shared=False``: an arm whose shared stage is not finished yet resolves without its
    starting weights (to check its configuration before it can train). A configuration that does not
    resolve raises :class:`ConfigError` naming the arm."""
    saved = root / arm.name / "config.yaml"
    if saved.exists():
        try:
            return validate(TrainConfig, yaml.safe_load(saved.read_text()))
        except ConfigError as err:
            raise ConfigError(f"{saved}: {err}") from None
    try:
        return _resolve_arm(exp, arm, root, require_shared)
    except ConfigError as err:
        raise ConfigError(f"arm {arm.name} of {exp.name}: {err}") from None


def _waiting(arm: ArmConfig, root: Path) -> bool:
    """Whether the arm has not started and a stage it shares is not finished by the other arm."""
    return not (root / arm.name / "config.yaml").exists() and any(
        not (root / other / stage / "final.pt").is_file() for stage, other in arm.share.items())


def _resolve_arm(exp: ExperimentConfig, arm: ArmConfig, root: Path, require_shared: bool) -> TrainConfig:
    from acemsl.registry import resolve_config

    preset = arm.preset or exp.defaults.preset
    overrides = list(arm.overrides) if arm.replace_overrides else [*exp.defaults.overrides, *arm.overrides]
    stages = _stage_names(arm.method, preset)
    kept = [s for s in stages if s not in arm.share]
    extra = [f"stages.{kept.index(s)}.max_steps={n}" for s, n in arm.budget.items() if s in kept]
    unknown = [s for s in [*arm.budget, *arm.share] if s not in stages]
    if unknown:
        raise ConfigError(f"unknown stages {unknown} of method {arm.method} (stages: {stages})")
    init_from = None
    if arm.share:
        shared = [s for s in stages if s in arm.share]
        if stages[: len(shared)] != shared:
            raise ConfigError(f"share: only leading stages can be shared, got {shared} of {stages}")
        last = shared[-1]
        init_from = str(root / arm.share[last] / last / "final.pt")
        if require_shared and not Path(init_from).is_file():
            raise ConfigError(f"its {last} comes from arm {arm.share[last]}, which has not finished it")
    # not required: the configuration the arm will train with, the shared weights to come
    return resolve_config(arm.method, preset, arm.seed, overrides + extra, stages=kept if arm.share else None,
                          init_from=init_from, init_must_exist=require_shared)


def _stage_steps(stage_dir: Path) -> tuple[int, float]:
    """(agent steps, wall seconds) of a stage so far, from its last metrics row."""
    from acemsl.plot import metric_rows

    rows = metric_rows(stage_dir)
    if not rows:
        return 0, 0.0
    return int(float(rows[-1]["steps"] or 0)), float(rows[-1]["wall_s"] or 0.0)


def _curriculum(c, n_envs: int) -> dict:
    """A stage's curriculum as the results page shows it: a label, and for AEC-SW its window and
    the environments that each keep one (one shared window when ``shared``)."""
    label = f"fixed {c.epsilon0:g}" if c.kind == "fixed" else \
        c.kind + (f" (window {c.window})" if c.kind == "aec-sw" else "") + f" from {c.epsilon0:g}"
    out = {"label": label, "kind": c.kind}
    if c.kind == "aec-sw":
        out.update(window=c.window, windows=1 if c.shared else n_envs)
    return out


def arm_status(exp: ExperimentConfig, arm: ArmConfig, root: Path, recorded: dict[str, dict] | None = None) -> dict:
    """What an arm has done: per stage its budget, steps, wall seconds and whether it is finished
    (``final.pt``); ``state`` is ``done``, ``training``, ``waiting`` (on a shared stage) or ``new``.

    ``recorded`` (:func:`acemsl.results.recorded_arms` of an earlier results.json): an arm that it
    records as finished and evaluated, with this arm's definition (:func:`arm_definition`) and
    budgets, and whose run directory here holds no finished run (absent, or only a shared stage
    trained again for another arm), is ``done`` with ``recorded: True``; one it records as still
    training (a run lost before it finished) keeps its state here, with that entry as ``lost_record``."""
    preset = arm.preset or exp.defaults.preset
    stages = _stage_names(arm.method, preset)
    run = root / arm.name
    waiting = _waiting(arm, root)
    try:
        cfg = arm_config(exp, arm, root, require_shared=not waiting)
    except ConfigError:
        if not all((root / arm.share.get(s, arm.name) / s / "final.pt").is_file() for s in stages):
            raise
        cfg = None  # a finished arm whose saved configuration this version no longer reads: its files still count
    out = {"name": arm.name, "method": arm.method, "seed": arm.seed, "preset": preset, "stages": {},
           # each stage's curriculum as its configuration gives it (kind, start, and the window of aec-sw)
           "curricula": {} if cfg is None else {s.name: _curriculum(s.curriculum, cfg.env.sim.n_envs) for s in cfg.stages}}
    budgets = dict(arm.budget) if cfg is None else \
        {s.name: s.max_steps or (cfg.sac if s.algo == "sac" else cfg.ppo).max_steps for s in cfg.stages}
    for s in stages:
        if s in arm.share:
            src = root / arm.share[s] / s
            steps, wall = _stage_steps(src)
            out["stages"][s] = {"shared_with": arm.share[s], "steps": steps, "wall_s": wall,
                                "done": (src / "final.pt").exists(), "budget": None}
            continue
        steps, wall = _stage_steps(run / s)
        budget = budgets.get(s, arm.budget.get(s))
        out["stages"][s] = {"steps": steps, "wall_s": wall, "done": (run / s / "final.pt").exists(), "budget": budget}
    own = [v for v in out["stages"].values() if "shared_with" not in v]
    if all(v["done"] for v in out["stages"].values()):
        out["state"] = "done"
    elif waiting:
        out["state"] = "waiting"
    elif any(v["steps"] for v in own):
        out["state"] = "training"
    else:
        out["state"] = "new"
    out["evaluated"] = sorted(p.stem for p in (run / "eval").glob("*.json") if not p.stem.endswith(".partial")) \
        if (run / "eval").exists() else []
    rec = (recorded or {}).get(arm.name)
    if out["state"] != "done" and rec is not None and _same_arm(rec, out, arm_definition(exp, arm)):
        if rec.get("state") == "done":
            out.update(state="done", recorded=True, evaluated=sorted(rec["tables"]))
        elif rec.get("state") == "training":
            out["lost_record"] = rec  # a run of this arm lost before it finished
    return out


def arm_definition(exp: ExperimentConfig, arm: ArmConfig) -> dict:
    """What makes an arm's results, as JSON: its method, seed, preset, the overrides it trains with
    (the experiment's defaults included), budgets, shared stages and tables, and the experiment's
    evaluation settings. A recorded arm counts only where this is the same."""
    overrides = list(arm.overrides) if arm.replace_overrides else [*exp.defaults.overrides, *arm.overrides]
    return json.loads(json.dumps({"method": arm.method, "seed": arm.seed, "preset": arm.preset or exp.defaults.preset,
                                  "overrides": overrides, "budget": arm.budget, "share": arm.share, "tests": arm.tests,
                                  "evaluation": exp.evaluation.model_dump()}))


def _own_steps(steps: dict[str, int], shared: dict[str, str]) -> int:
    """The agent steps of ``steps`` (stage -> steps) in an arm's own stages (``shared`` ones excluded)."""
    return sum(v for s, v in steps.items() if s not in shared)


def _same_arm(rec: dict, st: dict, definition: dict) -> bool:
    """Whether a recorded arm's entry is the arm of status ``st``: the same definition
    (:func:`arm_definition`) and budgets per stage."""
    budgets = {s: v["budget"] for s, v in st["stages"].items()}
    return rec.get("definition") == definition and rec.get("budget") == budgets


def plan(exp: ExperimentConfig, root: Path, recorded: dict[str, dict] | None = None) -> str:
    """One line per arm and stage: budget, steps so far, wall time, state; last, the agent steps
    left to train and the hours they take at the grid's rate so far (steps over wall time of the
    stages trained here)."""
    lines = [f"experiment {exp.name}: {len(exp.arms)} arms in {root}"]
    trained, wall, left = 0, 0.0, 0
    for arm in exp.arms:
        st = arm_status(exp, arm, root, recorded)
        if st.get("recorded"):
            lines.append(f"{arm.name}: {arm.method}, seed {arm.seed}, preset {st['preset']}: done, recorded "
                         f"(evaluated {', '.join(st['evaluated'])}; no finished run of it here)")
            continue
        lost = st.get("lost_record")
        lines.append(f"{arm.name}: {arm.method}, seed {arm.seed}, preset {st['preset']}: {st['state']}"
                     + (f"; evaluated {', '.join(st['evaluated'])}" if st["evaluated"] else "")
                     + (f" (recorded training at {_own_steps(lost['steps'], lost['shared']):,} agent steps; that run is not here)"
                        if lost else "")
                     + ("" if arm.train else " (not trained by this grid)"))
        for s, v in st["stages"].items():
            if "shared_with" in v:
                lines.append(f"  {s}: shared with {v['shared_with']} ({'done' if v['done'] else 'not done'})")
                continue
            b = f" of {v['budget']:,}" if v["budget"] else ""
            lines.append(f"  {s}: {v['steps']:,}{b} steps, {v['wall_s'] / 3600:.1f} h" + (", done" if v["done"] else ""))
            trained, wall = trained + v["steps"], wall + v["wall_s"]
            if arm.train and not v["done"] and v["budget"]:
                left += max(0, v["budget"] - v["steps"])
    rate = trained / wall if wall > 0 else None
    lines.append(f"left to train: {left:,} agent steps"
                 + (f", about {left / rate / 3600:.1f} h at the {rate:.0f} agent-steps/s of the stages trained so far"
                    if rate and left else ""))
    return "\n".join(lines)


#: seeds of arms differ by this in their evaluation seeds (a table's cells take eval_seed + i)
EVAL_SEED_STRIDE = 1000


def eval_seed(ev: EvaluationConfig, arm: ArmConfig) -> int:
    """The evaluation seed of an arm's tables: ``evaluation.seed`` + 1000 x the arm's training seed.
    Arms of one seed meet the same targets (paired, episode by episode); the seeds of a method meet
    different ones, so that pooling them over seeds pools independent episodes."""
    return ev.seed + EVAL_SEED_STRIDE * arm.seed


def _evaluate_arm(exp: ExperimentConfig, arm: ArmConfig, root: Path, cfg: TrainConfig, log) -> None:
    from acemsl.evaluate import CellCache, cell_dict, evaluate_grid

    run = root / arm.name
    ev = exp.evaluation
    model = run / cfg.stages[-1].name / "final.pt"
    tables = {"performance": dict(tdls=ev.tdls, drones=(cfg.stages[-1].n_drones,), rooms=("5x5x3",))}
    if arm.tests:
        tables["tests"] = dict(tdls=(ev.tests_tdl,), drones=tuple(ev.tests_drones), rooms=tuple(ev.tests_rooms))
    if ev.held_out_layouts:
        tables["generalisation"] = {}
    for table, grid in tables.items():
        path = run / "eval" / f"{table}.json"
        if path.exists():
            path.with_suffix(".partial.json").unlink(missing_ok=True)  # a stop between the two writes
            continue
        t0 = time.time()
        # the cells finished before a stop, each under a key naming the model file and every setting
        # that made it: only the others run
        cache = CellCache(path.with_suffix(".partial.json"))
        if table == "generalisation":
            from acemsl.generalisation import generalisation

            log(f"{arm.name}: evaluating rooms never seen ({len(ev.held_out_layouts)} held-out layouts)")
            rows = generalisation([model], [cfg.stages[-1].n_drones], rooms=tuple(ev.held_out_rooms), tdls=tuple(ev.tdls),
                                  held_out=tuple(ev.held_out_layouts), episodes=ev.held_out_episodes,
                                  base_episodes=ev.episodes, seed=eval_seed(ev, arm), n_envs=ev.n_envs,
                                  t_max=cfg.env.t_max, cache=cache)  # the training T_max, as the other tables
            cells = [c for r in rows for c in r.pop("cells")]
            record = {"model": str(model), "cells": cells, "rows": rows}
        else:
            log(f"{arm.name}: evaluating Table {table} ({ev.episodes} episodes per cell)")
            # paired targets: the arms of one seed meet the same targets, so that the claims compare
            # them episode by episode; another seed meets others (eval_seed)
            cells = [cell_dict(c) for c in evaluate_grid(model, episodes=ev.episodes, seed=eval_seed(ev, arm),
                                                         n_envs=ev.n_envs, quiet=True, cache=cache, paired=True, **grid)]
            record = {"model": str(model), "cells": cells}
        # the table's evaluation time, a stop's lost cell aside: the sum of its cells' times (cells kept
        # by a version that did not time them count 0)
        record["wall_s"] = sum(c.get("wall_s") or 0.0 for c in cells)
        _write_json(path, record)
        cache.remove()
        log(f"{arm.name}: Table {table} written ({time.time() - t0:.0f} s"
            + (f"; {cache.hits} of {len(cells)} cells kept from before a stop" if cache.hits else "") + ")")


def _write_json(path: Path, record: dict) -> None:
    """``record`` as JSON at ``path``, atomically (a stop leaves the old file or the new one)."""
    from acemsl.checkpoint import atomic_write

    atomic_write(path, lambda f: f.write(json.dumps(record, indent=1).encode()))


def run(exp: ExperimentConfig, root: Path, evaluate: bool = True, only: list[str] | None = None, log=print,
        recorded: dict[str, dict] | None = None) -> int:
    """Train every unfinished arm (in order), evaluate the finished ones; returns the number of arms
    left unfinished (waiting on a shared stage that another invocation has not finished).

    ``recorded`` (see :func:`arm_status`): recorded arms are neither trained nor evaluated again;
    a stage that a later arm shares from a recorded arm, and that is not here, is trained again
    in the recorded arm's run directory (that stage only)."""
    root.mkdir(parents=True, exist_ok=True)
    lock = open(root / ".lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        raise ConfigError(f"{root}: another acemsl reproduce is running on this experiment") from None
    try:
        return _run_locked(exp, root, evaluate, only, log, recorded or {})
    finally:
        lock.close()


def _run_locked(exp: ExperimentConfig, root: Path, evaluate: bool, only: list[str] | None, log,
                recorded: dict[str, dict]) -> int:
    from acemsl.trainer import train

    arms = [a for a in exp.arms if only is None or a.name in only]
    for arm in arms:  # every arm's configuration resolves (else ConfigError naming it) before anything trains
        arm_status(exp, arm, root, recorded)
    left = 0
    for arm in arms:
        st = arm_status(exp, arm, root, recorded)
        if st.get("recorded"):
            log(f"{arm.name}: finished and evaluated as recorded (no finished run of it here); not trained again")
            continue
        if st["state"] == "waiting" and arm.train:
            for s in [s for s in st["stages"] if s in arm.share]:  # in stage order
                o = arm.share[s]
                if not (root / o / s / "final.pt").is_file() and arm_status(exp, exp.arm(o), root, recorded).get("recorded"):
                    log(f"{arm.name}: training {o}'s {s} again (it shares it; {o} is recorded and its run directory is "
                        f"not here): new weights, not those behind {o}'s recorded tables")
                    train(arm_config(exp, exp.arm(o), root), root / o, resume=True, quiet=True, last_stage=s)
            st = arm_status(exp, arm, root, recorded)
        if st["state"] != "done":
            if not arm.train:
                continue
            if st["state"] == "waiting":
                log(f"{arm.name}: waits for " + ", ".join(f"{o}'s {s}" for s, o in arm.share.items()))
                left += 1
                continue
            cfg = arm_config(exp, arm, root)
            log(f"{arm.name}: training {arm.method} seed {arm.seed} "
                + ", ".join(f"{k} {v['steps']:,}/{(v['budget'] or 0):,}" for k, v in st["stages"].items() if "budget" in v
                            and "shared_with" not in v))
            train(cfg, root / arm.name, resume=True, quiet=True)
            log(f"{arm.name}: done")
        if evaluate:
            _evaluate_arm(exp, arm, root, arm_config(exp, arm, root), log)
    return left
