"""The collaborative target search (CTS) MDP, batched: E environments x N drones, arrays in and out.

Paper: "Problem Formulation" (observation space, action space, reward function, target
spawning eq. spawnpdf) for a swarm of N drones sharing one policy.

Observation of drone n (``obs["image"][e, n]``, ``obs["vector"][e, n]``):

* image: its forward RGB camera, uint8 ``[3, H, W]`` (black once the drone has crashed), through
  the camera's effects of ``SimConfig.randomise.camera`` (exposure, white balance, tone, noise,
  motion blur, codec, the deployment's resize: :mod:`acemsl.sim.camera_effects`; off by default)
  where any is on, for training and evaluation alike; with
  ``SimConfig.backend = "warp"`` the batch is a torch tensor on the simulator's device;
* vector (17 floats): position (3), quaternion w x y z (4), normalised forward direction (3),
  last action (4), relative position ``p_j - p_n`` of the nearest *active* teammate j (3; zeros
  when it has none). ``teammate_obs=False`` drops the last three (14 floats, the authors'
  single-drone layout); ``observation="visual"`` gives the image alone (TD-A3C baseline).

Actions ``[E, N, 4]`` in [-1, 1] (clipped) scale to body-frame (v_x, v_y, v_z, omega_z) with
v_max and the yaw-rate limit of the dynamics config.

Episode rules: a drone that collides with anything crashes, receives r_C and becomes inactive
until its environment resets; the episode ends when a drone's centre comes within
``reach_distance`` of the target's centre (success: +5 to every active drone), when all drones
have crashed, or after ``t_max`` decision steps (a time-out: ``truncated``, not ``terminated``).

Per-drone flags: ``terminated[e, n]`` marks the last step of drone n's trajectory when it ends in
a terminal state (its crash, or the team's success); ``truncated[e, n]`` marks the time-out of a
drone still flying. ``info["alive"][e, n]`` says which drones acted in this step: rewards and
flags of other drones are zero/False and must be ignored.

Coverage: the room is cut into cubes of ``RewardConfig.coverage.cell`` m (without the bonus 0.5 m,
``acemsl.config.COVERAGE_CELL``: 600 in the 5x5x3 room); the episode summary's ``coverage`` counts
the cubes the team's drones entered. With ``RewardConfig.coverage`` set (an extension, absent by
default and not in the paper) a drone that enters a cube its team has not visited in the episode
receives ``coverage.bonus``: an episodic novelty reward that pays for searching, shared by the team
so that teammates gain by splitting up. With ``RewardConfig.approach`` set (an extension too) each
drone also receives ``approach.weight`` times the metres it came nearer to the target's centre in
the step (potential-based shaping), or with ``approach.by="team"`` the metres the team's nearest
drone came nearer. With ``RewardConfig.separation`` set (an extension too) a drone whose nearest
teammate is nearer than ``separation.radius`` after the step loses
``separation.weight * (1 - distance / separation.radius)``.

Autoreset (``EnvConfig.autoreset``, default on) follows Gymnasium's *same-step* convention
(``AutoresetMode.SAME_STEP``): when an environment's episode ends, ``step`` returns the first
observation of its next episode; the last observation is in ``info["final_obs"]`` (a dict of
arrays over all environments, valid where ``info["_final_obs"]`` is True) and a summary of the
finished episode in ``info["episodes"]``; ``info["final_label"]`` holds :meth:`CTSVecEnv.target_label` of
those last states (privileged, for training only). Callbacks in ``episode_end_callbacks`` run with
(env_ids, successes) before the new episodes start, so a curriculum can set ``epsilon`` for
them (paper: the TDL is updated at the beginning of each episode).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from acemsl.config import COVERAGE_CELL, EnvConfig
from acemsl.env.reward import crash_penalty, existential_penalty, step_reward
from acemsl.env.spawn import draw_hidden
from acemsl.sim.dynamics import quat_to_rotmat
from acemsl.sim.model import CATEGORY_NAMES
from acemsl.env.observation import nearest_teammate, observation_vector
from acemsl.sim.sharded import make_world

__all__ = ["CTSVecEnv", "make_env", "TARGET_LABEL_SIZE"]

#: width of :meth:`CTSVecEnv.target_label` (unit direction 3, distance 1)
TARGET_LABEL_SIZE = 4


class CTSVecEnv:
    """Batched multi-agent CTS environment (see the module docstring for the conventions)."""

    def __init__(self, cfg: EnvConfig | None = None, seed: int | None = None):
        self.cfg = cfg = cfg or EnvConfig()
        sim = cfg.sim
        self.E, self.N = sim.n_envs, sim.n_drones
        ss = np.random.SeedSequence(seed)
        env_ss, world_ss = ss.spawn(2)
        self.rng = np.random.default_rng(env_ss)
        cam = sim.randomise.camera
        if cam.render_scale > 1:  # the deployment's pipeline: render larger, the camera effects resize
            from acemsl.config import SimConfig

            sim = SimConfig.model_validate({**sim.model_dump(), "image_size": sim.image_size * cam.render_scale})
        self.world = make_world(sim, seed=int(world_ss.generate_state(1)[0]))
        self.camera = None  # the camera's effects on the frames (SimConfig.randomise.camera), when any is on
        if cam.enabled:
            from acemsl.sim.camera_effects import CameraEffects

            self.camera = CameraEffects(cam, self.E, self.N, cfg.sim.image_size, rng=np.random.default_rng(ss.spawn(1)[0]))
        dyn = sim.velocity if sim.dynamics == "velocity" else sim.quadrotor
        self.action_scale = np.array([dyn.v_max, dyn.v_max, dyn.v_max, dyn.yaw_rate_max])
        self.size = sim.image_size
        self.vector_size = cfg.vector_size
        self.decision_dt = sim.decision_dt
        self._r_exist = existential_penalty(cfg.reward, cfg.t_max)
        E, N = self.E, self.N
        self.epsilon = np.full(E, cfg.epsilon, dtype=np.float64)
        self.last_action = np.zeros((E, N, 4), dtype=np.float32)
        self.steps = np.zeros(E, dtype=np.int64)
        self.returns = np.zeros((E, N))
        self.hidden = np.zeros(E, dtype=bool)
        self.episode_epsilon = np.zeros(E)
        self.crash_step = np.full((E, N), -1, dtype=np.int64)
        self.crash_category = np.zeros((E, N), dtype=np.int64)
        self.done = np.zeros(E, dtype=bool)  # finished and waiting for a reset (autoreset off)
        self.episode_end_callbacks: list[Callable[[np.ndarray, np.ndarray], None]] = []
        self._images = self._as_images(np.zeros((E, N, 3, self.size, self.size), dtype=np.uint8))
        # cubes of the room visited by each team in its episode (episode summaries' "coverage", and
        # the optional coverage bonus RewardConfig.coverage)
        room = np.asarray(self.world.room_size, dtype=np.float64)
        self._cell = float(cfg.reward.coverage.cell if cfg.reward.coverage is not None else COVERAGE_CELL)
        self._cell_lo = np.array([-room[0] / 2, -room[1] / 2, 0.0])
        self._cell_dims = np.maximum(np.ceil(room / self._cell - 1e-9).astype(np.int64), 1)
        self._visited = np.zeros((E, int(np.prod(self._cell_dims))), dtype=bool)
        self._target_dist = np.zeros((E, N))  # each drone's distance to the target's centre (m)
        self._started = False

    def _as_images(self, images: np.ndarray):
        """Images in the world's own form: numpy, or torch tensors on the device of a world whose
        renderer keeps them there (``WarpWorld.image_tensor``)."""
        to_device = getattr(self.world, "image_tensor", None)
        return images if to_device is None else to_device(images)

    # ------------------------------------------------------------------ spaces
    def single_observation_shapes(self) -> dict[str, tuple[int, ...]]:
        shapes = {"image": (3, self.size, self.size)}
        if self.vector_size:
            shapes["vector"] = (self.vector_size,)
        return shapes

    # ------------------------------------------------------------------ epsilon
    def set_epsilon(self, value, env_ids=None) -> None:
        """Task difficulty level for the *next* episodes of ``env_ids`` (all by default)."""
        v = np.asarray(value, dtype=np.float64)
        if np.any(np.isnan(v)) or np.any((v < 0) | (v > 1)):
            raise ValueError(f"epsilon must be in [0, 1], got {value}")
        if env_ids is None:
            self.epsilon[:] = v
        else:
            self.epsilon[np.asarray(env_ids, dtype=np.int64)] = v

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start new episodes everywhere; returns ``(obs, info)``. ``seed`` reseeds everything."""
        world_seed = None
        if seed is not None:
            root = np.random.SeedSequence(seed)
            env_ss, world_ss = root.spawn(2)
            self.rng = np.random.default_rng(env_ss)
            if self.camera is not None:
                self.camera.rng = np.random.default_rng(root.spawn(1)[0])
            world_seed = int(world_ss.generate_state(1)[0])
        if options and "epsilon" in options:
            self.set_epsilon(options["epsilon"])
        ids = np.arange(self.E)
        self._start(ids, seed=world_seed)
        self._images = self._frames(self.world.render(depth=False, segmentation=False, channels_first=True)["rgb"], ids)
        self._started = True
        return self._observe(), {"epsilon": self.epsilon.copy(), "hidden": self.hidden.copy()}

    def observation(self) -> dict[str, np.ndarray]:
        """The whole batch's current observation (what the last ``reset``/``step`` returned)."""
        return self._observe()

    def reset_envs(self, env_ids) -> dict[str, np.ndarray]:
        """Start new episodes in ``env_ids`` only; returns the whole batch's observation."""
        ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        if ids.size:
            self._start(ids)
            fresh = self.world.render(depth=False, segmentation=False, env_ids=ids, channels_first=True)["rgb"]
            self._images[ids] = self._frames(fresh[ids], ids)
        return self._observe()

    def place_target(self, env_ids, positions, yaw=None, edge=None, spot=None) -> dict[str, np.ndarray]:
        """Move the target of ``env_ids`` to ``positions [k, 3]`` (scripted scenes, probes of what a
        policy learned, paired evaluation), keeping its drawn yaw and edge unless given; it counts as
        in plain view (not hidden) unless ``spot [k]`` names the hidden spot (> 0) it lies on. Call it
        at the start of those episodes; returns the whole batch's observation. Raises ``ValueError``
        where the target would overlap furniture, walls, floor or ceiling."""
        ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        pos = np.asarray(positions, dtype=np.float64).reshape(len(ids), 3)
        spots = np.zeros(len(ids), np.int64) if spot is None else np.broadcast_to(np.asarray(spot, np.int64), ids.shape)
        w = self.world
        yaws = np.asarray(w.target_yaw)[ids] if yaw is None else np.broadcast_to(np.asarray(yaw, np.float64), ids.shape)
        edges = np.asarray(w.target_edge)[ids] if edge is None else np.broadcast_to(np.asarray(edge, np.float64), ids.shape)
        for e, p, y, a in zip(ids, pos, yaws, edges):
            if w.target_overlaps(p, float(y), float(a), int(e)):
                raise ValueError(f"positions: a target of edge {a:.3f} m at {np.round(p, 3).tolist()} overlaps the room or furniture")
        for e, p, y, a, k in zip(ids, pos, yaws, edges, spots):
            w.set_target(int(e), p, float(y), float(a), int(k))
        self.hidden[ids] = spots > 0
        self._target_dist[ids] = self._distances()[ids]
        fresh = w.render(depth=False, segmentation=False, env_ids=ids, channels_first=True)["rgb"]
        self._images[ids] = self._frames(fresh[ids], ids)
        return self._observe()

    def _cells(self, pos: np.ndarray) -> np.ndarray:
        """Flat index of the coverage cube of positions ``[..., 3]`` (clipped to the room)."""
        ijk = np.floor((pos - self._cell_lo) / self._cell).astype(np.int64)
        ijk = np.clip(ijk, 0, self._cell_dims - 1)
        d = self._cell_dims
        return (ijk[..., 0] * d[1] + ijk[..., 1]) * d[2] + ijk[..., 2]

    def _visit(self, alive: np.ndarray) -> np.ndarray:
        """Mark the cubes of the ``alive [E, N]`` drones as visited; True where a drone entered a cube
        its team had not visited in this episode (two drones entering the same new cube both count)."""
        cells = self._cells(np.asarray(self.world.drone_pos))
        rows = np.arange(self.E)[:, None].repeat(self.N, 1)
        new = alive & ~self._visited[rows, cells]
        self._visited[rows[alive], cells[alive]] = True
        return new

    def _start(self, ids: np.ndarray, seed: int | None = None) -> None:
        eps = self.epsilon[ids].copy()
        hidden = draw_hidden(self.rng, eps)
        self.world.reset(ids, hidden=hidden, seed=seed)
        if self.camera is not None:
            self.camera.draw(ids)
        self.hidden[ids] = hidden
        self.episode_epsilon[ids] = eps
        self.steps[ids] = 0
        self.returns[ids] = 0.0
        self.last_action[ids] = 0.0
        self.crash_step[ids] = -1
        self.crash_category[ids] = 0
        self.done[ids] = False
        self._visited[ids] = False
        start = np.zeros((self.E, self.N), dtype=bool)
        start[ids] = np.asarray(self.world.active)[ids]
        self._visit(start)
        self._target_dist[ids] = self._distances()[ids]

    def _distances(self) -> np.ndarray:
        """[E, N]: every drone's distance to its environment's target centre (m)."""
        w = self.world
        return np.linalg.norm(np.asarray(w.drone_pos) - np.asarray(w.target_pos)[:, None], axis=-1)

    def _frames(self, rgb, ids: np.ndarray, pose=None):
        """The rendered frames ``rgb [k, N, 3, R, R]`` of environments ``ids`` as the policy sees them:
        unchanged, or through the camera's effects (``SimConfig.randomise.camera``), with the motion
        blur of each drone's move from ``pose = (pos, quat)`` before the step to its pose now."""
        if self.camera is None:
            return rgb
        motion = None
        if pose is not None:
            from acemsl.sim.camera_effects import image_motion

            w = self.world
            motion = image_motion(pose[0][ids], pose[1][ids], np.asarray(w.drone_pos)[ids], np.asarray(w.drone_quat)[ids],
                                  self.decision_dt, self.camera.focal, self.camera.cfg.blur_depth)
        return self.camera.apply(rgb, ids, motion, np.asarray(self.world.active)[ids])

    # ------------------------------------------------------------------ privileged labels
    def target_label(self) -> np.ndarray:
        """``[E, N, TARGET_LABEL_SIZE]`` float32, where the target's centre is for every drone in its camera frame
        (x forward, y left, z up): the unit direction (3) and the distance / 5 m. Privileged: the
        simulator's state, for auxiliary training losses (``PPOConfig.aux_target``), never part of
        the observation. It describes the current state, i.e. the last observation returned."""
        w = self.world
        rel = np.asarray(w.target_pos)[:, None] - np.asarray(w.drone_pos)  # [E, N, 3] world frame
        # the camera's orientation is the drone's (yaw-only for the velocity model; the quadrotor's
        # camera is fixed to its body): rotate by the inverse quaternion, R^T v
        R = quat_to_rotmat(np.asarray(w.drone_quat))
        local = np.einsum("enji,enj->eni", R, rel)
        dist = np.linalg.norm(local, axis=-1, keepdims=True)
        out = np.concatenate([local / np.maximum(dist, 1e-6), dist / 5.0], -1).astype(np.float32)
        out[~np.asarray(w.active)] = 0.0
        return out

    # ------------------------------------------------------------------ observation
    def _vector(self) -> np.ndarray:
        w = self.world
        return observation_vector(w.drone_pos, w.drone_quat, self.last_action, w.active,
                                  teammate=self.cfg.teammate_obs, forward=w.camera_forward)

    _nearest_teammate = staticmethod(nearest_teammate)

    def _observe(self) -> dict[str, np.ndarray]:
        obs = {"image": self._images}
        if self.vector_size:
            obs["vector"] = self._vector()
        return obs

    # ------------------------------------------------------------------ step
    def _check_actions(self, actions) -> np.ndarray:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.E, self.N, 4):
            raise ValueError(f"actions must have shape (n_envs={self.E}, n_drones={self.N}, 4), got {a.shape}")
        nan = np.isnan(a).any(-1)
        if nan.any():
            e, n = (int(v) for v in np.argwhere(nan)[0])
            raise ValueError(f"actions[{e}, {n}] is NaN (environment {e}, drone {n}): {a[e, n].tolist()}")
        return np.clip(a, -1.0, 1.0)

    def step(self, actions):
        """Advance every environment one decision step; see the module docstring for the outputs."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        cfg, w = self.cfg, self.world
        a = self._check_actions(actions)
        running = ~self.done
        alive = np.asarray(w.active) & running[:, None]
        a = np.where(alive[..., None], a, 0.0)
        pose = (np.array(w.drone_pos), np.array(w.drone_quat)) if self.camera is not None and self.camera.needs_motion else None
        rep, out = w.step_render(a * self.action_scale, channels_first=True)
        self._images = self._frames(out["rgb"], np.arange(self.E), pose)
        self.steps[running] += 1
        active_now = np.asarray(w.active) & running[:, None]
        crashed = rep.collided & alive
        dist = self._distances()
        reached = active_now & (dist <= cfg.reach_distance)
        success = reached.any(1)
        prev_dist = self._target_dist
        self._target_dist = np.where(alive, dist, self._target_dist)
        gap = None
        if cfg.reward.separation is not None and self.N > 1:  # drones that flew this step, after it
            gap = np.linalg.norm(self._nearest_teammate(np.asarray(w.drone_pos), alive), axis=-1)
        new_cells = self._visit(active_now)
        r_c = None
        if crashed.any():
            r_c = crash_penalty(cfg.reward, rep.contact_pos, np.asarray(w.target_pos)[:, None],
                                np.asarray(w.start_pos), np.asarray(w.camera_forward))
            self.crash_step[crashed] = self.steps[:, None].repeat(self.N, 1)[crashed]
            self.crash_category[crashed] = rep.contact_category[crashed]
        reward = step_reward(cfg.reward, self._r_exist, alive, active_now, success, crashed, r_c,
                             dist=dist, prev_dist=prev_dist, gap=gap, new_cells=new_cells)
        all_crashed = running & ~active_now.any(1)
        timeout = running & (self.steps >= cfg.t_max) & ~success & ~all_crashed
        terminated = crashed | (active_now & success[:, None])
        truncated = active_now & timeout[:, None]
        done = running & (success | all_crashed | timeout)
        self.returns += reward
        self.last_action = np.where(alive[..., None], a, self.last_action).astype(np.float32)
        obs = self._observe()
        info: dict = {
            "alive": alive,
            "reached": reached,
            "crashed": crashed,
            "contact_pos": rep.contact_pos,
            "contact_category": rep.contact_category,
            "episode_done": done,
            "episodes": [],
        }
        if done.any():
            ids = np.flatnonzero(done)
            info["episodes"] = [self._summary(int(e), reached[e], "success" if success[e] else ("all_crashed" if all_crashed[e] else "timeout")) for e in ids]
            info["final_obs"] = {k: v.clone() if hasattr(v, "clone") else v.copy() for k, v in obs.items()}
            info["_final_obs"] = done.copy()
            info["final_label"] = self.target_label()  # privileged, for an asymmetric critic's final values
            self.done[ids] = True
            for cb in self.episode_end_callbacks:
                cb(ids, success[ids])
            if cfg.autoreset:
                obs = self.reset_envs(ids)
        return obs, reward.astype(np.float32), terminated, truncated, info

    def _summary(self, e: int, reached: np.ndarray, end: str) -> dict:
        steps = int(self.steps[e])
        success = end == "success"
        crashed = np.flatnonzero(self.crash_step[e] >= 0)
        return {
            "env": e,
            "success": success,
            "end": end,
            "length": steps,
            "ttr_steps": steps if success else None,
            "ttr_seconds": steps * self.decision_dt if success else None,
            "reached_by": np.flatnonzero(reached).tolist(),
            "crashes": int(len(crashed)),
            "crashed_drones": crashed.tolist(),
            "crash_with": [CATEGORY_NAMES[int(c)] for c in self.crash_category[e, crashed]],
            "crash_steps": self.crash_step[e, crashed].tolist(),  # the decision step of each of those crashes
            "epsilon": float(self.episode_epsilon[e]),
            "hidden": bool(self.hidden[e]),
            "spot": int(np.asarray(self.world.target_spot)[e]),
            "layout_seed": int(self.world.layout_seeds[e]),  # the episode's room (SimConfig.layout_pool)
            "start_near": bool(np.asarray(self.world.start_near)[e]),
            "start_low": bool(np.asarray(self.world.start_low)[e]),
            "coverage": int(self._visited[e].sum()),
            "returns": self.returns[e].tolist(),
        }

    # ------------------------------------------------------------------ snapshots
    _STATE = ("epsilon", "last_action", "steps", "returns", "hidden", "episode_epsilon", "crash_step",
              "crash_category", "done", "_images", "_visited", "_target_dist")

    def get_state(self) -> dict:
        """The environment's full state (world included) for an exact resume."""
        st = {k: _host(getattr(self, k)) for k in self._STATE}
        st.update(rng=self.rng.bit_generator.state, world=self.world.get_state(), started=self._started)
        if self.camera is not None:
            st["camera"] = self.camera.get_state()
        return st

    def set_state(self, state: dict) -> dict[str, np.ndarray]:
        """Restore :meth:`get_state`; returns the current observation."""
        for k in self._STATE:
            if k in ("_visited", "_target_dist") and k not in state:  # checkpoints written before these
                continue
            setattr(self, k, np.array(state[k]))
        self._images = self._as_images(self._images)
        self.rng.bit_generator.state = state["rng"]
        self.world.set_state(state["world"])
        if "_visited" not in state:
            self._visited[:] = False
        if "_target_dist" not in state:
            self._target_dist = self._distances()
        self._started = bool(state["started"])
        if self.camera is not None and "camera" in state:
            self.camera.set_state(state["camera"])
        return self._observe()

    def close(self) -> None:
        self.world.close()


def _host(v) -> np.ndarray:
    """A numpy copy of an array or of a (device) torch tensor."""
    return v.detach().cpu().numpy().copy() if hasattr(v, "detach") else np.array(v)


def make_env(config: EnvConfig | dict | None = None, seed: int | None = None, **overrides) -> CTSVecEnv:
    """Build the batched CTS environment from an :class:`EnvConfig` (or a mapping, validated)."""
    from acemsl.config import validate

    if config is None or isinstance(config, dict):
        config = validate(EnvConfig, config or {}, **overrides)
    elif overrides:
        config = validate(EnvConfig, config.model_dump(), **overrides)
    return CTSVecEnv(config, seed=seed)
