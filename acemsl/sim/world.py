"""The batched world: E furnished rooms with N drones and a target each. No RL words here.

``World`` owns, per environment, a copy of the MuJoCo model (they differ only in the target's
size, in which layout of a pool they show, and in the appearance of ``SimConfig.randomise.appearance``,
``appearance.py``) and its ``MjData``; the drones' dynamics for all ``E x N`` drones at once
(``dynamics.py``); the domain randomisation (``randomize.py``); and one batched renderer.

Per physics step the dynamics advance in numpy, drone poses are written into ``qpos``, and
MuJoCo's kinematics and collision detection report which drones touch furniture, walls, floor,
ceiling, another drone or the target, and where. A drone that collides is deactivated (parked
far outside the room, so it disappears from every camera and collides with nothing) until its
environment is reset.

Broad phase: most of the time every drone is in free space, and calling MuJoCo per environment
and substep costs more than the dynamics of all drones together. So at the start of each decision
step one vectorised test over all ``E x N`` drones bounds how far each can travel in the step
(``Dynamics.travel_bound``) and looks it up in a voxel grid of the room that marks where a drone
could come that close to a wall or furniture; the target (by its bounding sphere) and teammates
are tested directly. Only environments where some drone might touch something run
``mj_kinematics`` and ``mj_collision`` at every substep of that step (MuJoCo still decides every
contact, so the reports are exactly those of checking everything: tested); the others get their
kinematics once, at the end of the step, for the cameras. ``SimConfig.collision_broadphase =
False`` checks every environment at every substep.

Layout pools (``SimConfig.layout_pool``, an extension): every layout seed of the pool's range is
built into the one model (``build_model``), and each reset draws, per environment and uniformly,
the layout its episode takes place in (``World.env_layout``, drawn before anything else of the
episode). The environment's model copy then collides with and shows that layout only, its
targets, hiding spots, start area and broad-phase grid are that layout's (:meth:`World.layout_of`).
Without a pool nothing is drawn: the random stream is the one of a fixed room.
"""

from __future__ import annotations

import copy
import hashlib
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from acemsl.config import SimConfig
from acemsl.sim.appearance import make_appearance, texture_images
from acemsl.sim.dynamics import make_dynamics, quat_to_rotmat
from acemsl.sim.model import CATEGORY_NAMES, HIDDEN_GROUP, build_model
from acemsl.sim.randomize import DomainRandomizer, uniform_in_ball
from acemsl.sim.scene import Layout, make_layout

__all__ = ["World", "StepReport", "CATEGORY_NAMES", "draw_target", "pool_layouts", "pool_seeds"]

_PARK_Z = -100.0
BROAD_MARGIN = 0.02  # m: a drone closer than its radius + this to any collision geom gets MuJoCo's check
BROAD_VOXEL = 0.05  # m: cell of the broad phase's grid of the room
_NEAR_GRIDS: dict = {}  # (room size, reach, digest of the static geoms) -> (grid, lower corner), per process


def draw_target(layout: Layout, rng: np.random.Generator, hidden: bool, edge: float, yaw: float, overlaps,
                max_tries: int = 1000) -> tuple[np.ndarray, int]:
    """A target centre uniform in the sphere set B(ct, rd), or (``hidden``) on a uniform spot of the
    hidden set C, redrawn until ``overlaps(pos, yaw, edge)`` is False (the world's own draw, and the
    paired evaluation's, which gives it a generator of its own). Returns (position, spot number: 0
    for B, k for spot k of C). Raises RuntimeError if nothing fits."""
    if hidden and not layout.hidden:
        raise RuntimeError(f"layout {layout.name} has no hidden locations")
    for _ in range(max_tries):
        if hidden:
            spot = layout.hidden[int(rng.integers(len(layout.hidden)))]
            x, y, z = spot.position
            p, number = np.array([x, y, z + edge / 2 + 0.005]), spot.number
        else:
            p, number = np.asarray(layout.sphere_center) + uniform_in_ball(rng, (), layout.sphere_radius), 0
        if not overlaps(p, yaw, edge):
            return p, number
    raise RuntimeError(f"no valid target position after {max_tries} draws (hidden={hidden}, edge={edge:.3f})")


def pool_seeds(cfg: SimConfig) -> list[int]:
    """The layout seeds of ``cfg``: ``layout_seed``, or every seed of ``layout_pool``'s range."""
    return [cfg.layout_seed] if cfg.layout_pool is None else list(range(cfg.layout_pool[0], cfg.layout_pool[1] + 1))


