"""Paired comparison of two models on the same episodes (``acemsl compare``).

The paper compares swarm sizes and methods by success rate and by the mean time to reach over
each model's own successful episodes. That mean depends on *which* targets a model reaches: a
model that gives up on the hidden targets (which take long to find) has a low mean TTR for it. A
paired comparison removes that: both models run with :func:`acemsl.evaluate.paired_targets`
(common random numbers), so episode ``(environment, k)`` has the same target for both, and

* TTR is compared on the episodes *both* reach: the mean of the per-episode differences
  ``TTR_A - TTR_B`` with a 95 % t interval;
* success is compared on the discordant episodes (reached by one model only): their counts and
  the exact two-sided McNemar (sign test) p-value;

overall and split by where the target was (in plain view, hidden).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from statistics import NormalDist

import numpy as np

__all__ = ["t_quantile", "mcnemar_p", "paired_stats", "compare_models", "markdown_compare", "write_compare"]


def t_quantile(p: float, dof: int) -> float:
    """Student's t quantile by the Cornish-Fisher expansion about the normal one (no SciPy needed):
    at p = 0.975 off by 0.02 at 3 degrees of freedom, under 3e-3 from 5 on, under 2e-4 from 10."""
    if not 0.5 <= p < 1.0 or dof < 1:
        raise ValueError(f"t_quantile: p must be in [0.5, 1) and dof >= 1, got p={p}, dof={dof}")
    z = NormalDist().inv_cdf(p)
    n = float(dof)
    return (z + (z**3 + z) / (4 * n) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * n**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * n**3))


def mcnemar_p(a_only: int, b_only: int) -> float:
    """Exact two-sided McNemar p-value: of ``a_only + b_only`` discordant pairs, the binomial(n, 1/2)
    probability of a split at least as uneven."""
    n, k = a_only + b_only, min(a_only, b_only)
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def _pair(a: list[dict], b: list[dict]) -> list[tuple[dict, dict]]:
    """Match two records by episode key; their targets must agree (a paired evaluation)."""
    by_b = {tuple(r["episode"]): r for r in b}
    if len(by_b) != len(b) or {tuple(r["episode"]) for r in a} != set(by_b):
        raise ValueError("paired_stats: the two records do not hold the same episodes (same seed, environments, quota?)")
    pairs = []
    for r in a:
        s = by_b[tuple(r["episode"])]
        if not np.allclose(r["target"], s["target"], atol=1e-9) or bool(r["hidden"]) != bool(s["hidden"]):
            raise ValueError(f"paired_stats: episode {tuple(r['episode'])} has different targets "
                             f"({r['target']} against {s['target']}); evaluate both with paired=True")
        pairs.append((r, s))
    return pairs


def _block(pairs: list[tuple[dict, dict]]) -> dict:
    n = len(pairs)
    a_ok = np.array([r["success"] for r, _ in pairs], bool)
    b_ok = np.array([s["success"] for _, s in pairs], bool)
    both = [(r["ttr_steps"], s["ttr_steps"]) for (r, s), ok in zip(pairs, a_ok & b_ok) if ok]
    out = {"episodes": n, "a_successes": int(a_ok.sum()), "b_successes": int(b_ok.sum()),
           "both": len(both), "a_only": int((a_ok & ~b_ok).sum()), "b_only": int((~a_ok & b_ok).sum()),
           "a_ttr_own": float(np.mean([r["ttr_steps"] for (r, _), ok in zip(pairs, a_ok) if ok])) if a_ok.any() else None,
           "b_ttr_own": float(np.mean([s["ttr_steps"] for (_, s), ok in zip(pairs, b_ok) if ok])) if b_ok.any() else None}
    out["mcnemar_p"] = mcnemar_p(out["a_only"], out["b_only"])
    out["a_ttr_both"] = out["b_ttr_both"] = out["ttr_diff"] = out["ttr_diff_low"] = out["ttr_diff_high"] = None
    if both:
        ta, tb = np.array(both, float).T
        d = ta - tb
        out.update(a_ttr_both=float(ta.mean()), b_ttr_both=float(tb.mean()), ttr_diff=float(d.mean()))
        if len(d) > 1:
            half = t_quantile(0.975, len(d) - 1) * float(d.std(ddof=1)) / math.sqrt(len(d))
            out.update(ttr_diff_low=out["ttr_diff"] - half, ttr_diff_high=out["ttr_diff"] + half)
    return out


def paired_stats(a: list[dict], b: list[dict]) -> dict:
    """Per split (``all``, ``visible``: target in plain view, ``hidden``): success counts of A and B,
    ``both`` / ``a_only`` / ``b_only`` episodes, McNemar's p, each model's TTR over its own
    successes (``*_ttr_own``) and over the episodes both reach (``*_ttr_both``), and the mean
    difference ``ttr_diff`` = TTR_A - TTR_B there with its 95 % t interval (decision steps)."""
    pairs = _pair(a, b)
    return {"all": _block(pairs),
            "visible": _block([p for p in pairs if not p[0]["hidden"]]),
            "hidden": _block([p for p in pairs if p[0]["hidden"]])}


def compare_models(model_a, model_b, drones=(2, 1), tdls=(0.3,), room: str = "5x5x3", episodes: int = 300,
                   seed: int = 0, deterministic: bool = False, n_envs: int = 16, t_max: int | None = None,
                   quiet: bool = False) -> list[dict]:
    """Run A with ``drones[0]`` and B with ``drones[1]`` drones on the same paired episodes of each
    TDL (cell seed ``seed + i`` as in ``acemsl eval``); one dict per TDL with both cells and
    :func:`paired_stats`."""
    from acemsl.evaluate import _training_t_max, cell_dict, evaluate_cell, load_eval_policy, one_torch_thread

    if len(drones) != 2 or min(drones) < 1:
        raise ValueError(f"drones: two swarm sizes >= 1 (A's, B's), got {list(drones)}")
    out = []
    with one_torch_thread():
        for i, tdl in enumerate(tdls):
            row = {"tdl": float(tdl), "seed": seed + i, "room": room}
            recs = []
            for tag, model, n in (("a", model_a, drones[0]), ("b", model_b, drones[1])):
                policy = load_eval_policy(model, deterministic=deterministic, seed=seed + i)
                rec: list[dict] = []
                tm = _training_t_max(model) if t_max is None else t_max
                cell = evaluate_cell(policy, tdl, n, room, episodes, seed + i, n_envs, tm, paired=True, record=rec)
                row[tag] = {"model": str(model), **cell_dict(cell)}
                recs.append(rec)
                if not quiet:
                    print(f"  {tag.upper()} {Path(str(model)).name} ({n} drone(s)), TDL {tdl:g}: SR {cell.sr:.1f} %")
            row["paired"] = paired_stats(*recs)
            out.append(row)
    return out


def _f(v, fmt=".1f") -> str:
    return "-" if v is None else format(v, fmt)


def markdown_compare(rows: list[dict]) -> str:
    """The comparison as Markdown: one table per TDL, a row per split."""
    lines = []
    for row in rows:
        a, b = row["a"], row["b"]
        lines += [f"### TDL {row['tdl']:g}, room {row['room']}, seed {row['seed']}, {a['episodes']} paired episodes ({a['mode']} actions)", "",
                  f"A = `{Path(a['model']).name}` ({a['drones']} drone(s)), B = `{Path(b['model']).name}` ({b['drones']} drone(s)).", "",
                  "| targets | episodes | SR A % | SR B % | A only / B only (McNemar p) | TTR A / B, own successes | "
                  "both reach | TTR A / B there | A - B [95 % CI] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for key, label in (("all", "all"), ("visible", "plain view"), ("hidden", "hidden")):
            s = row["paired"][key]
            if not s["episodes"]:
                continue
            n = s["episodes"]
            ci = "" if s["ttr_diff_low"] is None else f" [{s['ttr_diff_low']:.1f}, {s['ttr_diff_high']:.1f}]"
            lines.append(f"| {label} | {n} | {100 * s['a_successes'] / n:.1f} | {100 * s['b_successes'] / n:.1f} | "
                         f"{s['a_only']} / {s['b_only']} ({s['mcnemar_p']:.2g}) | {_f(s['a_ttr_own'])} / {_f(s['b_ttr_own'])} | "
                         f"{s['both']} | {_f(s['a_ttr_both'])} / {_f(s['b_ttr_both'])} | {_f(s['ttr_diff'], '+.1f')}{ci} |")
        lines.append("")
    lines.append("TTR in decision steps (10 Hz). \"A only\": episodes A reaches and B does not. The difference is "
                 "over the episodes both reach, with a 95 % t interval.")
    return "\n".join(lines) + "\n"


def write_compare(rows: list[dict], out_dir) -> dict[str, Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "compare.json", "md": out / "compare.md"}
    paths["json"].write_text(json.dumps(rows, indent=1))
    paths["md"].write_text(markdown_compare(rows))
    return paths
