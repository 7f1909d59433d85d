"""The paper's four-panel learning-curve figure (Fig. single-train / multi-train) from run directories.

Panels: (a) cumulative reward, (b) episode length, (c) task difficulty level, (d) cumulative
success rate, against training steps. Each run's curve is already a mean over its training
environments (TDL and cumulative SR also carry the std over environments); with several runs
the figure shows the mean over runs with a band of +-1 std over runs (or over environments
for a single run). Runs sharing a label (default: the method name) are grouped.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from acemsl.config import ConfigError

__all__ = ["read_metrics", "plot_runs", "plot_curves", "group_curve", "cut_at", "band_limits"]

PANELS = [("reward", None, "Cumulative reward"), ("episode_length", None, "Episode length"),
          ("tdl_mean", "tdl_std", "Task difficulty level"), ("cum_sr_mean", "cum_sr_std", "Cumulative success rate")]
#: quantities that live in [0, 1]: their +-1 std band is clipped there
BOUNDED = {"tdl_mean", "cum_sr_mean"}


def band_limits(key: str, mean: np.ndarray, std: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The +-1 std band of a panel, clipped to [0, 1] for the TDL and the success rate."""
    lo, hi = mean - std, mean + std
    if key in BOUNDED:
        lo, hi = np.clip(lo, 0.0, 1.0), np.clip(hi, 0.0, 1.0)
    return lo, hi


def metric_rows(stage_dir: str | Path) -> list[dict[str, str]]:
    """The rows of a stage's ``metrics.csv`` (one per update, as text); [] when it has none."""
    path = Path(stage_dir) / "metrics.csv"
    if not path.is_file():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def read_metrics(run: str | Path, stage: str | None = None) -> tuple[str, dict[str, np.ndarray]]:
    run = Path(run)
    if (run / "metrics.csv").exists():
        path, label = run / "metrics.csv", run.parent.name
    else:
        stages = sorted(p.parent.name for p in run.glob("*/metrics.csv"))
        if not stages:
            what = "no such directory" if not run.is_dir() else "no metrics.csv in it or its stages"
            raise ConfigError(f"{run}: {what}; expected a run directory of acemsl train")
        import yaml

        cfg = yaml.safe_load((run / "config.yaml").read_text()) if (run / "config.yaml").exists() else {}
        order = [s["name"] for s in cfg.get("stages", [])] or stages
        if stage is not None and stage not in stages:
            raise ConfigError(f"--stage: {run} has no stage {stage!r} with metrics (stages: {stages})")
        chosen = stage or [s for s in order if s in stages][-1]
        path, label = run / chosen / "metrics.csv", cfg.get("method", run.name)
    rows = metric_rows(path.parent)
    if not rows:
        raise ConfigError(f"{path}: no rows yet; expected at least one PPO update's metrics")
    cols = {k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows]) for k in rows[0] if k != "stage"}
    return label, cols


def cut_at(cols: dict[str, np.ndarray], max_steps: int) -> dict[str, np.ndarray]:
    """The metric rows up to the first one at or beyond ``max_steps`` steps."""
    n = int(np.searchsorted(cols["steps"], max_steps, side="left")) + 1
    return {k: v[:n] for k, v in cols.items()}


def plot_runs(runs, out: str | Path, stage: str | None = None, labels: list[str] | None = None,
              max_steps: int | None = None) -> Path:
    """The four panels for ``runs``; ``max_steps`` cuts every curve after the first row at or beyond
    that many steps (to compare runs at an equal budget when some trained on)."""
    data = [read_metrics(r, stage) for r in runs]
    if labels:
        if len(labels) != len(runs):
            raise ConfigError(f"--labels: {len(labels)} labels for {len(runs)} runs")
        data = [(lab, d) for lab, (_, d) in zip(labels, data)]
    return plot_curves(data, out, max_steps=max_steps)


def group_curve(ds: list[dict[str, np.ndarray]], key: str, std_key: str | None = None):
    """(steps, mean, band) of one panel over a group of runs: each run's ``key`` interpolated at the
    first run's steps up to where the shortest run ends; the band is the std over runs, or for a
    single run its ``std_key`` column (None without one)."""
    end = min(d["steps"][-1] for d in ds)
    x = ds[0]["steps"][ds[0]["steps"] <= end]
    ys = np.stack([np.interp(x, d["steps"], d[key]) for d in ds])
    mean = np.nanmean(ys, 0)
    if len(ds) > 1:
        band = np.nanstd(ys, 0)
    elif std_key:
        band = ds[0][std_key][: len(x)]
    else:
        band = None
    return x, mean, band


def plot_curves(data: list[tuple[str, dict[str, np.ndarray]]], out: str | Path, max_steps: int | None = None) -> Path:
    """The four panels for curves already read: (label, columns) pairs, columns as
    :func:`read_metrics` gives them (``steps`` and the panels' keys). Curves sharing a label are one
    group: their mean and +-1 std over runs, each run interpolated at the steps of the group's first
    run up to where the shortest run ends (runs need not log at the same steps)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if max_steps is not None:
        data = [(lab, cut_at(d, max_steps)) for lab, d in data]
    groups: dict[str, list[dict]] = {}
    for lab, d in data:
        groups.setdefault(lab, []).append(d)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for (key, std_key, title), ax, letter in zip(PANELS, axes.ravel(), "abcd"):
        for lab, ds in groups.items():
            x, mean, band = group_curve(ds, key, std_key)
            ax.plot(x, mean, label=f"{lab} (n={len(ds)})")
            if band is not None:
                ax.fill_between(x, *band_limits(key, mean, band), alpha=0.25)
        ax.set_title(f"({letter}) {title}")
        ax.set_xlabel("training steps")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
