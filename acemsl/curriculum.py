"""Adaptive task-difficulty (TDL, the spawning threshold epsilon) schedules, batched over environments.

Paper: "Adaptive Embedded Curriculum (AEC)": Algorithm 1 (``alg::target``, cumulative success
rate, :class:`AEC`) and Algorithm 2 (``alg::AEC-SW``, moving success rate over a sliding window
of ``wl`` episodes, :class:`AECSlidingWindow`); :class:`FixedCurriculum` keeps epsilon_0.

The paper's pseudo-code writes ``eps <- max(eps + delta, eps_max)`` and ``eps <- min(eps - delta,
eps_min)``, which would jump straight to the bounds and leave them; the text says the TDL is
"clipped within [eps_min, eps_max]", so we implement ``eps <- min(eps + delta, eps_max)`` when
SR > sr_h and ``eps <- max(eps - delta, eps_min)`` when SR < sr_l.

Every environment has its own state by default (the paper's curves average 18 such
environments). With ``shared=True`` one state serves all environments: counts are pooled and one
epsilon is handed to every episode that begins. Episodes of different environments then overlap;
the rule sees *finished* episodes only: AEC uses SR = successes / finished episodes, AEC-SW
averages the window over the slots not held by a running episode (never-filled slots still count
as zeros, as in the pseudo-code). Each episode remembers the window slot it was given, so its
outcome is written there; if the slot was handed to a newer episode meanwhile (more than ``wl``
episodes begun since), that outcome is dropped from the window. For one environment (and so in
the default per-environment mode) these rules are exactly Algorithms 1 and 2, because the
previous episode has always finished when the next begins. An episode begun again without an
``end`` (e.g. abandoned by ``env.reset()``) is counted as a failure, as in the pseudo-code.
"""

from __future__ import annotations

import numpy as np

from acemsl.config import CurriculumConfig

__all__ = ["Curriculum", "FixedCurriculum", "AEC", "AECSlidingWindow", "make_curriculum"]


