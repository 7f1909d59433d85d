"""The results page of an experiment grid: ``acemsl reproduce CONFIG --results`` regenerates
``docs/results.md`` and ``docs/results/results.json`` from the run directories.

* results.json: per arm its ``method``, ``seed``, ``state`` (``done`` or still ``training``, with
  ``steps`` so far per stage), ``wall_s``; per evaluated cell ``tdl``, ``drones``, ``room``,
  ``episodes``, ``successes``, ``sr``, ``sr_ci`` (95 % Wilson), ``ttr_decisions``,
  ``ttr_paper_steps`` (decisions x decision_period: the paper's unit) and the plain-view / hidden split;
  per stage it trained, ``curves``: the learning-curve columns (``steps`` and the four panels'),
  thinned to at most :data:`CURVE_POINTS` rows, from which the page's figures are drawn; per stage
  its curriculum (``curricula``).
* Recorded arms (``recorded``, read from an earlier results.json with :func:`recorded_arms`): an
  arm finished and evaluated there whose run directory is absent here (a machine that lost its
  runs) keeps its entry, tables and curves, marked ``"recorded": true``, as long as its
  ``definition`` (:func:`acemsl.reproduce.arm_definition`: method, seed, preset, overrides,
  budgets, shared stages, tables, evaluation settings) is the experiment's; its run directory,
  when it holds a finished run, wins. Likewise an arm recorded as ``training`` (a run lost before
  it finished) keeps its recorded entry while the run here has trained fewer agent steps in the
  arm's own stages, with ``steps_here`` and ``wall_s_here``: what the run here has done so far.
* results.md: Table performance and Table tests beside the paper's figures, the runtime table
  (seconds per million agent steps) beside the paper's Table runtime, and a verdict for each of
  the paper's claims: *holds*, *does not hold* or *cannot tell*, decided by the 95 % interval of
  the difference of success rates: on paired episodes where both methods have them (arms of the
  same seed, Table performance cells that met the same targets, pooled over seeds and TDLs;
  Newcombe's interval for paired data, :func:`sr_difference_paired`, and McNemar's p), else
  Newcombe's hybrid score interval from the two Wilson intervals of the pooled counts: above 0
  holds, below 0 does not hold, containing 0 cannot tell; a claim whose arms have not finished
  cannot be told.
  Then the learning curves and, per stage, where its curriculum took the TDL (:func:`settled`)
  beside what the paper reports.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from acemsl.compare import mcnemar_p
from acemsl.evaluate import wilson_interval

__all__ = ["PAPER_PERFORMANCE", "PAPER_TESTS", "PAPER_RUNTIME", "CLAIMS", "collect", "write_results", "sr_difference",
           "sr_difference_paired", "paired_counts", "settled", "window_full",
           "recorded_arms", "CURVE_POINTS"]

#: rows kept of each stage's learning curves in results.json
CURVE_POINTS = 300
#: the learning-curve columns results.json keeps (the figures' panels and their spreads)
CURVE_KEYS = ("steps", "episodes", "reward", "episode_length", "tdl_mean", "tdl_std", "cum_sr_mean", "cum_sr_std")

#: the paper's Table performance: method -> {TDL: (SR %, TTR in its steps)}, 500 episodes per cell
PAPER_PERFORMANCE = {
    "td-a3c": {0.3: (5.4, 2052), 0.5: (3.8, 1434), 0.7: (0.6, 1800), 0.9: (0.0, None)},
    "ppo-no-aec": {0.3: (57.1, 129), 0.5: (43.9, 142), 0.7: (39.3, 468), 0.9: (25.1, 829)},
    "sac-aec": {0.3: (0.4, 255), 0.5: (0.4, 77), 0.7: (0.4, 154), 0.9: (0.0, None)},
    "ppo-aec": {0.3: (70.5, 180), 0.5: (52.9, 240), 0.7: (48.7, 295), 0.9: (31.7, 322)},
    "ppo-aec-sw": {0.3: (74.7, 158), 0.5: (63.7, 192), 0.7: (47.1, 208), 0.9: (32.7, 312)},
    "cm3": {0.3: (74.7, 154), 0.5: (64.3, 216), 0.7: (50.1, 232), 0.9: (37.3, 384)},
    "direct": {0.3: (69.1, 244), 0.5: (52.1, 333), 0.7: (35.3, 357), 0.9: (22.6, 522)},
    "acemsl": {0.3: (79.3, 107), 0.5: (66.5, 150), 0.7: (51.5, 182), 0.9: (38.5, 297)},
}
#: the paper's Table tests (ACEMSL, eps 0.3): drones -> {room: (SR %, TTR in its steps)}
PAPER_TESTS = {
    1: {"5x5x3": (75.4, 162), "8x8x3": (52.8, 301), "10x10x3": (16.0, 325)},
    2: {"5x5x3": (79.3, 107), "8x8x3": (61.1, 236), "10x10x3": (35.9, 256)},
    3: {"5x5x3": (63.8, 104), "8x8x3": (62.0, 178), "10x10x3": (41.9, 254)},
}
#: the paper's Table runtime: method -> (million steps, s per million steps, its std); Ryzen 9 5900X + RTX 3090
PAPER_RUNTIME = {
    "td-a3c": (12, 5085, 43), "ppo-no-aec": (12, 5548, 144), "sac-aec": (3, 305261, 23614),
    "ppo-aec": (12, 5807, 80), "ppo-aec-sw": (12, 5599, 30), "cm3": (15, 6715, 172), "direct": (12, 5991, 110),
    "acemsl": (15, 5732, 87),
}
ORDER = ["td-a3c", "ppo-no-aec", "sac-aec", "ppo-aec", "ppo-aec-sw", "cm3", "direct", "acemsl"]
LABEL = {"td-a3c": "TD-A3C", "ppo-no-aec": "PPO w/o AEC", "sac-aec": "SAC-AEC", "ppo-aec": "PPO-AEC",
         "ppo-aec-sw": "PPO-AEC-SW", "cm3": "CM3", "direct": "Direct", "acemsl": "ACEMSL"}
#: groups of arms that are not a method of the paper as its method file trains it (see :func:`group`)
GROUP_LABEL = {"ppo-aec-e2e": "PPO-AEC end to end (control)"}


def group(arm: dict) -> str:
    """An arm's group (:class:`acemsl.reproduce.ArmConfig` ``group``, default its method): the
    tables pool the seeds of a group; a group named after its method is that method's row, others
    (``ppo-aec-e2e``, the end-to-end control) get rows of their own."""
    return arm.get("group") or arm["method"]


def _label(g: str) -> str:
    return LABEL.get(g) or GROUP_LABEL.get(g) or g


def _groups(arms: list[dict], method: str) -> list[str]:
    """The groups of ``method``'s arms, the method's own first; the method alone when it has none."""
    found = list(dict.fromkeys(group(a) for a in arms if a["method"] == method))
    return sorted(found, key=lambda g: g != method) or [method]


#: the paper's claims decided by Table performance: (claim, better group, worse group)
CLAIMS = [
    ("AEC beats a fixed task difficulty (PPO-AEC over PPO w/o AEC)", "ppo-aec", "ppo-no-aec"),
    ("AEC-SW improves on AEC (PPO-AEC-SW over PPO-AEC)", "ppo-aec-sw", "ppo-aec"),
    ("ACEMSL beats CM3 (AEC in stage 2 over a fixed TDL)", "acemsl", "cm3"),
    ("Multistage learning beats training the swarm directly (CM3 over Direct)", "cm3", "direct"),
    ("ACEMSL beats Direct", "acemsl", "direct"),
    ("PPO beats SAC under AEC (PPO-AEC over SAC-AEC)", "ppo-aec", "sac-aec"),
    ("The pose input matters: PPO-AEC over the visual-only TD-A3C", "ppo-aec", "td-a3c"),
    ("Two searching drones beat one (ACEMSL over PPO-AEC-SW)", "acemsl", "ppo-aec-sw"),
    ("Training the encoder end to end beats the frozen one (the control: PPO-AEC end to end over PPO-AEC)",
     "ppo-aec-e2e", "ppo-aec"),
]


def sr_difference(s1: int, n1: int, s2: int, n2: int) -> tuple[float, float, float]:
    """Difference of two success rates p1 - p2 with Newcombe's 95 % hybrid score interval (as
    fractions): from the Wilson intervals (l1, u1), (l2, u2), ``d - sqrt((p1-l1)^2 + (u2-p2)^2)``
    to ``d + sqrt((u1-p1)^2 + (p2-l2)^2)``."""
    p1, p2 = s1 / max(n1, 1), s2 / max(n2, 1)
    l1, u1 = wilson_interval(s1, n1)
    l2, u2 = wilson_interval(s2, n2)
    d = p1 - p2
    return d, d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2), d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)


def sr_difference_paired(both: int, a_only: int, b_only: int, neither: int) -> tuple[float, float, float]:
    """Difference p_A - p_B of two success rates measured on the same episodes (each episode reached
    by both, by A only, by B only or by neither) with Newcombe's 95 % interval for paired data (his
    method 10, with the correction of the correlation that Altman et al.'s "Statistics with
    confidence" gives): the Wilson intervals (l1, u1), (l2, u2) of both rates and phi, the
    correlation of the two outcomes, ``d - sqrt((p1-l1)^2 - 2 phi (p1-l1)(u2-p2) + (u2-p2)^2)`` to
    ``d + sqrt((p2-l2)^2 - 2 phi (p2-l2)(u1-p1) + (u1-p1)^2)`` (as fractions). Positively correlated
    outcomes make it narrower than :func:`sr_difference` on the same counts."""
    n = both + a_only + b_only + neither
    s1, s2 = both + a_only, both + b_only
    p1, p2 = s1 / max(n, 1), s2 / max(n, 1)
    l1, u1 = wilson_interval(s1, n)
    l2, u2 = wilson_interval(s2, n)
    phi = 0.0
    margins = s1 * (n - s1) * s2 * (n - s2)
    if margins > 0:
        b = both * neither - a_only * b_only
        c = b - n / 2 if b > n / 2 else (b if b < 0 else 0.0)
        phi = c / math.sqrt(margins)
    d = p1 - p2
    lo = d - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    hi = d + math.sqrt(max(0.0, (p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1) + (u1 - p1) ** 2))
    return d, max(-1.0, lo), min(1.0, hi)


def paired_counts(a: str, b: str) -> tuple[int, int, int, int]:
    """(both, A only, B only, neither) of two paired cells' ``outcomes`` strings."""
    if len(a) != len(b):
        raise ValueError(f"paired_counts: {len(a)} episodes against {len(b)}")
    won = [(x.isupper(), y.isupper()) for x, y in zip(a, b)]
    return (sum(x and y for x, y in won), sum(x and not y for x, y in won), sum(y and not x for x, y in won),
            sum(not x and not y for x, y in won))


