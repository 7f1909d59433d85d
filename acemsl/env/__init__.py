"""The MDP on top of the world: the batched CTS environment and views for other libraries.

``gymnasium.make("acemsl/CTS-v0", config={...})`` builds the single-drone Gymnasium view.
"""

import gymnasium

from acemsl.env.cts import CTSVecEnv, make_env

if "acemsl/CTS-v0" not in gymnasium.registry:
    gymnasium.register("acemsl/CTS-v0", entry_point="acemsl.env.adapters:CTSGymEnv")

__all__ = ["CTSVecEnv", "make_env"]
