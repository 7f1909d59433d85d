"""Robustness of trained policies to the camera and the room's look: success rates under named perturbation sets.

Every set is a ``SimConfig.randomise.camera`` (:mod:`acemsl.sim.camera_effects`) applied to the
frames the policy sees, or a ``SimConfig.randomise.appearance`` (:mod:`acemsl.sim.appearance`):
the room's colours, textures, the target's tint and the lights; each model runs the same episodes
under every set: the targets come from
:func:`acemsl.evaluate.paired_targets` (``evaluate_cell(..., paired=True)``), so that a set's
difference from ``none`` is the perturbation's, not a different draw of targets (the check
``same_targets`` compares the episodes' targets across sets). Reported per model and set: SR,
plain-view SR and hidden SR (%), each with its 95 % Wilson interval, and the change of SR from
``none``.

Sets (:data:`SETS`): ``none``; ``colour`` (exposure, white balance, gamma, brightness, flicker),
``noise-blur`` (sensor noise, motion blur, defocus), ``codec`` (JPEG) and ``all``, each at the
training ranges :data:`acemsl.sim.camera_effects.TRAINING_CAMERA`; the ``*-held-out`` sets draw
from beyond those ranges only (stronger colour casts, exposures, noise, blur, lower JPEG
qualities), so a model trained with the training ranges has never seen them; ``pipeline`` renders
at 4x the policy's size, compresses there (JPEG quality 70-90) and resizes to the policy's input
as ``acemsl.deploy.fly`` does.

Appearance sets (:data:`APPEARANCE_SETS`): ``appearance`` draws the training ranges
:data:`acemsl.sim.appearance.TRAINING_APPEARANCE`; ``textures-held-out`` textures every surface
with the texture families training never draws; ``colours-held-out``, ``light-held-out`` and
``appearance-held-out`` draw from beyond the training ranges only
(:data:`acemsl.sim.appearance.HELD_OUT_APPEARANCE`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acemsl.evaluate import (CellCache, cell_dict, evaluate_cell, model_name, load_eval_policy, one_torch_thread,
                             wilson_interval, write_table)
from acemsl.sim.appearance import HELD_OUT_APPEARANCE, HELD_OUT_TEXTURE_FAMILIES, TRAINING_APPEARANCE
from acemsl.sim.camera_effects import TRAINING_CAMERA

__all__ = ["SETS", "APPEARANCE_SETS", "DEFAULT_SETS", "robustness", "markdown_robustness", "write_robustness", "paired_change", "perturbation",
           "rewrite_robustness"]

_T = TRAINING_CAMERA
_COLOUR = ("exposure_stops", "exposure_jitter_stops", "white_balance_stops", "gamma_stops", "brightness")
_NOISE_BLUR = ("noise_sigma", "exposure_time", "defocus_sigma")
_COLOUR_OUT = {"exposure_stops": (0.5, 0.8), "exposure_jitter_stops": 0.06, "white_balance_stops": (0.3, 0.45),
               "gamma_stops": (0.3, 0.45), "brightness": (15.0, 30.0)}
_NOISE_BLUR_OUT = {"noise_sigma": (6.0, 12.0), "exposure_time": (0.02, 0.04), "defocus_sigma": (0.7, 1.2)}
_CODEC_OUT = {"jpeg_quality": (10, 39)}

#: name -> (camera config, held out of the training ranges, description)
SETS: dict[str, tuple[dict, bool, str]] = {
    "none": ({}, False, "frames as rendered"),
    "colour": ({k: _T[k] for k in _COLOUR}, False, "exposure +-0.5 stop, white balance +-0.3 stop per channel, gamma +-0.3 stop, brightness +-15, flicker"),
    "noise-blur": ({k: _T[k] for k in _NOISE_BLUR}, False, "noise sigma 0-6, motion blur over 0-20 ms, defocus sigma 0-0.7 px"),
    "codec": ({"jpeg_quality": _T["jpeg_quality"]}, False, "JPEG quality 40-95"),
    "all": (dict(_T), False, "all of the above together"),
    "colour-held-out": (_COLOUR_OUT, True, "exposure 0.5-0.8 stop, white balance 0.3-0.45 stop per channel, gamma 0.3-0.45 stop, brightness 15-30 (either sign), stronger flicker"),
    "noise-blur-held-out": (_NOISE_BLUR_OUT, True, "noise sigma 6-12, motion blur over 20-40 ms, defocus sigma 0.7-1.2 px"),
    "codec-held-out": (_CODEC_OUT, True, "JPEG quality 10-39"),
    "all-held-out": ({**_COLOUR_OUT, **_NOISE_BLUR_OUT, **_CODEC_OUT}, True, "all held-out sets together"),
    "pipeline": ({"render_scale": 4, "jpeg_quality": (70, 90)}, False, "rendered at 4x, JPEG 70-90 there, resized as acemsl fly does"),
}
_H = HELD_OUT_APPEARANCE
_SURFACE_COLOUR = ("hue_shift_deg", "saturation_stops", "value_stops", "target_saturation", "target_value")
_LIGHT = ("light_yaw_deg", "light_elevation_deg", "light_warmth_stops", "light_intensity_stops")

#: name -> (appearance config, held out of the training ranges, description)
APPEARANCE_SETS: dict[str, tuple[dict, bool, str]] = {
    "appearance": (dict(TRAINING_APPEARANCE), False, "surface colours (hue +-25 deg, saturation +-0.5 stop, value +-0.4 stop), "
                   "half the surfaces textured (wood, fabric, paint, tiles), target tint, light direction, colour and intensity"),
    "textures-held-out": ({"texture": 1.0, "texture_families": HELD_OUT_TEXTURE_FAMILIES}, True,
                          "every surface textured with families training never draws: " + ", ".join(HELD_OUT_TEXTURE_FAMILIES)),
    "colours-held-out": ({k: _H[k] for k in _SURFACE_COLOUR}, True, "hue 25-90 deg, saturation 0.5-1 stop, value 0.4-0.8 stop "
                         "(either sign), a stronger and darker target tint"),
    "light-held-out": ({k: _H[k] for k in _LIGHT}, True, "light azimuth 45-180 deg, elevation 15-30 deg, warmth 0.4-0.8 stop, "
                       "intensity 0.3-0.6 stop (either sign)"),
    "appearance-held-out": (dict(_H), True, "all held-out appearance sets together"),
}
DEFAULT_SETS = tuple(SETS) + tuple(APPEARANCE_SETS)


def perturbation(name: str) -> tuple[dict, dict, bool, str]:
    """(camera config, appearance config, held out, description) of a set of either kind."""
    if name in SETS:
        camera, held_out, about = SETS[name]
        return camera, {}, held_out, about
    appearance, held_out, about = APPEARANCE_SETS[name]
    return {}, appearance, held_out, about


def _ci(successes: int, n: int) -> tuple[float, float]:
    lo, hi = wilson_interval(successes, n)
    return 100.0 * lo, 100.0 * hi


def robustness(models, drones, sets=DEFAULT_SETS, episodes: int = 100, tdl: float = 0.3, seed: int = 0,
               n_envs: int = 16, t_max: int = 1000, room: str = "5x5x3", progress=None,
               cache: CellCache | None = None) -> list[dict]:
    """One row per model and set: the set, its camera config, ``cell`` (:func:`acemsl.evaluate.cell_dict`),
    SR, plain-view and hidden SR with 95 % Wilson intervals, the change of SR from the model's
    ``none`` row (when run) and ``same_targets`` (the episodes' targets equal those of the model's
    first set). ``drones``: one swarm size per model (or one for all). ``cache``: cells found there
    are not run again, and each cell run is put there."""
    models = [str(m) for m in models]
    drones = list(drones) if hasattr(drones, "__len__") else [drones]
    if len(drones) == 1:
        drones = drones * len(models)
    if len(drones) != len(models):
        raise ValueError(f"robustness: {len(models)} models but {len(drones)} swarm sizes")
    unknown = [s for s in sets if s not in DEFAULT_SETS]
    if unknown:
        raise ValueError(f"robustness: unknown sets {unknown}; known: {', '.join(DEFAULT_SETS)}")
    rows = []
    cache = cache if cache is not None else CellCache(None)
    with one_torch_thread():
        for model, n in zip(models, drones):
            first, base = None, None
            for name in sets:
                camera, appearance, held_out, about = perturbation(name)
                key = CellCache.key(model, table="robustness", set=name, camera=camera, appearance=appearance, drones=n,
                                    room=room, tdl=tdl, episodes=episodes, seed=seed, n_envs=n_envs, t_max=t_max)

                def run(model=model, n=n, camera=camera, appearance=appearance):
                    return evaluate_cell(load_eval_policy(model, seed=seed), tdl, n, room, episodes, seed, n_envs, t_max,
                                         paired=True, sim={"randomise": {"camera": camera, "appearance": appearance}})

                c = cache.cell(key, run)  # an entry of an older version's file (no cell of its own) runs again
                digest = c.targets  # the digest of the episodes' targets: equal for every set of a model
                first = first or digest
                vis = round((c.visible_sr or 0.0) * c.visible_episodes / 100)
                hid = round((c.hidden_sr or 0.0) * c.hidden_episodes / 100)
                row = {"model": model, "name": model_name(model), "drones": n, "set": name, "held_out": held_out,
                       "about": about, "camera": camera, "appearance": appearance, "episodes": c.episodes, "tdl": tdl, "seed": seed,
                       "sr": c.sr, "sr_ci": [c.sr_low, c.sr_high],
                       "visible_episodes": c.visible_episodes, "visible_sr": c.visible_sr, "visible_sr_ci": list(_ci(vis, c.visible_episodes)),
                       "hidden_episodes": c.hidden_episodes, "hidden_sr": c.hidden_sr, "hidden_sr_ci": list(_ci(hid, c.hidden_episodes)),
                       "targets": digest, "same_targets": digest == first, "cell": cell_dict(c)}
                if name == "none":
                    base = c.sr
                row["delta_sr"] = None if base is None else c.sr - base
                rows.append(row)
                if progress is not None:
                    progress(row)
    return _with_changes(rows)


def _with_changes(rows: list[dict]) -> list[dict]:
    """``rows`` with each set's change from "none" (``delta_sr``, where it ran after the set) and its
    interval over the paired episodes (``delta_sr_ci``) filled in where missing (rows of older files)."""
    for r in rows:
        b = next((s for s in rows if s["model"] == r["model"] and s["set"] == "none"), None)
        if r["delta_sr"] is None and b is not None:
            r["delta_sr"] = r["sr"] - b["sr"]
        if "delta_sr_ci" not in r:
            ch = (paired_change((r.get("cell") or {}).get("outcomes"), (b.get("cell") or {}).get("outcomes"))
                  if b is not None and r["set"] != "none" else None)
            r["delta_sr_ci"] = None if ch is None else [ch[1], ch[2]]
    return rows


def paired_change(outcomes: str | None, base: str | None) -> tuple[float, float, float] | None:
    """The change of SR (percentage points) from the episodes ``base`` to the same episodes ``outcomes``
    (a paired cell's :attr:`~acemsl.evaluate.CellResult.outcomes`, "V"/"H" reached) with its 95 %
    interval (normal approximation of the mean per-episode difference; the pairing removes the
    targets' own spread); None where the two do not hold the same number of episodes."""
    if not outcomes or not base or len(outcomes) != len(base):
        return None
    a = np.array([c in "VH" for c in outcomes], float)
    b = np.array([c in "VH" for c in base], float)
    d = a - b
    half = 1.96 * float(d.std(ddof=1)) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
    return 100 * float(d.mean()), 100 * (float(d.mean()) - half), 100 * (float(d.mean()) + half)


def _change(r: dict) -> str:
    if r["delta_sr"] is None or r["set"] == "none":
        return "-"
    ci = r.get("delta_sr_ci")
    return f"{r['delta_sr']:+.1f}" if ci is None else f"{r['delta_sr']:+.1f} [{ci[0]:+.0f}, {ci[1]:+.0f}]"


def _pct(v, ci) -> str:
    return "-" if v is None else f"{v:.1f} [{ci[0]:.0f}, {ci[1]:.0f}]"


def markdown_robustness(rows: list[dict]) -> str:
    """One table per model: SR, plain-view SR, hidden SR (%, 95 % Wilson interval), change from ``none``."""
    lines = []
    for model in dict.fromkeys(r["model"] for r in rows):
        rs = [r for r in rows if r["model"] == model]
        r0 = rs[0]
        lines += [f"### {r0['name']}: {r0['drones']} drone(s), eps={r0['tdl']:g}, {r0['episodes']} episodes per set, seed {r0['seed']}",
                  "SR in % with 95 % Wilson interval; every set runs the same episodes (targets)"
                  + ("" if all(r["same_targets"] for r in rs) else " - NOT the same targets in every set")
                  + "; the change of SR with its 95 % interval over those paired episodes.", "",
                  "| set | held out | SR | change of SR | plain-view SR (episodes) | hidden SR (episodes) | perturbation |",
                  "|---|---|---|---|---|---|---|"]
        for r in rs:
            d = _change(r)
            lines.append(f"| {r['set']} | {'yes' if r['held_out'] else 'no'} | {_pct(r['sr'], r['sr_ci'])} | {d} | "
                         f"{_pct(r['visible_sr'], r['visible_sr_ci'])} ({r['visible_episodes']}) | "
                         f"{_pct(r['hidden_sr'], r['hidden_sr_ci'])} ({r['hidden_episodes']}) | {r['about']} |")
        lines.append("")
    return "\n".join(lines)


def write_robustness(rows: list[dict], out_dir, command: str | None = None) -> dict[str, Path]:
    return write_table(rows, out_dir, "robustness", markdown_robustness(rows), command)


def rewrite_robustness(out_dir) -> Path:
    """``OUT/robustness.md`` and ``.json`` written again from ``OUT/robustness.json`` (its rows, with what
    this version adds to them) in this version's format, with the command the file named first; nothing
    is evaluated again."""
    import json

    out = Path(out_dir)
    rows = _with_changes(json.loads((out / "robustness.json").read_text()))
    md = out / "robustness.md"
    first = md.read_text().splitlines()[0] if md.is_file() else ""
    command = first[1:-1] if first.startswith("`") and first.endswith("`") else None
    return write_robustness(rows, out, command)["md"]