def pool_layouts(cfg: SimConfig) -> list[Layout]:
    """The layouts of ``cfg``'s seeds (:func:`pool_seeds`)."""
    return [make_layout(cfg.room, k, cfg.sphere_radius) for k in pool_seeds(cfg)]


def _static_collision_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the geoms that collide and do not move (those of the world body)."""
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    return np.flatnonzero((model.geom_bodyid == 0) & collides)


def _near_grid(model: mujoco.MjModel, size, reach: float, voxel: float = BROAD_VOXEL,
               geoms=None) -> tuple[np.ndarray, np.ndarray]:
    """Voxel grid (cubes of ``voxel`` m) over the room's interior: True where some point of the voxel
    may be closer than ``reach`` to a static collision geom (boxes exactly, other shapes by their
    bounding sphere; the voxel's half diagonal is added, so a drone anywhere in an unmarked voxel is
    farther than ``reach`` from everything static). ``geoms``: those static geoms (default: every
    static geom that collides in ``model``)."""
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    lo = np.array([-size[0] / 2, -size[1] / 2, 0.0])
    shape = np.ceil(np.asarray(size, float) / voxel).astype(int)
    grid = np.zeros(shape, dtype=bool)
    thr = reach + voxel * math.sqrt(3.0) / 2
    for g in _static_collision_geoms(model) if geoms is None else geoms:
        c, rot = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
        box = model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        half = model.geom_size[g] if box else np.zeros(3)
        pad = thr + (0.0 if box else model.geom_rbound[g])
        ext = np.abs(rot) @ half + pad  # world AABB half extents, inflated
        i0 = np.clip(np.floor((c - ext - lo) / voxel).astype(int), 0, shape)
        i1 = np.clip(np.ceil((c + ext - lo) / voxel).astype(int), 0, shape)
        if np.any(i1 <= i0):
            continue
        axes = [lo[k] + (np.arange(i0[k], i1[k]) + 0.5) * voxel for k in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1)  # voxel centres
        local = (pts - c) @ rot  # world -> geom frame
        gap = np.maximum(np.abs(local) - half, 0.0)
        grid[i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]] |= (gap * gap).sum(-1) < pad * pad
    return grid, lo


@dataclass
class StepReport:
    """What happened during one decision step (``decision_period`` physics steps)."""

    collided: np.ndarray  # [E, N] bool: drone crashed during this step
    contact_pos: np.ndarray  # [E, N, 3] first contact point (nan where no crash)
    contact_category: np.ndarray  # [E, N] int index into CATEGORY_NAMES (0 where no crash)
    contact_geom: np.ndarray  # [E, N] geom id of the other object (-1 where no crash)
    substep: np.ndarray  # [E, N] physics substep of the crash (-1 where no crash)


class World:
    """``E`` environments x ``N`` drones. All arrays are batched ``[E, N, ...]``.

    >>> w = World(SimConfig(n_envs=2, n_drones=2, image_size=64), seed=0)
    >>> w.reset()
    >>> report = w.step(np.zeros((2, 2, 4)))
    >>> w.render()["rgb"].shape
    (2, 2, 64, 64, 3)
    """

    def __init__(self, cfg: SimConfig | None = None, seed: int | None = None, layout: Layout | None = None):
        self.cfg = cfg = cfg or SimConfig()
        self.E, self.N = cfg.n_envs, cfg.n_drones
        if layout is not None and cfg.layout_pool is not None:
            raise ValueError("World: pass a layout or configure sim.layout_pool, not both")
        self.layouts: list[Layout] = [layout] if layout is not None else pool_layouts(cfg)
        self.env_layout = np.zeros(self.E, dtype=np.int64)  # index into self.layouts of each environment's room
        self._build_models()
        # the room's appearance per episode (SimConfig.randomise.appearance, acemsl.sim.appearance); None when off
        self.appearance = make_appearance(cfg.randomise.appearance, self.model, self.index, self.E)
        params = cfg.velocity if cfg.dynamics == "velocity" else cfg.quadrotor
        self.dynamics = make_dynamics(cfg.dynamics, params, (self.E, self.N))
        self.randomizer = DomainRandomizer(cfg)
        self.rng = np.random.default_rng(seed)
        self._starts = np.stack([lay.start_positions(self.N) for lay in self.layouts])  # [P, N, 3]
        self._start_yaws = np.array([lay.start_yaw for lay in self.layouts])
        self.nominal_start = self._starts[0]  # the first layout's (the only one without a pool)
        ix = self.index
        self._q_pos = ix.drone_qpos[:, None] + np.arange(3)  # [N, 3] qpos addresses
        self._q_quat = ix.drone_qpos[:, None] + 3 + np.arange(4)  # [N, 4]
        self._t_pos = ix.target_qpos + np.arange(3)
        self._t_quat = ix.target_qpos + 3 + np.arange(4)
        self._park = np.stack([100.0 + 3.0 * np.arange(self.N), np.zeros(self.N), np.full(self.N, _PARK_Z)], -1)
        self._park7 = np.concatenate([self._park, np.tile([1.0, 0.0, 0.0, 0.0], (self.N, 1))], -1)
        self._q_drone = ix.drone_qpos[:, None] + np.arange(7)  # [N, 7]: position then quaternion
        # state
        self.active = np.zeros((self.E, self.N), dtype=bool)
        self.start_pos = np.zeros((self.E, self.N, 3))
        self.start_yaw = np.zeros((self.E, self.N))
        self.light = np.ones(self.E)
        self.target_pos = np.zeros((self.E, 3))
        self.target_yaw = np.zeros(self.E)
        self.target_edge = np.full(self.E, 0.25)
        # 0: in B, k >= 1: hidden spot k of C, -k: beside hidden spot k, in the open (SimConfig.near_spot)
        self.target_spot = np.zeros(self.E, dtype=np.int64)
        self.start_near = np.zeros(self.E, dtype=bool)  # the drones started near the hidden target (SimConfig.start_near)
        self.start_low = np.zeros(self.E, dtype=bool)  # the drones started low (SimConfig.start_low)
        self.time = np.zeros(self.E)  # seconds since the environment's reset
        self._spot_pieces: dict[int, list] = {}  # per layout: (spot, piece) pairs of C, for SimConfig.near_spot
        self._renderer = None
        self.broadphase = cfg.collision_broadphase  # False: MuJoCo's check in every environment at every substep
        self._init_broadphase()

    def _build_models(self) -> None:
        """The room's model (``self.model``, ``self.index``) and each environment's copy and data."""
        from acemsl.sim.camera import TELLO_FOVY_DEG

        cfg = self.cfg
        self.model, self.index = build_model(
            self.layouts, self.N, collision_radius=cfg.collision_radius, physics_dt=cfg.physics_dt, fovy_deg=TELLO_FOVY_DEG,
            textures=texture_images(cfg.randomise.appearance),
        )
        self.models = [copy.copy(self.model) for _ in range(self.E)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        ix = self.index
        self._all_colliders = np.concatenate(ix.layout_colliders)
        self._all_shown = np.concatenate(ix.layout_shown)

    # ------------------------------------------------------------------ layouts
    @property
    def layout(self) -> Layout:
        """The room's layout (a world with a pool of layouts has one per environment: :meth:`layout_of`)."""
        if len(self.layouts) > 1:
            raise RuntimeError("this world draws its layout per episode (sim.layout_pool): use World.layout_of(e)")
        return self.layouts[0]

    def layout_of(self, e: int) -> Layout:
        """The layout of environment ``e``'s current episode."""
        return self.layouts[int(self.env_layout[e])]

    @property
    def room_size(self) -> tuple[float, float, float]:
        """The room's size (m), the same for every layout of a pool."""
        return tuple(self.layouts[0].size)

    @property
    def layout_seeds(self) -> np.ndarray:
        """[E] the layout seed of each environment's current episode."""
        return np.asarray(pool_seeds(self.cfg), dtype=np.int64)[self.env_layout]

    def _show_layouts(self, env_ids) -> None:
        """Make each environment's model collide with and show its own layout (``env_layout``) only."""
        if len(self.layouts) == 1:
            return
        ix = self.index
        for e in env_ids:
            m, p = self.models[e], int(self.env_layout[e])
            m.geom_contype[self._all_colliders] = 0
            m.geom_conaffinity[self._all_colliders] = 0
            m.geom_contype[ix.layout_colliders[p]] = 1
            m.geom_conaffinity[ix.layout_colliders[p]] = 1
            m.geom_group[self._all_shown] = HIDDEN_GROUP
            m.geom_group[ix.layout_shown[p]] = ix.shown_group[ix.layout_shown[p]]

    def _init_broadphase(self) -> None:
        """The static part of the broad phase: a voxel grid (``BROAD_VOXEL``) of the room that marks
        every voxel with a point closer than radius + margin + sweep (the travel of one decision step)
        to a static collision geom."""
        horizon = self.cfg.physics_dt * self.cfg.decision_period
        # the grid covers drones up to a little faster than the largest command (faster ones: always checked)
        self._sweep = round(float(self.dynamics.travel_bound(math.sqrt(3.0) * self.dynamics.params.v_max + 0.25, horizon)), 3)
        reach = self.cfg.collision_radius + BROAD_MARGIN + self._sweep
        m = self.model
        grids = []
        for static in self.index.layout_colliders:  # one grid per layout of the pool
            geo = np.concatenate([m.geom_pos[static], m.geom_quat[static], m.geom_size[static], m.geom_type[static, None]], 1)
            key = (self.room_size, reach, hashlib.sha1(np.ascontiguousarray(geo).tobytes()).hexdigest())
            if key not in _NEAR_GRIDS:
                _NEAR_GRIDS[key] = _near_grid(self.model, self.room_size, reach, geoms=static)
            grid, self._grid_lo = _NEAR_GRIDS[key]
            grids.append(grid)
        self._grid_flat = np.concatenate([g.ravel() for g in grids])
        self._grid_hi = np.array(grid.shape, dtype=np.intp) - 1
        self._grid_strides = np.array([grid.shape[1] * grid.shape[2], grid.shape[2], 1], dtype=np.intp)
        self._grid_size = grid.size

    def near_static(self, pos, layout=None) -> np.ndarray:
        """For drone positions ``[..., 3]``: True where a drone there may come within reach of a wall
        or furniture in one decision step (its collision radius + ``BROAD_MARGIN`` + the travel of a
        step at full speed; conservative). False means free space. ``layout``: the index into
        ``layouts`` of the room each position is in (broadcast against ``pos[..., 0]``); needed
        with a pool of layouts."""
        if layout is None and len(self.layouts) > 1:
            raise ValueError("near_static: this world has a pool of layouts; name the layout of each position")
        ijk = ((np.asarray(pos, np.float64) - self._grid_lo) * (1.0 / BROAD_VOXEL)).astype(np.intp)
        np.maximum(ijk, 0, out=ijk)  # outside the room (only parked drones): a boundary voxel
        np.minimum(ijk, self._grid_hi, out=ijk)
        flat = ijk @ self._grid_strides
        if layout is not None:
            flat += np.asarray(layout, dtype=np.intp) * self._grid_size
        return self._grid_flat[flat]

    def _may_touch(self, horizon: float) -> np.ndarray:
        """[E] bool: environments where an active drone might come within BROAD_MARGIN of touching a
        static geom, its target or a teammate during the next ``horizon`` seconds (conservative: a
        drone moves at most ``dynamics.travel_bound(|v|, t)``; never misses a contact)."""
        dyn = self.dynamics
        pos = dyn.pos  # [E, N, 3]
        vel = dyn.vel
        disp = dyn.travel_bound(np.sqrt(np.einsum("eni,eni->en", vel, vel)), horizon)  # [E, N]
        reach = self.cfg.collision_radius + BROAD_MARGIN
        near = self.near_static(pos, self.env_layout[:, None] if len(self.layouts) > 1 else None)  # [E, N]
        near |= disp > self._sweep  # faster than the grid allows for: always checked
        d = pos - self.target_pos[:, None, :]  # the target, by its bounding sphere
        r_t = reach + (0.5 * math.sqrt(3.0)) * self.target_edge[:, None] + disp
        near |= np.einsum("eni,eni->en", d, d) < r_t * r_t
        near &= self.active
        env = near.any(1)
        if self.N > 1:
            diff = pos[:, :, None] - pos[:, None]
            sep2 = np.einsum("enmi,enmi->enm", diff, diff)  # [E, N, N]
            lim = self.cfg.collision_radius + reach + disp[:, :, None] + disp[:, None, :]
            both = self.active[:, :, None] & self.active[:, None, :]
            i = np.arange(self.N)
            both[:, i, i] = False
            env |= ((sep2 < lim * lim) & both).any((1, 2))
        return env

    # ------------------------------------------------------------------ reset and target
    def reset(self, env_ids=None, hidden=None, seed: int | None = None) -> None:
        """Start new episodes in ``env_ids`` (all by default).

        Draws light, target size and yaw, and the drones' start noise (Table domainR); places the
        target uniformly in the sphere set B, or, where ``hidden[i]`` is True, uniformly over the
        hidden set C, redrawing until it overlaps nothing. ``seed`` reseeds the world's generator.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        ids = np.arange(self.E) if env_ids is None else np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        if ids.size == 0:
            return
        hidden = np.zeros(len(ids), dtype=bool) if hidden is None else np.broadcast_to(np.asarray(hidden, bool), ids.shape)
        k = len(ids)
        if len(self.layouts) > 1:  # the episode's room first: everything below is drawn in it
            self.env_layout[ids] = self.rng.integers(len(self.layouts), size=k)
            self._show_layouts(ids)
        rnd = self.randomizer
        self.light[ids] = rnd.light(self.rng, k)
        edges = rnd.target_edge(self.rng, k)
        yaws = rnd.target_yaw(self.rng, k)
        pos, yaw = rnd.start(self.rng, self.nominal_start, float(self._start_yaws[0]), k)
        if len(self.layouts) > 1:  # the same noise about each layout's own start area
            p = self.env_layout[ids]
            pos = pos + (self._starts[p] - self._starts[0])
            yaw = yaw + (self._start_yaws[p] - self._start_yaws[0])[:, None]
        self.start_pos[ids], self.start_yaw[ids] = pos, yaw
        mask = np.zeros((self.E, self.N), dtype=bool)
        mask[ids] = True
        full_pos = np.zeros((self.E, self.N, 3))
        full_yaw = np.zeros((self.E, self.N))
        full_pos[ids], full_yaw[ids] = pos, yaw
        self.active[ids] = True
        self.time[ids] = 0.0
        # the paper's draw uses no extra random numbers: the stream is the same without near_spot
        ns = self.cfg.near_spot
        near = (self.rng.random(k) < ns.share) & ~hidden if ns is not None else np.zeros(k, bool)
        for j, e in enumerate(ids):
            p, spot = self.sample_target(bool(hidden[j]), float(edges[j]), float(yaws[j]), near=bool(near[j]), e=int(e))
            self.set_target(int(e), p, float(yaws[j]), float(edges[j]), spot)
        self.start_near[ids] = False
        if self.cfg.start_near is not None:  # drawn after the paper's numbers: its stream is the same without it
            moved = ids[(self.rng.random(k) < self.cfg.start_near.share) & hidden]
            for e in moved:
                start = self._start_near_target(int(e))
                if start is not None:
                    full_pos[e], full_yaw[e] = start
                    self.start_pos[e], self.start_yaw[e] = start
                    self.start_near[e] = True
        self.start_low[ids] = False
        if self.cfg.start_low is not None:  # drawn last: the streams above are the same without it
            low = ids[(self.rng.random(k) < self.cfg.start_low.share) & ~self.start_near[ids]]
            if low.size:
                z = self.rng.uniform(*self.cfg.start_low.height, size=(low.size, self.N))
                full_pos[low, :, 2] = z
                self.start_pos[low, :, 2] = z
                self.start_low[low] = True
        if self.appearance is not None:  # drawn after everything above: the paper's stream is the same without it
            self.appearance.draw(self.rng, ids)
            self.appearance.apply(self.models, ids)
        self.dynamics.reset(full_pos, full_yaw, mask)  # once, where the drones finally start
        self._sync(ids)

    def _start_near_target(self, e: int, candidates: int = 4096) -> tuple[np.ndarray, np.ndarray] | None:
        """Start positions ``[N, 3]`` and yaws ``[N]`` near environment ``e``'s target (see
        ``SimConfig.start_near``); None, and the drones stay in the start area, when no free
        placement is among the drawn candidates."""
        cfg, N = self.cfg, self.N
        t = self.target_pos[e]
        lo, hi = cfg.start_near.distance
        d = self.rng.uniform(lo, hi, candidates)
        a = self.rng.uniform(0.0, 2.0 * math.pi, candidates)
        dz = np.clip(self.rng.uniform(*cfg.start_near.height, candidates), -0.9 * d, 0.9 * d)
        h = np.sqrt(d * d - dz * dz)
        p = t + np.stack([h * np.cos(a), h * np.sin(a), dz], -1)
        p[:, 2] = np.clip(p[:, 2], 0.3, self.room_size[2] - 0.3)
        dist = np.linalg.norm(p - t, axis=1)  # the clamp to the room's height may have moved them
        r = cfg.collision_radius
        clear = 0.5 * math.sqrt(3.0) * self.target_edge[e] + r + 0.05  # never touching the target
        ok = (np.abs(p[:, :2]) <= np.asarray(self.room_size[:2]) / 2 - 0.3).all(1)
        ok &= (dist >= max(lo, clear)) & (dist <= hi) & ~self.near_static(p, self.env_layout[e])
        free = p[ok]
        pos = np.zeros((N, 3))
        placed = 0
        for q in free:  # the first free candidates, apart from each other
            if not placed or (np.linalg.norm(pos[:placed] - q, axis=1) >= 4 * r).all():
                pos[placed] = q
                placed += 1
                if placed == N:
                    break
        if placed < N:
            return None
        to = t[None, :2] - pos[:, :2]
        noise = math.radians(cfg.start_yaw_noise_deg)
        return pos, np.arctan2(to[:, 1], to[:, 0]) + self.rng.uniform(-noise, noise, size=N)

    def place_drones(self, pos, yaw, env_ids=None) -> None:
        """Put drones at rest at ``pos [k, N, 3]`` with heading ``yaw [k, N]`` in ``env_ids`` (all by default),
        reactivating them (for tests, scripted scenes and the emulator)."""
        ids = np.arange(self.E) if env_ids is None else np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        full_pos = np.zeros((self.E, self.N, 3))
        full_yaw = np.zeros((self.E, self.N))
        full_pos[ids] = pos
        full_yaw[ids] = yaw
        mask = np.zeros((self.E, self.N), dtype=bool)
        mask[ids] = True
        self.dynamics.reset(full_pos, full_yaw, mask)
        self.active[ids] = True
        self._sync(ids)

    def sample_target(self, hidden: bool, edge: float, yaw: float, max_tries: int = 1000,
                      near: bool = False, e: int = 0) -> tuple[np.ndarray, int]:
        """A target centre that overlaps nothing in environment ``e``'s room: uniform in B(ct, rd),
        or a uniform spot of C, or (``near``) beside a uniform spot of C, in the open (see
        ``SimConfig.near_spot``).

        Returns (position, spot number: 0 for B, k for spot k of C, -k beside it). Raises
        RuntimeError if nothing fits.
        """
        lay = self.layout_of(e)
        overlaps = lay.cube_overlaps
        near_spot = self._near_spot_choice(e) if near and not hidden else None
        if near_spot is None:
            return draw_target(lay, self.rng, hidden, edge, yaw, overlaps, max_tries)
        for _ in range(max_tries):
            p, number = self._near_spot_draw(near_spot, edge)
            if self._clear_of_walls(p, edge) and not overlaps(p, yaw, edge):
                return p, number
        raise RuntimeError(f"no valid target position after {max_tries} draws (hidden={hidden}, edge={edge:.3f})")

    def _near_spot_choice(self, e: int = 0):
        """A uniform (spot, piece) pair of C of environment ``e``'s room (for ``SimConfig.near_spot``)."""
        p = int(self.env_layout[e])
        if p not in self._spot_pieces:
            lay = self.layouts[p]
            if not lay.hidden:
                raise RuntimeError(f"layout {lay.name} has no hidden locations")
            self._spot_pieces[p] = lay.spot_pieces()
        pairs = self._spot_pieces[p]
        return pairs[int(self.rng.integers(len(pairs)))]

    def _near_spot_draw(self, spot_piece, edge: float) -> tuple[np.ndarray, int]:
        """One candidate beside a spot of C, at the height a target resting on the spot would have:
        from the spot (moved into its piece's footprint if it lies outside), in a uniform horizontal
        direction, to where the cube's centre is the cube's half diagonal plus a gap drawn from
        ``SimConfig.near_spot.gap`` away from the footprint."""
        spot, piece = spot_piece
        c, s = math.cos(piece.yaw), math.sin(piece.yaw)
        x, y, z = spot.position
        hx, hy = piece.furniture.footprint
        lx, ly = c * (x - piece.x) + s * (y - piece.y), -s * (x - piece.x) + c * (y - piece.y)
        lx, ly = min(max(lx, -hx), hx), min(max(ly, -hy), hy)
        a = self.rng.uniform(0.0, 2.0 * math.pi)
        ux, uy = math.cos(a), math.sin(a)
        want = edge * math.sqrt(0.5) + self.rng.uniform(*self.cfg.near_spot.gap)

        def away(t: float) -> float:  # distance from the footprint, non-decreasing in t from inside it
            return math.hypot(max(abs(lx + t * ux) - hx, 0.0), max(abs(ly + t * uy) - hy, 0.0))

        lo, hi = 0.0, 2.0 * (hx + hy) + want
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if away(mid) < want else (lo, mid)
        px, py = lx + hi * ux, ly + hi * uy
        world = (piece.x + c * px - s * py, piece.y + s * px + c * py, z + edge / 2 + 0.005)
        return np.array(world), -spot.number

    def _clear_of_walls(self, p, edge: float) -> bool:
        """Part of the near-spot set's definition (as its arms were trained): the box keeps half its
        diagonal from the walls, whatever its yaw (``target_overlaps`` alone allows less at yaw 0)."""
        return bool((np.abs(np.asarray(p)[:2]) <= np.asarray(self.room_size[:2]) / 2 - edge * math.sqrt(0.5)).all())

    def target_overlaps(self, pos, yaw: float, edge: float, e: int | None = None) -> bool:
        """Would a target cube at ``pos`` overlap furniture, walls, floor or ceiling, or leave the
        room (environment ``e``'s; needed with a pool of layouts)?"""
        if e is None and len(self.layouts) > 1:
            raise ValueError("target_overlaps: this world has a pool of layouts; name the environment")
        return self.layouts[0 if e is None else int(self.env_layout[e])].cube_overlaps(pos, yaw, edge)

    def set_target(self, e: int, pos, yaw: float, edge: float, spot: int = 0) -> None:
        """Place environment ``e``'s target (centre, yaw about z, cube edge) and resize its geom."""
        self.target_pos[e] = pos
        self.target_yaw[e] = yaw
        self.target_edge[e] = edge
        self.target_spot[e] = spot
        m, g = self.models[e], self.index.target_geom
        h = edge / 2
        m.geom_size[g] = h
        m.geom_rbound[g] = h * math.sqrt(3)
        m.geom_aabb[g] = (0, 0, 0, h, h, h)
        d = self.datas[e]
        d.qpos[self._t_pos] = pos
        d.qpos[self._t_quat] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        mujoco.mj_kinematics(m, d)  # the cameras and collisions see the target where it now is

    # ------------------------------------------------------------------ stepping
    def step(self, cmd: np.ndarray) -> StepReport:
        """One decision step: ``decision_period`` physics steps under the command ``[E, N, 4]``.

        ``cmd`` is in physical units, yaw frame: (v_x, v_y, v_z) m/s and omega_z rad/s; inactive
        drones ignore it. Collisions are checked after every physics step.
        """
        cmd = np.asarray(cmd, dtype=np.float64)
        if cmd.shape != (self.E, self.N, 4):
            raise ValueError(f"cmd must have shape ({self.E}, {self.N}, 4), got {cmd.shape}")
        E, N = self.E, self.N
        rep = StepReport(
            collided=np.zeros((E, N), dtype=bool),
            contact_pos=np.full((E, N, 3), np.nan),
            contact_category=np.zeros((E, N), dtype=np.int64),
            contact_geom=np.full((E, N), -1, dtype=np.int64),
            substep=np.full((E, N), -1, dtype=np.int64),
        )
        cmd = np.where(self.active[..., None], cmd, 0.0)
        dt = self.cfg.physics_dt
        # environments that get MuJoCo's collision check at every substep of this step
        check = self._may_touch(dt * self.cfg.decision_period) if self.broadphase else np.ones(self.E, bool)
        ids = np.flatnonzero(check)
        for k in range(self.cfg.decision_period):
            self.dynamics.step(cmd, dt)
            self._sync(ids)
            self._collide(rep, k, ids)
        if not check.all():
            self._sync(np.flatnonzero(~check))  # the others' poses, once, for the cameras
        self.time += dt * self.cfg.decision_period
        return rep

    def step_render(self, cmd: np.ndarray, channels_first: bool = False) -> tuple[StepReport, dict[str, np.ndarray]]:
        """``step`` then ``render`` (what an environment does every decision; one round trip
        in :class:`~acemsl.sim.sharded.ShardedWorld`)."""
        rep = self.step(cmd)
        return rep, self.render(depth=False, segmentation=False, channels_first=channels_first)

    def _sync(self, env_ids) -> None:
        """Write drone poses (active: dynamics state; inactive: parked) into qpos and run kinematics."""
        if env_ids is not None and len(env_ids) == 0:
            return
        state = np.concatenate([self.dynamics.pos, self.dynamics.quat], -1)  # [E, N, 7]
        if not self.active.all():
            state = np.where(self.active[..., None], state, self._park7)
        ids = range(self.E) if env_ids is None else env_ids
        qi = self._q_drone
        for e in ids:
            d = self.datas[e]
            d.qpos[qi] = state[e]
            mujoco.mj_kinematics(self.models[e], d)

    def _collide(self, rep: StepReport, substep: int, env_ids) -> None:
        """MuJoCo's contacts in ``env_ids`` (their kinematics are current) -> ``rep``; deactivates crashed drones."""
        ix = self.index
        for e in env_ids:
            if not self.active[e].any():
                continue
            act = self.active[e]
            m, d = self.models[e], self.datas[e]
            mujoco.mj_collision(m, d)
            if d.ncon == 0:
                continue
            con = d.contact
            g = np.stack([con.geom1[: d.ncon], con.geom2[: d.ncon]], -1)  # [C, 2]
            dist = con.dist[: d.ncon]
            cpos = con.pos[: d.ncon]
            g = g[dist <= 0]
            cpos = cpos[dist <= 0]
            hit = []
            for side in (0, 1):
                n = ix.geom_drone[g[:, side]]
                other = g[:, 1 - side]
                ok = n >= 0
                hit.extend(zip(n[ok], other[ok], cpos[ok]))
            for n, other, p in hit:
                if not act[n] or rep.collided[e, n]:
                    continue
                rep.collided[e, n] = True
                rep.contact_pos[e, n] = p
                rep.contact_category[e, n] = ix.geom_category[other]
                rep.contact_geom[e, n] = other
                rep.substep[e, n] = substep
            crashed = rep.collided[e] & act
            if crashed.any():
                self.active[e] &= ~crashed
                self._sync([e])

    # ------------------------------------------------------------------ snapshots
    def get_state(self) -> dict:
        """Everything that determines the future of this world (for exact resume): numpy arrays,
        Python scalars and the generator state."""
        return {
            "dynamics": self.dynamics.get_state(),
            "active": self.active.copy(),
            "start_pos": self.start_pos.copy(),
            "start_yaw": self.start_yaw.copy(),
            "light": self.light.copy(),
            "target_pos": self.target_pos.copy(),
            "target_yaw": self.target_yaw.copy(),
            "target_edge": self.target_edge.copy(),
            "target_spot": self.target_spot.copy(),
            "start_near": self.start_near.copy(),
            "start_low": self.start_low.copy(),
            "time": self.time.copy(),
            "env_layout": self.env_layout.copy(),
            "rng": self.rng.bit_generator.state,
            **({"appearance": self.appearance.get_state()} if self.appearance is not None else {}),
        }

    def set_state(self, state: dict) -> None:
        self.dynamics.set_state(**state["dynamics"])
        self.active[...] = state["active"]
        self.start_pos[...] = state["start_pos"]
        self.start_yaw[...] = state["start_yaw"]
        self.start_near[...] = state.get("start_near", False)  # absent from snapshots before the extension
        self.start_low[...] = state.get("start_low", False)
        self.light[...] = state["light"]
        self.time[...] = state["time"]
        self.rng.bit_generator.state = state["rng"]
        self.env_layout[...] = state.get("env_layout", 0)  # absent from snapshots before layout pools
        self._show_layouts(range(self.E))
        if self.appearance is not None and "appearance" in state:
            self.appearance.set_state(state["appearance"], self.models)
        for e in range(self.E):
            self.set_target(e, state["target_pos"][e], float(state["target_yaw"][e]), float(state["target_edge"][e]),
                            int(state["target_spot"][e]))
        self._sync(None)

    # ------------------------------------------------------------------ observation helpers
    @property
    def drone_pos(self) -> np.ndarray:
        return self.dynamics.pos

    @property
    def drone_quat(self) -> np.ndarray:
        return self.dynamics.quat

    @property
    def drone_vel(self) -> np.ndarray:
        return self.dynamics.vel

    @property
    def drone_yaw(self) -> np.ndarray:
        return self.dynamics.yaw

    @property
    def camera_forward(self) -> np.ndarray:
        """Unit forward direction of each drone's camera in the world frame, ``[E, N, 3]``."""
        return quat_to_rotmat(self.dynamics.camera_quat)[..., :, 0]

    def category_name(self, code: int) -> str:
        return CATEGORY_NAMES[int(code)]

    # ------------------------------------------------------------------ rendering
    @property
    def renderer(self):
        if self._renderer is None:
            from acemsl.sim.camera import BatchRenderer

            self._renderer = BatchRenderer(self.model, self.E, self.index.drone_cam, self.cfg.image_size)
        return self._renderer

    def render(self, depth: bool | None = None, segmentation: bool | None = None, env_ids=None,
               channels_first: bool = False) -> dict[str, np.ndarray]:
        """Every active drone's camera: ``{"rgb": [E, N, H, W, 3] uint8, ...}`` (inactive: black).

        ``env_ids`` draws only those environments (the others' images are black);
        ``channels_first`` returns ``[E, N, 3, H, W]`` (no extra copy).
        """
        depth = self.cfg.render_depth if depth is None else depth
        segmentation = self.cfg.render_segmentation if segmentation is None else segmentation
        mask = self.active
        if env_ids is not None:
            sel = np.zeros(self.E, dtype=bool)
            sel[np.asarray(env_ids, dtype=np.int64)] = True
            mask = mask & sel[:, None]
        for e in np.flatnonzero(mask.any(1)):
            mujoco.mj_camlight(self.models[e], self.datas[e])
        return self.renderer.render(self.models, self.datas, mask, self.light, depth, segmentation, channels_first)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