def _cell(c: dict) -> dict:
    return {
        "tdl": c["tdl"], "drones": c["drones"], "room": c["room"], "episodes": c["episodes"],
        "successes": c["successes"], "sr": c["sr"], "sr_ci": [c["sr_low"], c["sr_high"]],
        "ttr_decisions": c["ttr_steps_mean"], "ttr_paper_steps": c.get("ttr_paper_steps_mean"),
        "plain_view": {"episodes": c["visible_episodes"], "sr": c["visible_sr"], "ttr_decisions": c["visible_ttr_steps_mean"]},
        "hidden": {"episodes": c["hidden_episodes"], "sr": c["hidden_sr"], "ttr_decisions": c["hidden_ttr_steps_mean"]},
        "layout_seed": c.get("layout_seed", 0),
        # a paired cell's episodes (acemsl.evaluate.CellResult.outcomes) and the digest of their targets
        "outcomes": c.get("outcomes"), "targets": c.get("targets"),
    }


def _curve_record(stage_dir: Path) -> dict | None:
    """The stage's learning-curve columns (:data:`CURVE_KEYS`), at most :data:`CURVE_POINTS` rows
    evenly spread over its metrics rows (the first and last kept); None without rows."""
    import numpy as np

    from acemsl.plot import metric_rows

    rows = metric_rows(stage_dir)
    if not rows:
        return None
    keep = np.unique(np.linspace(0, len(rows) - 1, min(len(rows), CURVE_POINTS)).round().astype(int))

    def num(v):
        if v in ("", None):
            return None
        x = float(v)
        return float(f"{x:.6g}") if math.isfinite(x) else None  # JSON has no NaN or infinity

    return {k: [num(rows[i].get(k)) for i in keep] for k in CURVE_KEYS}


