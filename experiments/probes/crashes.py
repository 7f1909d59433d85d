"""What the drones crash into, and when: in the base room and in held-out rooms.

Usage: .venv/bin/python experiments/probes/crashes.py MODEL [MODEL ...] [--teacher [--teacher-margin M ...]] [--drones 2] [--tdl 0.7]
       [--episodes 10] [--layout-seed K ...] [--room 5x5x3] [--seed 0]

Flies every model (and, with ``--teacher``, the scripted search teacher) ``--episodes`` episodes in each
layout of ``--layout-seed`` (default: the held-out layouts of the generalisation table, 1001-1010), on the
table's episodes (``evaluate_cell(paired=True)``, the same seeds), and counts each episode's crashes by
what the drone hit (furniture, wall, floor, ceiling, teammate, target), split by plain-view and hidden
targets, with the share of episodes that lost a drone in their first 100 decisions (10 s), the
median decision and altitude of a crash, the share of crashes with the drone commanding a descent, and
where the contact was: below the drone (the contact point lower than it is far to the side) or ahead
of it (in front of the camera, within 45 degrees of its heading).
"""

from __future__ import annotations

import argparse
import collections
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from acemsl.evaluate import evaluate_cell, load_eval_policy, one_torch_thread  # noqa: E402
from acemsl.generalisation import HELD_OUT, TeacherPolicy  # noqa: E402
from acemsl.sim.model import CATEGORY_NAMES  # noqa: E402


def crash_counts(model, drones: int, tdl: float, episodes: int, layouts, room: str, seed: int,
                 teacher_margin: float = 0.02) -> dict:
    """Per kind of target ("plain", "hidden"): episodes, successes, crashes per episode by what was
    hit, the episodes with a crash in their first 100 decisions, and every crash's decision.
    ``model``: a file, "teacher" (its map keeps ``teacher_margin`` m beyond the drone's collision radius
    clear), or a function of no argument that returns a fresh policy."""
    out = {k: {"episodes": 0, "successes": 0, "hit": collections.Counter(), "early": 0, "steps": [], "z": [], "down": [],
               "below": [], "ahead": []} for k in ("plain", "hidden")}
    for i, layout in enumerate(layouts):
        policy = (TeacherPolicy(margin=teacher_margin) if model == "teacher" else model() if callable(model)
                  else load_eval_policy(model, seed=seed))
        record: list = []
        at_crash: list = []  # (its episode's hidden flag, altitude, last action's vz, contact below, contact ahead)

        def on_step(env, info):
            c = np.asarray(info["crashed"])
            if c.any():
                e, n = np.nonzero(c)
                p = np.asarray(env.world.drone_pos)[e, n]
                vz = np.asarray(env.last_action)[e, n, 2]
                hid = np.asarray(env.hidden)[e]
                d = np.asarray(info["contact_pos"])[e, n] - p
                side = np.hypot(d[:, 0], d[:, 1])
                yaw = np.asarray(env.world.drone_yaw)[e, n]
                fwd = np.cos(yaw) * d[:, 0] + np.sin(yaw) * d[:, 1]
                at_crash.extend(zip(hid.tolist(), p[:, 2].tolist(), vz.tolist(), (-d[:, 2] > side).tolist(),
                                    ((fwd > side / np.sqrt(2)) & (-d[:, 2] <= side)).tolist()))

        evaluate_cell(policy, tdl, drones, room, episodes, seed + i, 16, 1000, paired=True, record=record, on_step=on_step,
                      start=getattr(policy, "start", None), sim={"layout_seed": int(layout)})
        for hid, z, vz, below, ahead in at_crash:
            o = out["hidden" if hid else "plain"]
            o["z"].append(z)
            o["down"].append(vz < 0)
            o["below"].append(below)
            o["ahead"].append(ahead)
        for ep in record:
            o = out["hidden" if ep["hidden"] else "plain"]
            o["episodes"] += 1
            o["successes"] += int(ep["success"])
            o["hit"].update(ep["crash_with"])
            o["early"] += int(any(s <= 100 for s in ep["crash_steps"]))
            o["steps"] += ep["crash_steps"]
    return out


class Shield:
    """A policy whose actions ``cut(act, image)`` changes (the shields of depth_shield.py and map_shield.py);
    everything else is the policy's."""

    def __init__(self, policy):
        self.policy = policy
        for k in ("mode", "image_size", "vector_size", "name"):
            if hasattr(policy, k):
                setattr(self, k, getattr(policy, k))
        self.initial_memory = policy.initial_memory

    def cut(self, act: np.ndarray, image) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, image, vector, memory):
        act, memory = self.policy(image, vector, memory)
        return self.cut(np.array(act, dtype=np.float32, copy=True), image), memory


HEAD_LABELS = 4  # an encoder head's outputs before its depth grid: the target in view, its direction (left, up), its distance


def load_depth_head(path: str, image_size: int):
    """``(CNN, linear head, G)`` of the checkpoint of ``acemsl pretrain-encoder --depth-grid G --work-dir WORK``
    (``WORK/training.pt``), whose head's last G x G outputs are the frame's depth grid in units of
    ``acemsl.encoder.DEPTH_MAX``; exits with one line naming the file when it is not one."""
    import math
    import sys

    import torch

    from acemsl.nn import NatureCNN

    state = torch.load(path, weights_only=True)
    depth = state["head"]["weight"].shape[0] - HEAD_LABELS if isinstance(state, dict) and "enc" in state and "head" in state else 0
    g = math.isqrt(max(depth, 0))
    if depth < 1 or g * g != depth:
        sys.exit(f"{path}: expected an encoder checkpoint with a depth head (pretrain-encoder --depth-grid G --work-dir)")
    enc = NatureCNN(image_size)
    enc.load_state_dict(state["enc"])
    head = torch.nn.Linear(512, state["head"]["weight"].shape[0])
    head.load_state_dict(state["head"])
    return enc.eval(), head.eval(), g


