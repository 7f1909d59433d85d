"""Learners: PPO (:mod:`acemsl.algo.ppo`, ML-Agents 0.27 semantics) and SAC (:mod:`acemsl.algo.sac`).

Both have one interface, :class:`Learner`, which the trainer (:mod:`acemsl.trainer`) drives: start
on an environment's first observation, collect blocks of experience, update, and save and restore
their whole state for an exact resume. A learner that also takes blocks collected elsewhere (Ray's
rollout workers, :mod:`acemsl.distributed`) is a :class:`DistributedLearner`: PPO is one; SAC keeps
its own replay of what it collects, and its stages refuse ``--ray`` on load.
"""

from __future__ import annotations

from typing import Any, Protocol

__all__ = ["Learner", "DistributedLearner"]


class Learner(Protocol):
    """What the trainer needs of a learner (``PPO`` and ``SAC`` both are one)."""

    net: Any  # the network being trained (exported and checkpointed)
    steps: int  # agent steps collected so far
    updates: int
    obs: Any  # the environment's current observation
    mem: tuple  # the recurrent state of every agent (empty tensors for a feed-forward learner)

    def start(self, env, obs) -> None:
        """Begin collecting on ``env`` from its observation ``obs``."""

    def collect(self, env, T: int | None = None) -> Any:
        """Run ``T`` decision steps in every environment; returns a block with ``.steps`` and ``.episodes``."""

    def update(self, blocks: list) -> dict[str, float]:
        """Learn from ``blocks``; returns the statistics the metrics row reports."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, d: dict) -> None: ...


class DistributedLearner(Learner, Protocol):
    """A learner that also learns from blocks collected by other processes (``--ray``)."""

    def absorb(self, block) -> None:
        """Count a block collected elsewhere (Ray workers) and update running statistics."""