def recorded_arms(path: Path) -> dict[str, dict]:
    """The arms an earlier results.json (``path``) records as finished and evaluated (Table
    performance at least), or as training with steps in their own stages: name -> its entry; {}
    when the file does not exist."""
    from acemsl.config import ConfigError
    from acemsl.reproduce import _own_steps

    path = Path(path)
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text())
        arms = data["arms"]
        return {a["name"]: a for a in arms if (a.get("state") == "done" and a.get("tables", {}).get("performance"))
                or (a.get("state") == "training" and _own_steps(a["steps"], a.get("shared", {})) > 0)}
    except (ValueError, KeyError, TypeError, AttributeError) as err:
        raise ConfigError(f"{path}: not a results.json of acemsl reproduce ({type(err).__name__}: {err}); "
                          "expected an object with a list 'arms'") from None


def collect(exp, root: Path, recorded: dict[str, dict] | None = None) -> dict:
    """Everything results.json holds, read from the run directories of ``exp`` (and, for arms that
    ``recorded`` holds and whose run directories are absent, from there; see the module docstring)."""
    from acemsl.reproduce import _own_steps, arm_definition, arm_status

    arms = []
    for arm in exp.arms:
        st = arm_status(exp, arm, root, recorded=recorded)
        if st.get("recorded"):
            arms.append({**recorded[arm.name], "recorded": True})
            continue
        entry = {"name": arm.name, "method": arm.method, "group": arm.group or arm.method, "seed": arm.seed,
                 "preset": st["preset"], "state": st["state"],
                 "definition": arm_definition(exp, arm),
                 "steps": {s: v["steps"] for s, v in st["stages"].items()},
                 "budget": {s: v["budget"] for s, v in st["stages"].items()},
                 "shared": {s: v["shared_with"] for s, v in st["stages"].items() if "shared_with" in v},
                 "wall_s": sum(v["wall_s"] for v in st["stages"].values() if "shared_with" not in v),
                 "wall_s_with_shared": sum(v["wall_s"] for v in st["stages"].values()), "tables": {},
                 "curricula": {k: v for k, v in st["curricula"].items() if k not in st["stages"] or "shared_with" not in st["stages"][k]},
                 "curves": {s: c for s, v in st["stages"].items() if "shared_with" not in v
                            and (c := _curve_record(root / arm.name / s)) is not None}}
        for table in st["evaluated"]:
            data = json.loads((root / arm.name / "eval" / f"{table}.json").read_text())
            entry["tables"][table] = [_cell(c) for c in data["cells"]]
        lost = st.get("lost_record")
        if lost is not None and _own_steps(lost["steps"], lost["shared"]) > _own_steps(entry["steps"], entry["shared"]):
            # a run lost before it finished, further than the one here: its record stands, with what runs now
            entry = {**lost, "recorded": True, "steps_here": entry["steps"], "wall_s_here": entry["wall_s"]}
        arms.append(entry)
    return {"experiment": exp.name, "episodes_per_cell": exp.evaluation.episodes, "arms": arms}


def _pooled(arms: list[dict], g: str, table: str = "performance", tdls=None) -> dict[float, tuple[int, int]]:
    """TDL -> (successes, episodes) pooled over the finished, evaluated arms of group ``g``."""
    out: dict[float, tuple[int, int]] = {}
    for a in arms:
        if group(a) != g or a["state"] != "done" or table not in a["tables"]:
            continue
        for c in a["tables"][table]:
            if tdls is None or c["tdl"] in tdls:
                s, n = out.get(c["tdl"], (0, 0))
                out[c["tdl"]] = (s + c["successes"], n + c["episodes"])
    return out


def _fmt(v, spec=".1f", none="-"):
    return none if v is None else format(v, spec)