def cut_where_blocked(act: np.ndarray, world, ahead: float, blocked) -> np.ndarray:
    """``act`` [B, 4] (normalised, body frame; B = environments x drones) with the velocity cut where,
    held for ``ahead`` s, it would put the drone at a point ``blocked(points [B, 3]) -> [B]`` refuses:
    the vertical part dropped, else the horizontal part, else all of it (the yaw rate is kept)."""
    pos = np.asarray(world.drone_pos).reshape(-1, 3)
    yaw = np.asarray(world.drone_yaw).reshape(-1)
    vmax = world.dynamics.params.v_max
    c, s = np.cos(yaw), np.sin(yaw)
    want = act.copy()
    for keep in (np.array([1.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.zeros(3)):
        a = act[:, :3]
        v = np.stack([c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1], a[:, 2]], -1) * vmax
        hit = blocked(pos + v * ahead) & (np.linalg.norm(v, axis=1) > 0)
        if not hit.any():
            break
        act[hit, :3] = want[hit, :3] * keep
    return act


def episode_options(ap: argparse.ArgumentParser) -> None:
    """The options of which episodes to fly, shared by the crash probes."""
    ap.add_argument("--drones", type=int, default=2)
    ap.add_argument("--tdl", type=float, default=0.7)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--layout-seed", type=int, nargs="+", default=list(HELD_OUT))
    ap.add_argument("--room", default="5x5x3")
    ap.add_argument("--seed", type=int, default=0)


def with_and_without(a: argparse.Namespace, shield, what: str, shielded_only: bool = False) -> None:
    """Fly ``a.model`` as trained and wrapped in ``shield(policy)`` on the same episodes; print both
    (``shielded_only``: the shielded rows only)."""
    print(f"{a.model}; layouts {a.layout_seed}, {a.episodes} episodes each, eps {a.tdl:g}, {a.drones} drones; {what}\n")
    print_header("policy")
    with one_torch_thread():
        runs = (("as trained", lambda: load_eval_policy(a.model, seed=a.seed)),
                (f"with the {what.split(':')[0]}", lambda: shield(load_eval_policy(a.model, seed=a.seed))))
        for name, make in runs[1:] if shielded_only else runs:
            print_rows(name, crash_counts(make, a.drones, a.tdl, a.episodes, a.layout_seed, a.room, a.seed))


def shield_main(doc: str, name: str, default: float, lo: float, hi: float, unit: str, make, what) -> None:
    """The command line of a shield probe: MODEL, the shield's one setting ``--NAME`` (checked to lie in
    ``[lo, hi]``, ``unit``), the episodes' options; flies MODEL with and without ``make(policy, value)``,
    the shield described by ``what(value)``."""
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("model")
    ap.add_argument(f"--{name}", type=float, default=default)
    episode_options(ap)
    a = ap.parse_args()
    v = getattr(a, name)
    if not lo <= v <= hi:
        ap.error(f"--{name} {v}: expected {unit} in [{lo:g}, {hi:g}]")
    with_and_without(a, lambda p: make(p, v), what(v))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("models", nargs="*")
    ap.add_argument("--teacher", action="store_true")
    ap.add_argument("--teacher-margin", type=float, nargs="+", default=[0.02],
                    help="m its map keeps clear beyond the collision radius (one row each)")
    episode_options(ap)
    a = ap.parse_args()
    models = list(a.models) + ([("teacher", m) for m in a.teacher_margin] if a.teacher else [])
    if not models:
        ap.error("give a model or --teacher")
    print(f"layouts {a.layout_seed}, {a.episodes} episodes each, eps {a.tdl:g}, {a.drones} drones; crashes per episode by what was hit\n")
    print_header("model")
    with one_torch_thread():
        for m in models:
            if isinstance(m, tuple):
                print_rows(f"teacher, margin {m[1]:g} m",
                           crash_counts("teacher", a.drones, a.tdl, a.episodes, a.layout_seed, a.room, a.seed, m[1]))
            else:
                print_rows(m, crash_counts(m, a.drones, a.tdl, a.episodes, a.layout_seed, a.room, a.seed))


def print_header(title: str) -> None:
    kinds = [c for c in CATEGORY_NAMES if c != "none"]
    print(f"| {title} | targets | episodes | SR | crashes | " + " | ".join(kinds) + " | a crash by decision 100 | median crash decision | median crash altitude (m) | crashes descending "
          "| contact below | contact ahead |")
    print("|---|---|---|---|---|" + "---|" * (len(kinds) + 6))


def print_rows(name: str, res: dict) -> None:
    kinds = [c for c in CATEGORY_NAMES if c != "none"]
    for kind, o in res.items():
        n = max(o["episodes"], 1)
        per = [o["hit"][c] / n for c in kinds]
        print(f"| {name} | {kind} | {o['episodes']} | {100 * o['successes'] / n:.1f} % | {sum(per):.2f} | "
              + " | ".join(f"{v:.2f}" for v in per) + f" | {100 * o['early'] / n:.0f} % | "
              + (f"{np.median(o['steps']):.0f}" if o["steps"] else "-") + " | "
              + (f"{np.median(o['z']):.2f} | {100 * np.mean(o['down']):.0f} % | {100 * np.mean(o['below']):.0f} % | "
                 f"{100 * np.mean(o['ahead']):.0f} %" if o["z"] else "- | - | - | -") + " |", flush=True)


if __name__ == "__main__":
    main()
