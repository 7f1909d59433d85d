"""Evaluate every method of the reproduction at its equal step budget: the paper's Table performance.

Usage: .venv/bin/python experiments/methods-at-equal-budget/tables.py [--seed 0] [--single 633600] [--swarm 476940]
       [--tdl 0.3 0.5 0.7 0.9] [--episodes 100] [--checkpoint LABEL=PATH ...] [--out DIR]

For each method it takes the checkpoint at the budget that ``train_round_robin.sh`` (beside it) trained it to
(the first checkpoint at or after the budget: ``train --until`` pauses exactly there), or the file
given with ``--checkpoint`` (e.g. a snapshot kept after the run went on), and evaluates it in the
default 5x5x3 room with the same seeds for every method: single-drone methods with one drone,
swarm methods with two. Stochastic actions, as deployed. Every finished cell is written to
``OUT/results.json`` at once, so an interrupted comparison continues where it stopped; the
tables go to ``OUT/tables.md`` and are printed.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from dataclasses import asdict
from pathlib import Path

from acemsl.evaluate import evaluate_cell, load_eval_policy
from acemsl.train import checkpoint_steps, load_checkpoint

# label, group, run directory (seed filled in), stage, drones, budget key
METHODS = [
    ("PPO-AEC", "single", "runs/acemsl-cpu-s{seed}", "stage1", 1, "single"),
    ("PPO-AEC-SW", "single", "runs/ppo-aec-sw-cpu-s{seed}", "stage1", 1, "single"),
    ("PPO w/o AEC", "single", "runs/ppo-no-aec-cpu-s{seed}", "stage1", 1, "single"),
    ("TD-A3C", "single", "runs/td-a3c-cpu-s{seed}", "stage1", 1, "single"),
    ("SAC-AEC", "single", "runs/sac-aec-cpu-s{seed}", "stage1", 1, "single"),
    ("ACEMSL", "swarm", "runs/acemsl-cpu-s{seed}-stage2", "stage2", 2, "swarm"),
    ("CM3", "swarm", "runs/cm3-cpu-s{seed}-stage2", "stage2", 2, "swarm"),
    ("Direct", "swarm", "runs/direct-cpu-s{seed}", "stage2", 2, "swarm"),
]


def budget_checkpoint(run: Path, stage: str, budget: int) -> tuple[Path | None, int | None]:
    """The checkpoint of the first update at or after ``budget`` steps (None if not reached or gone)."""
    csv_path = run / stage / "metrics.csv"
    if not csv_path.is_file():
        return None, None
    with open(csv_path) as f:
        steps = [int(r["steps"]) for r in csv.DictReader(f)]
    at = next((s for s in steps if s >= budget), None)
    if at is None:
        return None, None
    path = run / stage / "checkpoints" / f"ckpt_{at:012d}.pt"
    return (path if path.is_file() else None), at


def _pct(c: dict) -> str:
    return f"{c['sr']:.0f} [{c['sr_low']:.0f}, {c['sr_high']:.0f}]"


def _ttr(c: dict) -> str:
    return "-" if c["ttr_steps_mean"] is None else f"{c['ttr_steps_mean']:.0f}"


def tables(results: dict, tdls: list[float]) -> str:
    lines = ["SR in % [95 % Wilson interval]; TTR: mean decision steps over successful episodes; "
             "stochastic actions; room 5x5x3.", ""]
    for group, title in (("single", "Single-drone methods (1 drone)"), ("swarm", "Swarm methods (2 drones)")):
        rows = [r for r in results.values() if r["group"] == group]
        if not rows:
            continue
        lines += [f"### {title}", "",
                  "| method | agent steps | " + " | ".join(f"SR eps={t:g}" for t in tdls) + " | "
                  + " | ".join(f"TTR eps={t:g}" for t in tdls) + " | visible / hidden SR at eps=0.3 |",
                  "|---|---|" + "---|" * (2 * len(tdls) + 1)]
        for r in rows:
            cells = {float(k): v for k, v in r["cells"].items()}
            c3 = cells.get(0.3)
            split = "-" if c3 is None else (f"{c3['visible_sr']:.0f} % of {c3['visible_episodes']} / "
                                            f"{c3['hidden_sr']:.0f} % of {c3['hidden_episodes']}")
            lines.append(f"| {r['label']} | {r['steps']:,} | " + " | ".join(_pct(cells[t]) if t in cells else "-" for t in tdls)
                         + " | " + " | ".join(_ttr(cells[t]) if t in cells else "-" for t in tdls) + f" | {split} |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0, help="training seed of the runs")
    ap.add_argument("--single", type=int, default=633600, help="step budget of the single-drone methods")
    ap.add_argument("--swarm", type=int, default=476940, help="stage-2 step budget of the swarm methods")
    ap.add_argument("--tdl", nargs="+", type=float, default=[0.3, 0.5, 0.7, 0.9])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--eval-seed", type=int, default=0)
    ap.add_argument("--checkpoint", action="append", default=[], metavar="LABEL=PATH")
    ap.add_argument("--only", nargs="+", default=None, metavar="LABEL", help="evaluate only these methods")
    ap.add_argument("--out", default=None, help="default experiments/methods-at-equal-budget/tables-sSEED")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)  # small batches: OpenMP threads only fight Mesa's render threads
    over = {}
    for item in args.checkpoint:
        label, sep, path = item.partition("=")
        if not sep or label not in {m[0] for m in METHODS}:
            ap.error(f"--checkpoint {item!r}: expected LABEL=PATH with LABEL one of {[m[0] for m in METHODS]}")
        over[label] = Path(path)
    out = Path(args.out or f"experiments/methods-at-equal-budget/tables-s{args.seed}")
    out.mkdir(parents=True, exist_ok=True)
    res_path = out / "results.json"
    results = json.loads(res_path.read_text()) if res_path.is_file() else {}
    budgets = {"single": args.single, "swarm": args.swarm}
    for label, group, run, stage, drones, key in METHODS:
        if args.only and label not in args.only:
            continue
        run = Path(run.format(seed=args.seed))
        if label in over:
            ckpt = over[label]
            steps = checkpoint_steps(load_checkpoint(ckpt))
        else:
            ckpt, steps = budget_checkpoint(run, stage, budgets[key])
        if ckpt is None:
            print(f"{label}: no checkpoint at {budgets[key]} steps in {run}/{stage} yet; skipped", flush=True)
            continue
        entry = results.get(label)
        if entry is None or entry["checkpoint"] != str(ckpt) or entry["episodes"] != args.episodes:
            entry = {"label": label, "group": group, "checkpoint": str(ckpt), "steps": steps, "budget": budgets[key],
                     "drones": drones, "episodes": args.episodes, "eval_seed": args.eval_seed, "cells": {}}
        policy = None
        for tdl in args.tdl:
            if f"{tdl:g}" in entry["cells"]:
                continue
            policy = policy or load_eval_policy(ckpt, seed=args.eval_seed)
            t0 = time.perf_counter()
            cell = evaluate_cell(policy, tdl, drones=drones, episodes=args.episodes, seed=args.eval_seed, t_max=1000)
            d = asdict(cell)
            d["wall_s"] = round(time.perf_counter() - t0, 1)
            entry["cells"][f"{tdl:g}"] = d
            results[label] = entry
            tmp = res_path.with_suffix(".tmp")
            tmp.write_text(json.dumps(results, indent=2))
            tmp.replace(res_path)
            print(f"{label} ({steps} steps) eps={tdl:g}: SR {cell.sr:.1f} % [{cell.sr_low:.1f}, {cell.sr_high:.1f}], "
                  f"TTR {cell.ttr_steps_mean}, visible {cell.visible_sr} / hidden {cell.hidden_sr}, {d['wall_s']} s", flush=True)
    order = [m[0] for m in METHODS]
    ordered = {k: results[k] for k in sorted(results, key=order.index)}
    all_tdls = sorted({float(t) for r in ordered.values() for t in r["cells"]})
    md = tables(ordered, all_tdls)
    (out / "tables.md").write_text(md + "\n")
    print(md)


if __name__ == "__main__":
    main()