class Curriculum:
    """TDL state for ``n_envs`` environments; subclasses define how SR is computed.

    Protocol: ``begin(ids)`` when episodes begin (returns their epsilons), ``end(ids, successes)``
    when they end. ``epsilon[e]`` is the TDL of environment e's current episode.
    """

    kind = "base"

    def __init__(self, n_envs: int, *, epsilon0: float = 0.1, delta: float = 0.1, epsilon_min: float = 0.1,
                 epsilon_max: float = 0.9, sr_high: float = 0.85, sr_low: float = 0.40, shared: bool = False):
        if int(n_envs) < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        if not (epsilon_min <= epsilon_max and sr_low <= sr_high and delta > 0):
            raise ValueError("need epsilon_min <= epsilon_max, sr_low <= sr_high and delta > 0")
        self.E, self.shared = int(n_envs), bool(shared)
        self.epsilon0, self.delta = float(epsilon0), float(delta)
        self.epsilon_min, self.epsilon_max = float(epsilon_min), float(epsilon_max)
        self.sr_high, self.sr_low = float(sr_high), float(sr_low)
        U = 1 if self.shared else self.E  # number of independent states
        self.epsilon = np.full(self.E, self.epsilon0)  # [E] TDL of each environment's current episode
        self.state_epsilon = np.full(U, self.epsilon0)  # [U] the algorithm's epsilon
        self.sr = np.zeros(U)  # [U] SR / movingSR as computed at the latest begin
        self.episode_count = np.zeros(U, dtype=np.int64)  # episodes begun (pseudo-code's episodeCount)
        self.success_count = np.zeros(U, dtype=np.int64)
        self.finished_count = np.zeros(U, dtype=np.int64)  # episodes ended (or abandoned)
        self.running = np.zeros(self.E, dtype=bool)

    # ------------------------------------------------------------------ protocol
    def begin(self, env_ids) -> np.ndarray:
        """Apply "on each episode begin" to ``env_ids`` (in order) and return their epsilons."""
        ids = self._ids(env_ids)
        if self.shared or np.unique(ids).size != ids.size:
            for i in range(ids.size):  # one state (or repeated ids): strictly one episode at a time
                self._begin(ids[i:i + 1])
        elif ids.size:
            self._begin(ids)
        return self.epsilon[ids].copy()

    def end(self, env_ids, successes) -> None:
        """Outcomes of the episodes that just ended (True = target reached; anything else fails)."""
        ids = self._ids(env_ids)
        s = np.atleast_1d(np.asarray(successes)).astype(bool).reshape(-1)
        if s.size != ids.size:
            raise ValueError(f"successes has {s.size} entries for {ids.size} env_ids")
        if np.unique(ids).size != ids.size:
            raise ValueError(f"an environment cannot end two episodes at once: {ids.tolist()}")
        if not self.running[ids].all():
            raise RuntimeError(f"no running episode in environments {ids[~self.running[ids]].tolist()} (call begin first)")
        self._finish(ids, s)

    def success_rate(self) -> np.ndarray:
        """[E] the SR each environment's rule currently sees (the value computed at its latest begin)."""
        return self.sr[self._unit(np.arange(self.E))].copy()

    def attach(self, env):
        """Drive ``env`` (``E``, ``set_epsilon``, ``episode_end_callbacks``): begin its first episodes
        now (call before ``env.reset()``) and every later one from its episode-end callback.
        Returns the registered callback."""
        if int(env.E) != self.E:
            raise ValueError(f"curriculum has {self.E} environments, env has {env.E}")
        ids = np.arange(self.E)
        env.set_epsilon(self.begin(ids), ids)

        def on_episode_end(env_ids, successes):
            env_ids = np.asarray(env_ids, dtype=np.int64)
            self.end(env_ids, successes)
            env.set_epsilon(self.begin(env_ids), env_ids)

        env.episode_end_callbacks.append(on_episode_end)
        return on_episode_end

    # ------------------------------------------------------------------ checkpoints
    _STATE = ("epsilon", "state_epsilon", "sr", "episode_count", "success_count", "finished_count", "running")

    def state_dict(self) -> dict:
        """Plain Python values only (nested lists, ints, floats, bools, str), so a checkpoint holding
        it loads with ``torch.load(..., weights_only=True)``, which refuses numpy arrays."""
        d = {"kind": self.kind, "n_envs": self.E, "shared": self.shared}
        d.update({k: getattr(self, k).tolist() for k in self._STATE})
        return d

    def load_state_dict(self, d: dict) -> None:
        """Restore a :meth:`state_dict` exactly (hyper-parameters stay those given to the constructor)."""
        for k, mine in (("kind", self.kind), ("n_envs", self.E), ("shared", self.shared)):
            if d.get(k) != mine:
                raise ValueError(f"state_dict has {k}={d.get(k)!r}, this curriculum has {mine!r}")
        new = {k: np.array(d[k], dtype=getattr(self, k).dtype) for k in self._STATE}  # copies
        for k, v in new.items():
            if v.shape != getattr(self, k).shape:
                raise ValueError(f"state_dict[{k!r}] has shape {v.shape}, expected {getattr(self, k).shape}")
        for k, v in new.items():
            setattr(self, k, v)

    # ------------------------------------------------------------------ internals
    def _ids(self, env_ids) -> np.ndarray:
        a = np.atleast_1d(np.asarray(env_ids))
        if a.size == 0:
            return np.zeros(0, dtype=np.int64)
        if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer):
            raise TypeError(f"env_ids must be a 1-D sequence of integers, got {env_ids!r}")
        if a.min() < 0 or a.max() >= self.E:
            raise IndexError(f"env_ids must be in [0, {self.E - 1}] (range(0, {self.E})), got {a.tolist()}")
        return a.astype(np.int64)

    def _unit(self, ids: np.ndarray) -> np.ndarray:
        return np.zeros_like(ids) if self.shared else ids

    def _begin(self, ids: np.ndarray) -> None:  # ids map to distinct states
        abandoned = ids[self.running[ids]]
        if abandoned.size:
            self._finish(abandoned, np.zeros(abandoned.size, dtype=bool))
        u = self._unit(ids)
        self._update_sr(u, self.finished_count[u] != 0)  # "if episodeCount != 0"
        self._open(ids, u)
        self.episode_count[u] += 1
        self._adapt(u)
        self.running[ids] = True
        self.epsilon[ids] = self.state_epsilon[u]

    def _finish(self, ids: np.ndarray, s: np.ndarray) -> None:
        u = self._unit(ids)
        np.add.at(self.success_count, u, s.astype(np.int64))
        np.add.at(self.finished_count, u, 1)
        self.running[ids] = False
        self._close(ids, u, s)

    def _adapt(self, u: np.ndarray) -> None:
        """The two ifs, clipped into [epsilon_min, epsilon_max] (see the module docstring)."""
        eps, sr = self.state_epsilon[u], self.sr[u]
        eps = np.where(sr > self.sr_high, np.minimum(eps + self.delta, self.epsilon_max), eps)
        eps = np.where(sr < self.sr_low, np.maximum(eps - self.delta, self.epsilon_min), eps)
        self.state_epsilon[u] = eps

    def _update_sr(self, u: np.ndarray, seen: np.ndarray) -> None:  # cumulative SR over finished episodes
        self.sr[u] = np.where(seen, self.success_count[u] / np.maximum(self.finished_count[u], 1), self.sr[u])

    def _open(self, ids, u) -> None:
        pass

    def _close(self, ids, u, s) -> None:
        pass


