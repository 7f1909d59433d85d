"""Export a trained stage to ONNX into acemsl/models/ with a model card (JSON + Markdown).

Usage: .venv/bin/python scripts/ship_model.py RUN_DIR_OR_CHECKPOINT --drones N --name NAME
       [--recipe configs/recipes/NAME] [--episodes 100] [--tdl 0.3] [--seed 0]

Evaluates the exported ONNX file itself (stochastic actions, as deployed) in the default room and
writes the numbers and the commands that made the model into the card.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

from acemsl.demo import MODELS_DIR
from acemsl.evaluate import evaluate_grid
from acemsl.export import export_onnx, load_policy_net, resolve_model_path
from acemsl.train import checkpoint_steps, lineage, load_checkpoint


def _pct(x) -> str:
    return "-" if x is None else f"{x:.0f}"


def _phase_lines(phases: list[dict]) -> str:
    lines = []
    for i, p in enumerate(phases, 1):
        if p.get("missing"):
            lines.append(f"  {i}. weights from `{p['checkpoint']}` (file no longer present)")
            continue
        if p.get("onnx"):
            lines.append(f"  {i}. policy read back from the exported `{p.get('checkpoint') or p.get('recipe_step')}` (`--init-from`; the critic "
                         "started fresh)")
            continue
        if p.get("imitate"):
            lines.append(f"  {i}. behaviour cloning + DAgger from the scripted search teacher (an extension), "
                         f"{p['rounds']} rounds, {p['steps']} agent steps of data: `{p.get('command') or p.get('recipe_step')}`")
            continue
        if p.get("distill"):
            lines.append(f"  {i}. the CNN distilled to give, under the camera's and the room's randomisation, the features "
                         f"it gave the clean view (an extension; the rest of the policy unchanged), {p['pairs']} paired "
                         f"frames, {p['epochs']} epochs: `{p.get('command') or p.get('recipe_step')}`")
            continue
        cur = p["curriculum"]
        kind = f"`{cur['kind']}`" + (f" (window {cur['window']})" if cur["kind"] == "aec-sw" else "")
        bc = p.get("teacher_bc")
        extra = (f", with the search teacher's behaviour-cloning loss kept on (weight {bc['weight']:g}, "
                 f"{bc['schedule']}, teacher at {bc.get('speed', 0.6):g} m/s; an extension)") if bc else ""
        lines.append(f"  {i}. {p['stage']}, {p['drones']} drone(s), curriculum {kind}{extra}, {p['steps']} agent steps: "
                     f"`{p.get('command') or p.get('recipe_step')}`")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("--drones", type=int, required=True)
    ap.add_argument("--name", required=True)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--tdl", nargs="+", type=float, default=[0.3])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--recipe", default=None, help="the recipe folder that rebuilds the model (configs/recipes/NAME)")
    args = ap.parse_args()
    if args.recipe is not None and not (Path(args.recipe) / "run.sh").is_file():
        sys.exit(f"ship_model.py: error: --recipe {args.recipe}: expected a folder with a run.sh")
    src = resolve_model_path(args.model)
    ck = load_checkpoint(src)
    cfg = json.loads(ck["config"])
    steps = checkpoint_steps(ck)
    phases = lineage(src)  # before the export: it may replace the ONNX file (and card) this run started from
    onnx_path = export_onnx(load_policy_net(src), MODELS_DIR / f"{args.name}.onnx")
    cells = evaluate_grid(onnx_path, tdls=args.tdl, drones=(args.drones,), rooms=("5x5x3",), episodes=args.episodes,
                          seed=args.seed, quiet=True, t_max=int(cfg["env"]["t_max"]))
    stage = ck["stage"]
    train_cmd = phases[-1]["command"] + (f"  (stage {stage}, its CNN distilled; no agent steps)" if phases[-1].get("distill")
                                         else f"  (stage {stage}, checkpoint at {steps} agent steps)")
    total = sum(p.get("steps", 0) for p in phases)
    ev = [{k: getattr(c, k) for k in ("tdl", "drones", "room", "episodes", "sr", "sr_low", "sr_high",
                                      "ttr_steps_mean", "ttr_steps_std", "ttr_seconds_mean", "ttr_seconds_std", "mode",
                                      "crashes_per_episode", "visible_episodes", "visible_sr", "hidden_episodes", "hidden_sr")}
          for c in cells]
    card = {
        "file": onnx_path.name, "drones": args.drones, "method": cfg["method"], "stage": stage, "preset": cfg["preset"],
        "steps": steps, "seed": cfg["seed"], "image_size": cfg["env"]["sim"]["image_size"], "t_max": cfg["env"]["t_max"],
        **({"recipe": f"bash {Path(args.recipe).as_posix()}/run.sh"} if args.recipe else {}),
        "command": train_cmd, "phases": phases, "total_steps": total,
        "ship_command": " ".join([Path(sys.argv[0]).as_posix()] + sys.argv[1:]),
        "git": subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip(),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "eval": ev,
    }
    (MODELS_DIR / f"{args.name}.json").write_text(json.dumps(card, indent=2) + "\n")
    rows = "\n".join(f"| {e['tdl']:g} | {e['episodes']} | {e['sr']:.1f} [{e['sr_low']:.1f}, {e['sr_high']:.1f}] | "
                     + ("-" if e["ttr_steps_mean"] is None else f"{e['ttr_steps_mean']:.0f} +- {e['ttr_steps_std']:.0f} "
                        f"({e['ttr_seconds_mean']:.1f} s)") + " |" for e in ev)
    (MODELS_DIR / f"{args.name}.md").write_text(f"""# Model card: {args.name}

- File: `{onnx_path.name}` (ONNX, ML-Agents interface: obs_0 [B,3,{card['image_size']},{card['image_size']}], obs_1 [B,17], recurrent_in [B,1,256]; sampled actions).
- Trained for {args.drones} drone(s): method `{card['method']}`, stage `{stage}`, preset `{card['preset']}`, seed {card['seed']}, {steps} agent steps.
- Made by {len(phases)} training phase(s), {total} agent steps in all (each phase starts from the weights of the one before):
{_phase_lines(phases)}
- Shipped with `{card['ship_command']}` (git {card['git']}, {card['date']}).
- Episode limit during training and evaluation: {card['t_max']} decision steps (10 Hz).

Evaluation of this ONNX file in the 5x5x3 room, stochastic actions, seed {args.seed}:

| TDL epsilon | episodes | SR % [95 % Wilson] | TTR steps (s) |
|---|---|---|---|
{rows}

Target in plain view (set B) / hidden (set C), SR %: {"; ".join(f"eps {e['tdl']:g}: {_pct(e['visible_sr'])} / {_pct(e['hidden_sr'])}" for e in ev)}.

Limits: trained on CPU with the `cpu` preset (64x64 images, shared CNN encoder) for far fewer steps than the
paper's 12 million; see docs/shipped-models.md.
""")
    print(json.dumps(card, indent=2))


if __name__ == "__main__":
    main()
