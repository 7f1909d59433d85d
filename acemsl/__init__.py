"""acemsl: visual drone swarms that search for a hidden target (ACEMSL reproduction on MuJoCo).

Layers (each imports only the ones above it): ``config`` -> ``sim`` (the physical world) ->
``env`` (the MDP) -> ``curriculum`` / ``nn`` / ``algo`` -> ``train`` / ``evaluate`` / ``export``
-> ``deploy`` -> ``cli``.
"""

__version__ = "0.1.0"


def make_env(config=None, seed=None, **overrides):
    """``acemsl.make_env(config) -> CTSVecEnv`` (see :mod:`acemsl.env.cts`)."""
    from acemsl.env.cts import make_env as _make_env

    return _make_env(config, seed=seed, **overrides)