class FixedCurriculum(Curriculum):
    """epsilon stays epsilon0; ``success_rate`` still reports the cumulative SR for logging."""

    kind = "fixed"

    def _adapt(self, u: np.ndarray) -> None:
        pass


class AEC(Curriculum):
    """Algorithm 1: cumulative SR = successCount / episodeCount, updated at each begin.

    Order at begin (as in the pseudo-code): SR from the episodes so far, episodeCount += 1, then
    the two ifs; successCount += 1 when an episode ends in success. Worked example, defaults
    (eps0 = 0.1, delta = 0.1, sr_h = 0.85, sr_l = 0.40), outcomes S, F, F:
    begin 1: count 0, SR stays 0.0 < 0.4 -> eps = max(0.0, 0.1) = 0.1; ends S (successCount 1).
    begin 2: SR = 1/1 = 1.0 > 0.85 -> eps = 0.2; ends F.
    begin 3: SR = 1/2 = 0.5 -> eps stays 0.2; ends F.
    begin 4: SR = 1/3 < 0.4 -> eps = 0.1.
    """

    kind = "aec"


class AECSlidingWindow(Curriculum):
    """Algorithm 2: movingSR = mean of a window of ``wl`` slots (all slots, never-filled zeros
    included). At begin: movingSR = mean(window) if episodeCount != 0, index = episodeCount mod wl,
    window[index] = 0, episodeCount += 1, the two ifs; at a successful end window[index] = 1.
    Example wl = 2, outcomes S, S: begin 1 -> eps 0.1 (slot 0); begin 2: mean [1, 0] = 0.5 ->
    eps 0.1 (slot 1); begin 3: mean [1, 1] = 1.0 -> eps 0.2 (slot 0 reset to 0)."""

    kind = "aec-sw"
    _STATE = Curriculum._STATE + ("window", "slot", "owner")

    def __init__(self, n_envs: int, window: int = 1000, **kw):
        super().__init__(n_envs, **kw)
        if int(window) < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.wl = int(window)
        self.window = np.zeros((self.state_epsilon.size, self.wl))  # [U, wl] 1 = success
        self.owner = np.full((self.state_epsilon.size, self.wl), -1, dtype=np.int64)  # running env holding a slot
        self.slot = np.full(self.E, -1, dtype=np.int64)  # [E] slot of each running episode (-1: none)

    def state_dict(self) -> dict:
        return {**super().state_dict(), "window_length": self.wl}

    def load_state_dict(self, d: dict) -> None:
        if d.get("window_length") != self.wl:
            raise ValueError(f"state_dict window_length={d.get('window_length')!r} does not match {self.wl}")
        super().load_state_dict(d)

    def _update_sr(self, u: np.ndarray, seen: np.ndarray) -> None:
        free = self.owner[u] < 0  # slots not held by running episodes (all of them with one env)
        n_free = free.sum(axis=1)
        msr = (self.window[u] * free).sum(axis=1) / np.maximum(n_free, 1)
        self.sr[u] = np.where(seen & (n_free > 0), msr, self.sr[u])

    def _open(self, ids, u) -> None:
        k = self.episode_count[u] % self.wl
        prev = self.owner[u, k]
        self.slot[prev[prev >= 0]] = -1  # an older, still running episode loses its slot
        self.window[u, k] = 0.0
        self.owner[u, k] = ids
        self.slot[ids] = k

    def _close(self, ids, u, s) -> None:
        k = self.slot[ids]
        has = k >= 0
        self.window[u[has], k[has]] = s[has].astype(np.float64)
        self.owner[u[has], k[has]] = -1
        self.slot[ids] = -1


def make_curriculum(cfg: CurriculumConfig | None, n_envs: int) -> Curriculum:
    """The curriculum ``cfg.kind`` names (``aec``, ``aec-sw`` or ``fixed``) for ``n_envs`` environments."""
    cfg = cfg if cfg is not None else CurriculumConfig()
    kw = dict(epsilon0=cfg.epsilon0, delta=cfg.delta, epsilon_min=cfg.epsilon_min, epsilon_max=cfg.epsilon_max,
              sr_high=cfg.sr_high, sr_low=cfg.sr_low, shared=cfg.shared)
    if cfg.kind == "aec-sw":
        return AECSlidingWindow(n_envs, window=cfg.window, **kw)
    classes = {"aec": AEC, "fixed": FixedCurriculum}
    if cfg.kind not in classes:
        raise ValueError(f"unknown curriculum kind {cfg.kind!r} (expected aec, aec-sw or fixed)")
    return classes[cfg.kind](n_envs, **kw)