def _performance_rows(arms: list[dict], tdls: list[float]) -> list[str]:
    head = "| method | seeds | " + " | ".join(f"eps {t:g}: ours | paper" for t in tdls) + " |"
    lines = [head, "|---|---|" + "---|---|" * len(tdls)]
    for m, g in [(m, g) for m in ORDER for g in _groups(arms, m)]:
        done = [a for a in arms if group(a) == g and a["state"] == "done" and "performance" in a["tables"]]
        running = [a for a in arms if group(a) == g and a["state"] != "done"]
        cells = []
        for t in tdls:
            ours = [c for a in done for c in a["tables"]["performance"] if c["tdl"] == t]
            p = PAPER_PERFORMANCE.get(m, {}).get(t)
            paper = "-" if p is None else f"{p[0]:.1f} / {_fmt(p[1], '.0f', 'N.A.')}"
            if ours:
                s, n = sum(c["successes"] for c in ours), sum(c["episodes"] for c in ours)
                lo, hi = wilson_interval(s, n)
                ttrs = [c["ttr_paper_steps"] for c in ours if c["ttr_paper_steps"] is not None]
                hid = [c["hidden"]["sr"] for c in ours if c["hidden"]["sr"] is not None]
                spread = ""
                if len(ours) > 1:
                    srs = [c["sr"] for c in ours]
                    mean = sum(srs) / len(srs)
                    spread = f", seeds {mean:.1f} +- {math.sqrt(sum((x - mean) ** 2 for x in srs) / (len(srs) - 1)):.1f}"
                cells.append(f"{100 * s / n:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]{spread} / "
                             f"{_fmt(sum(ttrs) / len(ttrs) if ttrs else None, '.0f')}"
                             f" (hidden {_fmt(sum(hid) / len(hid) if hid else None, '.0f')} %)")
            else:
                steps = sum(sum(a["steps"].values()) for a in running if a["state"] == "training")
                cells.append(f"training ({steps:,} steps)" if steps else ("not started" if running else "-"))
            cells.append(paper)
        seeds = ", ".join(str(a["seed"]) for a in done) or "-"
        lines.append(f"| {_label(g)} | {seeds} | " + " | ".join(cells) + " |")
    return lines


def _paired(arms: list[dict], better: str, worse: str) -> tuple[list[int], list[float], list[int]] | None:
    """Pooled (both, A only, B only, neither) over the TDLs and seeds where an arm of group
    ``better`` and one of group ``worse`` of the same seed both have paired Table performance cells
    that met the same targets, with those TDLs and seeds; None where no such pair exists."""
    def cells(g):
        return {(a["seed"], c["tdl"]): c for a in arms if group(a) == g and a["state"] == "done"
                for c in a["tables"].get("performance", []) if c.get("outcomes")}

    a, b = cells(better), cells(worse)
    keys = sorted(k for k in set(a) & set(b) if a[k]["targets"] == b[k]["targets"])
    if not keys:
        return None
    total = [0, 0, 0, 0]
    for k in keys:
        total = [x + y for x, y in zip(total, paired_counts(a[k]["outcomes"], b[k]["outcomes"]))]
    return total, sorted({t for _, t in keys}), sorted({s for s, _ in keys})


def _verdicts(arms: list[dict], tdls: list[float]) -> list[str]:
    """A verdict per claim: from the paired episodes where both groups have them (the arms of
    :mod:`acemsl.reproduce` of one seed are evaluated on the same targets), else from the pooled
    success counts. The row names the seeds and TDLs it pooled."""
    lines = ["| claim | verdict | SR difference, 95 % interval (points) | episodes |", "|---|---|---|---|"]
    for claim, better, worse in CLAIMS:
        paired = _paired(arms, better, worse)
        if paired is not None:
            (both, a_only, b_only, neither), common, seeds = paired
            d, lo, hi = sr_difference_paired(both, a_only, b_only, neither)
            episodes = (f"{both + a_only + b_only + neither:,} paired (seeds {', '.join(map(str, seeds))}): "
                        f"{_label(better)} alone {a_only}, {_label(worse)} alone {b_only} "
                        f"(McNemar p {mcnemar_p(a_only, b_only):.2g})")
        else:
            a, b = _pooled(arms, better), _pooled(arms, worse)
            common = sorted(set(a) & set(b))
            if not common:
                lines.append(f"| {claim} | cannot tell (not yet trained and evaluated) | - | - |")
                continue
            s1, n1 = sum(a[t][0] for t in common), sum(a[t][1] for t in common)
            s2, n2 = sum(b[t][0] for t in common), sum(b[t][1] for t in common)
            d, lo, hi = sr_difference(s1, n1, s2, n2)
            episodes = f"{n1} vs {n2}, not paired"
        verdict = "holds" if lo > 0 else ("does not hold" if hi < 0 else "cannot tell")
        if verdict == "does not hold" or (verdict == "cannot tell" and d <= 0):
            verdict += f" ({_label(worse)} is {'better' if hi < 0 else 'not worse'} here)"
        lines.append(f"| {claim} | {verdict} | {100 * d:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] over eps "
                     f"{', '.join(f'{t:g}' for t in common)} | {episodes} |")
    return lines


def _tests_rows(arms: list[dict]) -> list[str]:
    done = [a for a in arms if a["method"] == "acemsl" and a["state"] == "done" and "tests" in a["tables"]]
    if not done:
        return ["Not yet evaluated (ACEMSL has not finished)."]
    rooms = ["5x5x3", "8x8x3", "10x10x3"]
    lines = ["| drones | " + " | ".join(f"{r}: ours | paper" for r in rooms) + " |", "|---|" + "---|---|" * len(rooms)]
    for n in (1, 2, 3):
        row = []
        for r in rooms:
            cs = [c for a in done for c in a["tables"]["tests"] if c["drones"] == n and c["room"] == r]
            if cs:
                s, e = sum(c["successes"] for c in cs), sum(c["episodes"] for c in cs)
                lo, hi = wilson_interval(s, e)
                ttrs = [c["ttr_paper_steps"] for c in cs if c["ttr_paper_steps"] is not None]
                row.append(f"{100 * s / e:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] / {_fmt(sum(ttrs) / len(ttrs) if ttrs else None, '.0f')}")
            else:
                row.append("-")
            p = PAPER_TESTS[n][r]
            row.append(f"{p[0]:.1f} / {p[1]}")
        lines.append(f"| {n} | " + " | ".join(row) + " |")
    return lines


