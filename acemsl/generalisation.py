"""Rooms never seen: success rates of trained policies (and of the scripted teacher) in the base
room and on held-out furniture layouts.

For every model, room size and TDL: one cell in the room's base layout (layout seed 0: the
paper's room at 5x5x3, Table tests' rooms at the other sizes) and one cell per held-out layout
seed (:data:`HELD_OUT`: seeds that no training configuration of the repository draws; the
layout pools of training use seeds below :data:`FIRST_HELD_OUT`), pooled into one "held-out" row.
Reported per row: SR, plain-view SR and hidden SR (%), each with its 95 % Wilson interval, and the
episodes behind each. Every model meets the same targets in a given cell (paired targets,
:func:`acemsl.evaluate.paired_targets`).

The scripted search teacher (:class:`acemsl.teacher.SearchTeacher`, privileged: it has the room's
map and the hiding places, and sees the target when it is in view) runs as a policy of its own
(:class:`TeacherPolicy`): a reference for what a search that adapts to the room achieves.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acemsl.evaluate import (CellCache, cell_dict, evaluate_cell, model_name, load_eval_policy, one_torch_thread,
                             wilson_interval, write_table)

__all__ = ["FIRST_HELD_OUT", "HELD_OUT", "TeacherPolicy", "generalisation", "markdown_generalisation",
           "write_generalisation"]

#: layout seeds from here on are never drawn by a training configuration of the repository
FIRST_HELD_OUT = 1000
#: the held-out layouts of the generalisation table, the same seeds for every room size
HELD_OUT = tuple(range(FIRST_HELD_OUT + 1, FIRST_HELD_OUT + 11))


class TeacherPolicy:
    """The scripted search teacher as an evaluation policy: ``evaluate_cell(..., start=policy.start)``
    hands it the env (it reads the world's state, not the images) and restarts its routes with
    every new episode. ``teacher`` holds :class:`~acemsl.teacher.SearchTeacher`'s keyword arguments."""

    mode = "scripted"
    image_size = 32  # the teacher does not look at the frames: the smallest render
    vector_size = 17
    name = "search-teacher"

    def __init__(self, **teacher):
        self.kwargs = teacher
        self.teacher = None

    def initial_memory(self, batch: int) -> np.ndarray:
        return np.zeros((batch, 1), np.float32)

    def start(self, env, env_ids):
        from acemsl.teacher import SearchTeacher

        if self.teacher is None or self.teacher.env is not env:
            self.teacher = SearchTeacher(env, **self.kwargs)
        self.teacher.reset_envs(env_ids)
        return env.observation()

    def __call__(self, image, vector, memory):
        if self.teacher is None:
            raise RuntimeError("TeacherPolicy: evaluate it with start=policy.start")
        act = self.teacher.act()
        return act.reshape(-1, 4).astype(np.float32), memory


def _counts(c) -> dict:
    vis = round((c.visible_sr or 0.0) * c.visible_episodes / 100)
    hid = round((c.hidden_sr or 0.0) * c.hidden_episodes / 100)
    return {"episodes": c.episodes, "successes": c.successes, "visible_episodes": c.visible_episodes,
            "visible_successes": vis, "hidden_episodes": c.hidden_episodes, "hidden_successes": hid}


def _rates(n: dict) -> dict:
    out = {}
    for key, pre in (("sr", ""), ("visible_sr", "visible_"), ("hidden_sr", "hidden_")):
        k, s = n[f"{pre}episodes"], n[f"{pre}successes"]
        lo, hi = wilson_interval(s, k)
        out[key] = 100.0 * s / k if k else None
        out[f"{key}_ci"] = [100.0 * lo, 100.0 * hi]
    return out


def generalisation(models, drones, rooms=("5x5x3", "8x8x3"), tdls=(0.3, 0.7), held_out=HELD_OUT,
                   episodes: int = 10, base_episodes: int = 100, teacher_drones: int | None = None,
                   seed: int = 0, n_envs: int = 16, t_max: int = 1000, progress=None,
                   deterministic: bool = False, cache: CellCache | None = None, teacher_route: str = "spots") -> list[dict]:
    """One row per model (then the teacher, with ``teacher_drones`` drones, when given), room, TDL
    and kind of layout ("base": ``base_episodes`` episodes in layout 0; "held-out": ``episodes``
    episodes in each layout of ``held_out``, pooled). Each row keeps its cells (``cells``, one per
    layout seed). ``drones``: one swarm size per model, or one for all. ``cache``: cells found there
    are not run again, and each cell run is put there (a stopped table goes on from the next cell;
    every cell seeds its own generators, so the table is the one made without a stop). ``teacher_route``:
    the teacher's route (:class:`~acemsl.teacher.SearchTeacher`'s ``route``)."""
    models = [str(m) for m in models]
    if not models and not teacher_drones:
        raise ValueError("generalisation: nothing to evaluate; give a model or --teacher-drones N")
    drones = list(drones) if hasattr(drones, "__len__") else [drones]
    if len(drones) == 1:
        drones = drones * len(models)
    if models and len(drones) != len(models):
        raise ValueError(f"generalisation: {len(models)} models but {len(drones)} swarm sizes")
    if any(k < FIRST_HELD_OUT for k in held_out):
        raise ValueError(f"generalisation: held-out layout seeds start at {FIRST_HELD_OUT}, got {sorted(held_out)}")
    entries = [(m, n, model_name(m)) for m, n in zip(models, drones)]
    if teacher_drones:
        entries.append(("teacher", int(teacher_drones),
                        TeacherPolicy.name + ("" if teacher_route == "spots" else f" ({teacher_route})")))
    rows = []
    cache = cache if cache is not None else CellCache(None)
    with one_torch_thread():
        for model, n, name in entries:
            for room in rooms:
                for tdl in tdls:
                    for kind, seeds, k_eps in (("base", (0,), base_episodes), ("held-out", tuple(held_out), episodes)):
                        if not seeds or k_eps <= 0:
                            continue
                        total = dict.fromkeys(("episodes", "successes", "visible_episodes", "visible_successes",
                                               "hidden_episodes", "hidden_successes"), 0)
                        cells = []
                        for i, layout in enumerate(seeds):
                            key = CellCache.key(model, table="generalisation", drones=n, room=room, tdl=tdl, episodes=k_eps,
                                                seed=seed + i, policy_seed=seed, n_envs=n_envs, t_max=t_max,
                                                layout_seed=int(layout), deterministic=deterministic,
                                                **({} if model != "teacher" or teacher_route == "spots" else {"route": teacher_route}))

                            def run(layout=layout, i=i, model=model, n=n, room=room, tdl=tdl, k_eps=k_eps):
                                policy = TeacherPolicy(route=teacher_route) if model == "teacher" else load_eval_policy(model, deterministic=deterministic, seed=seed)
                                start = policy.start if model == "teacher" else None
                                return evaluate_cell(policy, tdl, n, room, k_eps, seed + i, n_envs, t_max, paired=True,
                                                     start=start, sim={"layout_seed": int(layout)})

                            c = cache.cell(key, run)
                            for key, v in _counts(c).items():
                                total[key] += v
                            cells.append(cell_dict(c))
                        row = {"model": model, "name": name, "drones": n, "room": room, "tdl": tdl, "layouts": kind,
                               "layout_seeds": list(seeds), "seed": seed, **total, **_rates(total), "cells": cells}
                        rows.append(row)
                        if progress is not None:
                            progress(row)
    return rows


def _pct(v, ci) -> str:
    return "-" if v is None else f"{v:.1f} [{ci[0]:.0f}, {ci[1]:.0f}]"


def markdown_generalisation(rows: list[dict]) -> str:
    """One table: a row per model, room, TDL and kind of layout."""
    if not rows:
        return ""
    seeds = sorted({k for r in rows if r["layouts"] == "held-out" for k in r["layout_seeds"]})
    lines = [f"Held-out layout seeds: {', '.join(map(str, seeds)) or '-'} (never drawn in training); base: layout 0. "
             "SR in % with 95 % Wilson interval; every model meets the same targets in a cell.", "",
             "| model | drones | room | eps | layouts | SR (episodes) | plain-view SR (episodes) | hidden SR (episodes) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['name']} | {r['drones']} | {r['room']} | {r['tdl']:g} | {r['layouts']} | "
                     f"{_pct(r['sr'], r['sr_ci'])} ({r['episodes']}) | "
                     f"{_pct(r['visible_sr'], r['visible_sr_ci'])} ({r['visible_episodes']}) | "
                     f"{_pct(r['hidden_sr'], r['hidden_sr_ci'])} ({r['hidden_episodes']}) |")
    return "\n".join(lines) + "\n"


def write_generalisation(rows: list[dict], out_dir, command: str | None = None) -> dict[str, Path]:
    return write_table(rows, out_dir, "generalisation", markdown_generalisation(rows), command)
