"""Scripts of the reproduction that hold logic of their own (loaded from scripts/ by path)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

import acemsl

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_straight_line_oracle_reaches_the_targets_in_plain_view():
    oracle = _load("oracle_approach")
    env = acemsl.make_env({"sim": {"n_envs": 4, "n_drones": 1, "image_size": 16}, "t_max": 120, "epsilon": 0.0,
                           "autoreset": False}, seed=3)
    env.reset(seed=3)
    a = oracle.straight_at_target(env.world, 0.5)
    assert a.shape == (4, 1, 4) and np.all(np.abs(a) <= 1.0)
    np.testing.assert_allclose(np.linalg.norm(a[..., :3], axis=-1), 0.5)  # 0.5 m/s at v_max = 1 m/s
    ends = {}
    for _ in range(120):
        *_, info = env.step(oracle.straight_at_target(env.world, 0.5))
        ends.update({ep["env"]: ep for ep in info["episodes"]})
        if len(ends) == 4:
            break
    # B lies in open space ahead of the start: a straight line gets there, in about 2.4 m / 0.5 m/s
    assert [ends[e]["end"] for e in range(4)] == ["success"] * 4
    assert all(20 <= ends[e]["ttr_steps"] <= 80 for e in range(4))