def _generalisation_rows(arms: list[dict]) -> list[str]:
    """Per evaluated arm, room and TDL: SR, plain-view and hidden SR (95 % Wilson intervals) in the
    base layout and pooled over the held-out layouts."""
    lines = ["| arm | drones | room | eps | layouts | SR (episodes) | plain-view SR (episodes) | hidden SR (episodes) |",
             "|---|---|---|---|---|---|---|---|"]

    def rate(cs, part=None):
        if part is None:
            s, n = sum(c["successes"] for c in cs), sum(c["episodes"] for c in cs)
        else:
            n = sum(c[part]["episodes"] for c in cs)
            s = sum(round((c[part]["sr"] or 0.0) * c[part]["episodes"] / 100) for c in cs)
        if not n:
            return "- (0)"
        lo, hi = wilson_interval(s, n)
        return f"{100 * s / n:.1f} [{100 * lo:.0f}, {100 * hi:.0f}] ({n})"

    for a in arms:
        cells = a["tables"].get("generalisation", [])
        keys = dict.fromkeys((c["room"], c["tdl"], c["drones"]) for c in cells)
        for room, tdl, n in keys:
            for kind, pick in (("base", lambda c: c["layout_seed"] == 0), ("held-out", lambda c: c["layout_seed"] != 0)):
                cs = [c for c in cells if (c["room"], c["tdl"], c["drones"]) == (room, tdl, n) and pick(c)]
                if cs:
                    lines.append(f"| {a['name']} | {n} | {room} | {tdl:g} | {kind} | {rate(cs)} | "
                                 f"{rate(cs, 'plain_view')} | {rate(cs, 'hidden')} |")
    return lines if len(lines) > 2 else []


