"""acemsl: visual drone swarms that search for a hidden target (ACEMSL reproduction on MuJoCo).

Layers (each imports only the ones above it): ``config`` -> ``sim`` (the physical world) ->
``env`` (the MDP) -> ``curriculum`` / ``nn`` / ``algo`` -> ``train`` / ``evaluate`` / ``export``
-> ``deploy`` -> ``cli``.
"""

__version__ = "0.1.0"
