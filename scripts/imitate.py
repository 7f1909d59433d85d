"""Behaviour cloning + DAgger from the scripted search teacher (acemsl.imitate.clone).

Usage: .venv/bin/python scripts/imitate.py RUN --init-from MODEL [--method acemsl] [--preset cpu]
       [--seed 0] [--set key.path=value ...] [--rounds 4] [--round-steps 1024] [--epochs 4] [--tdl 0.6]

Clones into the method's last stage (``--stage`` another: ``--method ppo-aec --stage stage1`` for
one drone). Writes RUN/STAGE/final.pt (evaluate with ``acemsl eval RUN``, fine-tune with ``acemsl
train --init-from RUN/STAGE/final.pt``) and RUN/imitate/rounds.jsonl; run it again to resume.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from acemsl.imitate import CloneConfig, clone  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir")
    ap.add_argument("--init-from", required=True)
    ap.add_argument("--method", default="acemsl")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stage", default=None, help="the method's stage to clone into (default: its last)")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    d = CloneConfig()
    for name in ("rounds", "round_steps", "epochs", "seq_len", "batch_seqs", "lookahead"):
        ap.add_argument("--" + name.replace("_", "-"), type=int, default=getattr(d, name))
    for name in ("learning_rate", "tdl", "beta0", "beta_decay", "action_noise", "voxel", "margin",
                 "teacher_arrive", "student_arrive", "speed", "teammate_clearance"):
        ap.add_argument("--" + name.replace("_", "-"), type=float, default=getattr(d, name))
    a = ap.parse_args()
    cc = CloneConfig(**{k: getattr(a, k) for k in d.__dataclass_fields__ if hasattr(a, k)})
    clone(a.run_dir, a.init_from, a.method, a.preset, a.seed, a.overrides, cc, stage=a.stage)


if __name__ == "__main__":
    main()