#: tables of standalone experiments that the results page shows when their files exist (paths from
#: the repository's root): title, file
STANDALONE = (
    ("Rooms never seen: the shipped models (2drones-v6, 1drone-v4) and the scripted teacher", "experiments/generalisation/shipped/generalisation.md"),
    ("Camera robustness: 2drones-v6", "experiments/camera-robustness/2drones-48s0/robustness.md"),
    ("Appearance robustness: 2drones-v6", "experiments/appearance-robustness/2drones-48s0/robustness.md"),
    # the shipped 2-drone model, 2drones-v10: v9 trained on (experiments/distilled-finetune/more), beside 2drones-v9
    *((f"{what}: the shipped 2-drone model (2drones-v10: v9 trained 1 M more PPO steps with the camera and the room's "
       f"look randomised; extensions){beside}", f"experiments/distilled-finetune/more/{part}")
      for what, beside, part in (("Robustness, every held-out set on 800 episodes", " beside 2drones-v9", "held-out-800/robustness.md"),
                                 ("Robustness, the training ranges", "", "training-ranges/robustness.md"),
                                 ("Paired episodes at every TDL", " beside 2drones-v9", "paired-v9/compare.md"),
                                 ("Rooms never seen", "", "generalisation/generalisation.md"))),
    # 2drones-v9: v8 trained on with the camera and appearance randomised (experiments/distilled-finetune,
    # extensions), beside 2drones-v8
    *((f"{what}: 2drones-v9 (v8 trained 1 M more PPO steps with the camera and the room's "
       f"look randomised; extensions){beside}", f"experiments/distilled-finetune/{part}")
      for what, beside, part in (("Robustness, every held-out set on 800 episodes", " beside 2drones-v8", "held-out-800/robustness.md"),
                                 ("Robustness, the training ranges", "", "training-ranges/robustness.md"),
                                 ("Paired episodes at every TDL", " beside 2drones-v8", "paired-v8/compare.md"),
                                 ("Rooms never seen", "", "generalisation/generalisation.md"))),
    # 2drones-v8: v6 with its CNN distilled on the wide texture families, reading the frame as rendered and
    # standardised (experiments/distilled-wide, extensions), beside 2drones-v7
    *((f"{what}: 2drones-v8 (v6 with its CNN distilled on the wide texture families, "
       "as rendered and standardised; extensions) beside 2drones-v7", f"experiments/distilled-wide/{part}")
      for what, part in (("Robustness, every held-out set on 800 episodes", "held-out-800/robustness.md"),
                         ("Camera robustness", "camera/robustness.md"), ("Appearance robustness", "appearance/robustness.md"),
                         ("Rooms never seen", "generalisation/generalisation.md"))),
    # 2drones-v7: v6 with its CNN distilled (experiments/distilled-encoder, an extension)
    *((f"{what}: 2drones-v7 (v6 with its CNN distilled, an extension) beside 2drones-v6",
       f"experiments/distilled-encoder/{part}")
      for what, part in (("Camera robustness", "camera/robustness.md"), ("Appearance robustness", "appearance/robustness.md"),
                         ("Rooms never seen", "generalisation/generalisation.md"))),
    # the shipped 1-drone model, 1drone-v6: v4 with its CNN distilled as 2drones-v8's (experiments/distilled-wide/1drone)
    *((f"{what}: the shipped 1-drone model (1drone-v6: v4 with its CNN distilled on the wide texture families, "
       f"as rendered and standardised; extensions){beside}", f"experiments/distilled-wide/1drone/{part}")
      for what, beside, part in (("Robustness, every held-out set on 800 episodes", " beside 1drone-v5", "held-out-800/robustness.md"),
                                 ("Camera robustness", " beside 1drone-v5", "camera/robustness.md"),
                                 ("Appearance robustness", " beside 1drone-v5", "appearance/robustness.md"),
                                 ("Rooms never seen", "", "generalisation/generalisation.md"))),
    *((f"{what}: 1drone-v5 (v4 with its CNN distilled, an extension) beside 1drone-v4",
       f"experiments/distilled-encoder/1drone/{part}")
      for what, part in (("Camera robustness", "camera/robustness.md"), ("Appearance robustness", "appearance/robustness.md"),
                         ("Rooms never seen", "generalisation/generalisation.md"))),
    # training across rooms (experiments/rooms, an extension): the clones, on the same episodes as the rows above
    *((f"{what}: {who} (training across rooms, an extension)", f"experiments/rooms/{name}/{part}")
      for name, who in (("clone", "the 2-drone clone of the teacher, from 2drones-v6"),
                        ("clone-rooms-encoder", "the 2-drone clone of the teacher, on the rooms' encoder"),
                        ("clone-rooms-encoder-ppo", "the clone on the rooms' encoder after 2 M PPO steps with the teacher's loss"),
                        ("clone-1drone", "the 1-drone clone of the teacher, from 1drone-v4"))
      for what, part in (("Rooms never seen", "generalisation/generalisation.md"), ("Camera robustness", "camera/robustness.md"),
                         ("Appearance robustness", "appearance/robustness.md"))),
    # the shipped model fine-tuned with the camera and appearance randomised (experiments/robust-finetune)
    *((f"{what}: 2drones-v6 fine-tuned with the camera and appearance randomised (an extension)",
       f"experiments/robust-finetune/{part}")
      for what, part in (("Camera robustness", "camera/robustness.md"), ("Appearance robustness", "appearance/robustness.md"),
                         ("Rooms never seen", "generalisation/generalisation.md"))),
    # the teacher's sweep route (experiments/sweep-teacher, an extension): the teacher, then its clone across rooms
    ("Rooms never seen: the scripted teacher's sweep route (an extension)", "experiments/sweep-teacher/teacher/generalisation.md"),
    ("Rooms never seen: the 2-drone clone of the sweep teacher across rooms (an extension)",
     "experiments/sweep-teacher/clone/generalisation/generalisation.md"),
    # the shipped recipe's teacher steps on a randomised encoder (experiments/robust-clone, an extension)
    *((f"{what}: the 2drones-v6 recipe's teacher steps on an encoder pretrained with the camera and appearance randomised (an extension)",
       f"experiments/robust-clone/{part}")
      for what, part in (("Camera robustness", "camera/robustness.md"), ("Appearance robustness", "appearance/robustness.md"),
                         ("Rooms never seen", "generalisation/generalisation.md"))),
    *((f"{what}: the same after 2 M more PPO steps with the teacher's loss (experiments/robust-clone/more, an extension)",
       f"experiments/robust-clone/more/{part}")
      for what, part in (("Camera robustness", "camera/robustness.md"), ("Appearance robustness", "appearance/robustness.md"),
                         ("Rooms never seen", "generalisation/generalisation.md"))),
    # 2drones-v6's CNN distilled reading the frame as rendered and standardised (experiments/distilled-both, not shipped)
    *((f"{what}: 2drones-v6 with its CNN distilled on frames as rendered and standardised (an extension, not shipped) "
       "beside 2drones-v7", f"experiments/distilled-both/{part}")
      for what, part in (("Camera robustness", "camera/robustness.md"), ("Appearance robustness", "appearance/robustness.md"))),
)


def _standalone_sections(md_dir: Path) -> list[str]:
    import os

    out = []
    for title, rel in STANDALONE:
        path = Path(rel)
        if path.is_file():
            link = Path(os.path.relpath(path.resolve(), Path(md_dir).resolve())).as_posix()
            out += [f"## {title}", "", f"From [{rel}]({link}); the command is its first line.", "",
                    path.read_text().rstrip(), ""]
    return out


#: the paper's learning-curve figures: name -> (title, methods, stage)
FIGURES = {
    "single-train": ("Fig. single-train: one drone", ("ppo-aec", "ppo-aec-sw", "ppo-no-aec", "td-a3c", "sac-aec"), "stage1"),
    "stage1-train": ("Fig. stage1-train: ACEMSL's stage 1", ("acemsl",), "stage1"),
    "multi-train": ("Fig. multi-train: two drones", ("acemsl", "cm3", "direct"), "stage2"),
}


def _curves(arms: list[dict], out_dir: Path, md_dir: Path) -> list[str]:
    """The paper's four-panel figures from the arms' curves so far (mean and +-1 std over seeds;
    arms still training included, to where they are); markdown lines embedding them."""
    import numpy as np

    from acemsl.plot import plot_curves

    lines = []
    for name, (title, methods, stage) in FIGURES.items():
        data = []
        for a in arms:
            c = a.get("curves", {}).get(stage)
            if a["method"] in methods and c and c.get("steps"):
                cols = {k: np.array([np.nan if v is None else v for v in c.get(k) or [None] * len(c["steps"])], dtype=float)
                        for k in CURVE_KEYS}  # a column an older record lacks is NaN
                data.append((re.sub(r"-s\d+$", "", a["name"]), cols))
        if not data:
            (out_dir / f"curves-{name}.png").unlink(missing_ok=True)  # a figure of runs no longer here
            continue
        png = plot_curves(data, out_dir / f"curves-{name}.png")
        rel = png.relative_to(md_dir) if png.is_relative_to(md_dir) else png
        labels = sorted({lab for lab, _ in data})
        lines += [f"### {title} ({stage}; {len(data)} run(s): {', '.join(labels)})", "", f"![{name}]({rel})", ""]
    return lines


#: what the paper reports of where the TDL went in training (Figs. single-train and multi-train)
PAPER_CURRICULUM = {
    ("ppo-aec", "stage1"): "rose after the cumulative SR crossed 0.85 (4.5 M steps); 0.48 from 9.4 M, SR 0.80",
    ("ppo-aec-sw", "stage1"): "rose faster, to 0.8, oscillating more",
    ("td-a3c", "stage1"): "stayed at 0.1 (SR below 0.10)",
    ("sac-aec", "stage1"): "stayed at 0.1 (SR below 0.10)",
    ("acemsl", "stage2"): "above CM3's fixed 0.3",
    # ACEMSL's and CM3's shared stage 1 is PPO-AEC's first 3 M steps
    ("acemsl", "stage1"): "PPO-AEC's TDL rose only after 4.5 M steps, beyond this stage",
    ("cm3", "stage1"): "PPO-AEC's TDL rose only after 4.5 M steps, beyond this stage",
}
#: a stage's TDL has settled where it stays within this of its mean over the last fifth of the stage
SETTLED = 0.05


def settled(steps, tdl) -> dict | None:
    """Where a stage's TDL (the mean over environments, per update) went: its mean and range over
    the last fifth of the rows, ``since``: the first step from which it stays within :data:`SETTLED`
    of that mean to the end (None when even the last row is not: it has not settled), and
    ``start``: its first row (after the first update); None without values."""
    import numpy as np

    t = np.array([np.nan if v is None else v for v in tdl], dtype=float)
    keep = np.isfinite(t)
    if not keep.any():
        return None
    t, st = t[keep], np.asarray(steps, dtype=float)[keep]
    tail = t[-max(1, len(t) // 5):]
    mean = float(tail.mean())
    near = np.abs(t - mean) <= SETTLED
    i = len(t) - 1
    while i > 0 and near[i - 1]:
        i -= 1
    since = float(st[i]) if near[-1] else None
    return {"mean": mean, "min": float(tail.min()), "max": float(tail.max()), "since": since, "start": float(t[0])}


def window_full(steps, episodes, window: int, windows: int) -> tuple[float | None, float]:
    """AEC-SW: the first step at which the stage's episodes so far fill every window (``windows``
    windows of ``window`` episodes, one per environment unless shared; None: never within the
    curve), and the episodes per window at the end of the curve."""
    per = [None if e is None else e / windows for e in episodes]
    full = next((st for st, e in zip(steps, per) if e is not None and e >= window), None)
    last = next((e for e in reversed(per) if e is not None), 0.0)
    return (None if full is None else float(full)), float(last)


def _curriculum_cell(cur, c: dict) -> str:
    if cur is None:
        return "-"
    if isinstance(cur, str):  # an entry of an older results.json
        return cur
    if cur.get("kind") != "aec-sw" or not c.get("episodes"):
        return cur["label"]
    full, per = window_full(c["steps"], c["episodes"], cur["window"], cur["windows"])
    return cur["label"] + ("; its window full from " + format(full / 1e6, ".2f") + " M steps" if full is not None else
                           f"; its window never full ({per:.0f} of {cur['window']} episodes per window at the end)")


def _curriculum_rows(arms: list[dict]) -> list[str]:
    lines = ["| arm | stage | curriculum | steps so far | TDL after the first update | TDL over the last fifth: mean (min-max) "
             f"| within {SETTLED} of it from | TDL spread over environments at the end | cumulative SR at the end | paper |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for m in ORDER:
        for a in [x for x in arms if x["method"] == m]:
            for stage, c in a.get("curves", {}).items():
                got = settled(c.get("steps", []), c.get("tdl_mean", []))
                if got is None:
                    continue
                spread, sr = (c.get("tdl_std") or [None])[-1], (c.get("cum_sr_mean") or [None])[-1]
                lines.append(f"| {a['name']} | {stage} | {_curriculum_cell(a.get('curricula', {}).get(stage), c)} | "
                             f"{int(c['steps'][-1]):,} | "
                             f"{got['start']:.2f} | {got['mean']:.2f} ({got['min']:.2f}-{got['max']:.2f}) | "
                             f"{'never' if got['since'] is None else format(got['since'] / 1e6, '.2f') + ' M'} | "
                             f"{_fmt(spread, '.2f')} | {_fmt(sr, '.2f')} | "
                             f"{PAPER_CURRICULUM.get((m, stage), '-')} |")
    return lines if len(lines) > 2 else []


def _runtime_rows(arms: list[dict]) -> list[str]:
    from acemsl.reproduce import _own_steps

    lines = ["| method | arm | state | agent steps | wall (h) | s per million steps | paper: s per million steps |",
             "|---|---|---|---|---|---|---|"]
    for m in ORDER:
        for a in [x for x in arms if x["method"] == m]:
            steps = sum(a["steps"].values())  # a shared stage counts, as the paper counts ACEMSL's and CM3's stage 1
            wall = a["wall_s_with_shared"]
            rate = f"{wall / steps * 1e6:.0f}" if steps else "-"
            p = PAPER_RUNTIME.get(m)
            state = a["state"] + (", recorded" if a.get("recorded") else "") \
                + (f", {_own_steps(a['steps_here'], a['shared']):,} steps so far here" if "steps_here" in a else "") + ("" if not a["shared"] else f" (shares {', '.join(a['shared'])} with {', '.join(a['shared'].values())})")
            lines.append(f"| {LABEL[m]} | {a['name']} | {state} | {steps:,} | {wall / 3600:.1f} | {rate} | "
                         f"{'-' if p is None else f'{p[1]:,} +- {p[2]:,}'} |")
    return lines


def write_results(exp, root: Path, out_md: Path, out_json: Path, config_path: str,
                  recorded: dict[str, dict] | None = None) -> dict:
    """Write results.json and results.md (see the module docstring); returns the collected data."""
    from acemsl.checkpoint import atomic_write
    from acemsl.reproduce import _own_steps

    data = collect(exp, root, recorded)
    out_json.parent.mkdir(parents=True, exist_ok=True)
    text = (json.dumps(data, indent=1) + "\n").encode()
    atomic_write(out_json, lambda f: f.write(text))
    tdls = list(exp.evaluation.tdls)
    arms = data["arms"]
    done = sum(a["state"] == "done" for a in arms)
    md = [
        "# Results",
        "",
        f"Generated by `acemsl reproduce {config_path}{' --keep-recorded' if recorded is not None else ''} --results` "
        f"from the run directories of the "
        f"experiment `{exp.name}` ({done} of {len(arms)} arms finished); machine-readable: "
        f"[results/results.json]({out_json.name if out_json.parent == out_md.parent else 'results/' + out_json.name}).",
        "",
        *([f"Recorded arms (finished and evaluated, their run directories not on this machine; entries, tables and "
           f"curves kept from the results.json this page replaces, `--keep-recorded`): "
           f"{', '.join(a['name'] for a in arms if a.get('recorded') and a['state'] == 'done')}.", ""]
          if any(a.get("recorded") and a["state"] == "done" for a in arms) else []),
        *([f"Recorded runs lost before they finished (their run directories not on this machine; steps, curves and "
           f"curricula kept from the results.json this page replaces, `--keep-recorded`; each is training again "
           f"from zero): " + "; ".join(f"{a['name']} recorded at {_own_steps(a['steps'], a['shared']):,} agent steps, "
                                        f"{_own_steps(a['steps_here'], a['shared']):,} so far here" for a in lost) + ".", ""]
          if (lost := [a for a in arms if a.get("recorded") and a["state"] == "training"]) else []),
        "Our cells: SR in % over the evaluated episodes with its 95 % Wilson interval (pooled over seeds; "
        "with several seeds also their mean +- std), then TTR in the paper's steps (decisions x 5 physics steps "
        "of 0.02 s) over successful episodes, and the SR on hidden targets. The paper's: SR / TTR as printed.",
        "",
        f"## Table performance (5x5x3, {exp.evaluation.episodes} episodes per cell and seed)",
        "",
        *_performance_rows(arms, tdls),
        "",
        "## The paper's claims",
        "",
        "Each claim compares two groups on Table performance: holds where the 95 % interval of the SR "
        "difference lies above 0, does not hold where it lies below, cannot tell otherwise. Arms of one seed "
        "meet the same targets, so the difference is taken on paired episodes (Newcombe's interval for "
        "paired rates, McNemar's p on the episodes one group reached and the other did not), pooled over "
        "seeds and TDLs; without such pairs, on the pooled counts (not paired).",
        "",
        *_verdicts(arms, tdls),
        "",
        "## Table tests (ACEMSL, eps 0.3: swarm size by room)",
        "",
        *_tests_rows(arms),
        "",
        "## Runtime",
        "",
        "Ours: this machine's wall time of training (evaluation excluded; a shared stage 1 counted in both arms, "
        "as the paper counts it for CM3 and ACEMSL); the paper's: a Ryzen 9 5900X with an RTX 3090.",
        "",
        *_runtime_rows(arms),
        "",
    ]
    curves = _curves(arms, out_json.parent, out_md.parent)
    if curves:
        md += ["## Learning curves (the paper's four panels; arms still training included as far as they got)", "",
               *curves]
    curricula = _curriculum_rows(arms)
    if curricula:
        md += ["## Where the curriculum went (the TDL in training)", "",
               "Per stage, from its learning curve: the TDL is the mean over the stage's environments (each "
               "runs its own curriculum unless `curriculum.shared` is set). With AEC (the cumulative SR, the "
               "paper's Algorithm 1) an environment's TDL moves only while its SR since the start of the stage "
               "lies outside [sr_l, sr_h] (the paper's [0.40, 0.85]), and one more episode moves that SR by "
               "1 / (episodes so far): once inside the band, the TDL stays where it is for as long as the SR "
               "does. AEC-SW's SR is that of its last `window` episodes, and a fixed curriculum never moves. "
               "The paper's column gives what its figures and text report.", "", *curricula, ""]
    gen = _generalisation_rows(arms)
    if gen:
        md += ["## Rooms never seen (held-out furniture layouts)", "",
               f"Held-out layout seeds {', '.join(map(str, exp.evaluation.held_out_layouts))}, "
               f"{exp.evaluation.held_out_episodes} episodes each; base: layout 0, {exp.evaluation.episodes} episodes.", "",
               *gen, ""]
    if exp.shipped_tables:
        md += _standalone_sections(out_md.parent)
    out_md.write_text("\n".join(md))
    return data
