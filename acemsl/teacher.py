"""A privileged scripted searcher: the teacher for imitation warm starts (an extension, not in the paper).

The paper's drones learn the search by PPO alone. On a CPU budget, PPO here does not learn to
look low around the furniture (docs/extensions.md: the hidden targets it finds are on the two
high spots only). :class:`SearchTeacher` flies the search a policy could learn: it knows the room's
map (the furniture, from the MuJoCo model) and where the hiding places of set C are, but not
which one holds the target, unless the target is in a drone's view.

Each drone follows a fixed route: first through the sphere B in front of the start (where the
targets in plain view are), then to a *reach point* beside every hiding spot, a free point within
``reach_distance`` of where a target on the spot would have its centre, so that a target there
ends the episode with success on arrival. The spots are split between the drones by side of the
room (the drone that starts on the left takes the left spots first), and each drone goes on with
its teammate's spots after its own, in case the teammate has crashed. When the target is in a
drone's camera view (within the field of view, nearer than ``view_distance``, and no furniture
on the line of sight: the privileged part, standing in for what the camera shows), that drone
leaves its route for the target. The drone looks at the spot it is flying to, so a target there
comes into its view.

Paths go around the furniture on a voxel grid of the free space (``voxel`` m cubes, every point
farther than the drone's collision radius + ``margin`` from anything static): a distance field to
every goal (:func:`distance_fields`, all goals in a few sweeps of the grid), built once per layout
and kept for the process (a teacher of a layout seen before is ready at once), and each drone
steers at a point ``lookahead`` voxels ahead on its path, its next voxels looked up where it flies.
Everything is batched over environments and drones. ``bench/teacher_map.py`` times the map.

``route="sweep"`` (another extension) keeps the map but not the hiding places for the
route: each drone flies a lawnmower through fixed viewpoints of the room (a grid of ``sweep_spacing``
m at the heights ``sweep_heights``, its own half of the room first; a viewpoint in furniture moves to
the nearest free point reachable from the start), turning at a constant ``spin`` share of its top yaw
rate, so that it looks every way from every point of its route. Its choices then depend on the room's
size and the drone's pose only, not on where the hiding places are: a route a camera-only student can
learn in rooms it never saw (it still diverts to a target in view, to the spot's reach point).

Used by ``experiments/probes/teacher_rollout.py`` (how well the teacher searches) and by behaviour cloning
(:mod:`acemsl.imitate`), whose student sees only its own observation.
"""

from __future__ import annotations

import hashlib
import itertools
import math

import numpy as np

from acemsl.sim.camera import TELLO_FOVY_DEG
from acemsl.sim.scene import boxes_to_arrays
from acemsl.sim.world import _near_grid

__all__ = ["SearchTeacher", "distance_field", "distance_fields", "segments_hit_boxes"]

_OFFSETS = np.array([o for o in itertools.product((-1, 0, 1), repeat=3) if o != (0, 0, 0)], dtype=np.int64)
_COSTS = np.linalg.norm(_OFFSETS, axis=1)


def _shift_slices(o: int):
    """(destination, source) slices that move an array by ``o`` in {-1, 0, 1} along one axis."""
    if o == 0:
        return slice(None), slice(None)
    return (slice(1, None), slice(None, -1)) if o > 0 else (slice(None, -1), slice(1, None))


def distance_field(free: np.ndarray, goal: tuple[int, int, int]) -> np.ndarray:
    """Path length (in voxels, 26-neighbour moves) from every free voxel to ``goal``; inf where
    no free path leads there (:func:`distance_fields` for one goal)."""
    return distance_fields(free, [goal])[0]


def distance_fields(free: np.ndarray, goals) -> np.ndarray:
    """``[G, X, Y, Z]``: the path length (in voxels, 26-neighbour moves of cost 1, sqrt 2 and
    sqrt 3) from every free voxel to each of ``goals``; inf where no free path leads there.

    Sweeps (Gauss-Seidel): along each axis, forwards then backwards, every slice takes the best
    of its 9 neighbours in the slice before it, for all goals at once; sweeps repeat until a
    round of all six changes nothing. Then every one of the 26 moves is relaxed everywhere, so the
    fields are the shortest paths, those of relaxing all moves over the whole grid until nothing
    changes (Bellman-Ford), in a few rounds instead of one pass per voxel of path length."""
    goals = [tuple(int(v) for v in g) for g in goals]
    for g in goals:
        if not free[g]:
            raise ValueError(f"distance_field: the goal voxel {g} is not free")
    dist = np.full((len(goals),) + free.shape, np.inf)
    for k, g in enumerate(goals):
        dist[(k,) + g] = 0.0
    off = [(a, b, math.sqrt(1 + a * a + b * b)) for a in (-1, 0, 1) for b in (-1, 0, 1)]
    while True:
        changed = False
        for axis in range(3):
            d = np.moveaxis(dist, axis + 1, 1)  # a view: [G, A, B, C]
            fr = np.moveaxis(free, axis, 0)  # [A, B, C]
            A, B, C = fr.shape
            pad = np.full((len(goals), B + 2, C + 2), np.inf)
            for order in (range(1, A), range(A - 2, -1, -1)):
                step = 1 if order.step == 1 else -1
                for i in order:
                    pad[:, 1:-1, 1:-1] = d[:, i - step]
                    best = d[:, i].copy()
                    for a, b, c in off:
                        np.minimum(best, pad[:, 1 + a:1 + a + B, 1 + b:1 + b + C] + c, out=best)
                    best[:, ~fr[i]] = np.inf
                    if (best < d[:, i]).any():
                        changed = True
                        d[:, i] = best
        if not changed:
            return dist


def segments_hit_boxes(p0: np.ndarray, p1: np.ndarray, centers, halves, yaws) -> np.ndarray:
    """``[M]`` bool: does the segment p0 -> p1 (``[M, 3]`` each) pass through any of the yaw-rotated
    boxes (``[K, 3]`` centres and half extents, ``[K]`` yaws)? Slab test in each box's frame."""
    c, s = np.cos(yaws), np.sin(yaws)
    def local(p):
        d = p[:, None, :] - centers[None]  # [M, K, 3]
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)
    a, b = local(p0), local(p1)
    v = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / v
        t0 = (-halves[None] - a) * inv
        t1 = (halves[None] - a) * inv
    lo = np.where(np.isnan(t0), -np.inf, np.minimum(t0, t1))
    hi = np.where(np.isnan(t1), np.inf, np.maximum(t0, t1))
    # a coordinate that does not move (v = 0) must lie inside the slab for the whole segment
    still = v == 0
    inside = np.abs(a) <= halves[None]
    lo = np.where(still, np.where(inside, -np.inf, np.inf), lo)
    hi = np.where(still, np.where(inside, np.inf, -np.inf), hi)
    enter = np.maximum(lo.max(-1), 0.0)
    leave = np.minimum(hi.min(-1), 1.0)
    return (enter <= leave).any(-1)


#: maps built in this process, by geometry and goals: a teacher of a layout seen before is ready at once
_MAPS: dict = {}


def _geometry_key(model, geoms=None) -> str:
    """A digest of the static collision geometry of a MuJoCo model (what the map is built from):
    ``geoms``, by default every static geom that collides."""
    from acemsl.sim.world import _static_collision_geoms

    g = _static_collision_geoms(model) if geoms is None else np.asarray(geoms)
    geo = np.concatenate([model.geom_pos[g], model.geom_quat[g], model.geom_size[g], model.geom_type[g, None]], 1)
    return hashlib.sha1(np.ascontiguousarray(geo).tobytes()).hexdigest()


class _NextVoxel:
    """``table[goal, flat]``: the flat index of the neighbour of voxel ``flat`` with the shortest
    way on to goal ``goal`` (the voxel itself at the goal or where no way leads on), from the
    distance fields ``[G, X, Y, Z]``; ties go to the first of the 26 moves in ``_OFFSETS``. A goal's
    pointers are computed for the whole grid the first time it is asked for (26 shifted views of
    its field), then every ask is a lookup."""

    def __init__(self, fields: np.ndarray):
        self.shape = tuple(int(v) for v in fields.shape[1:])
        self.fields = fields
        self.table = np.empty((fields.shape[0], int(np.prod(self.shape))), dtype=np.int32)  # pages touched per goal
        self.ready = np.zeros(fields.shape[0], dtype=bool)

    def _compute(self, g: int) -> None:
        f = self.fields[g]
        idx = np.arange(f.size, dtype=np.int32).reshape(self.shape)
        best = np.full(self.shape, np.inf)
        nxt = idx.copy()
        for o, c in zip(_OFFSETS, _COSTS):
            # voxels whose neighbour o lies inside the grid (dst) and those neighbours (src)
            dst = tuple(slice(max(0, -k), n - max(0, k)) for k, n in zip(o, self.shape))
            src = tuple(slice(max(0, k), n - max(0, -k)) for k, n in zip(o, self.shape))
            cand = f[src] + c
            better = cand < best[dst] - 1e-9
            np.copyto(best[dst], cand, where=better)
            np.copyto(nxt[dst], idx[src], where=better)
        nxt[f == 0] = idx[f == 0]  # the goal voxel stays
        self.table[g] = nxt.reshape(-1)
        self.ready[g] = True

    def __getitem__(self, key):
        goal, flat = np.broadcast_arrays(*(np.asarray(k, dtype=np.int64) for k in key))
        for g in np.unique(goal[~self.ready[goal]]):
            self._compute(int(g))
        return self.table[goal, flat].astype(np.int64)


class SearchTeacher:
    """Scripted privileged search for a :class:`~acemsl.env.CTSVecEnv` (see the module docstring).

    ``act()`` returns normalised actions ``[E, N, 4]`` for the env's current state; call
    ``reset_envs(ids)`` whenever episodes restart (``observe_step`` does it from a step's flags).
    A drone within ``arrive`` m of its current goal moves on to the next; ``arrive`` may be set
    per environment (an array ``[E]``), e.g. wider where a student flies and the teacher only
    labels, so that a student passing a goal a little off is not sent back to it.
    """

    def __init__(self, env, speed: float = 0.6, margin: float = 0.02, voxel: float = 0.05, lookahead: int = 6,
                 view_distance: float = 3.0, arrive: float = 0.15, fov_margin_deg: float = 8.0,
                 teammate_clearance: float = 0.0, route: str = "spots", sweep_spacing: float = 1.25,
                 sweep_heights=(0.4, 1.2), spin: float = 0.5):
        if route not in ("spots", "sweep"):
            raise ValueError(f"teacher route: {route!r} is not one of 'spots', 'sweep'")
        if not 0.3 <= sweep_spacing <= 5.0:
            raise ValueError(f"teacher sweep_spacing: {sweep_spacing} m is outside [0.3, 5]")
        if not 0.0 < spin <= 1.0:
            raise ValueError(f"teacher spin: {spin} is outside (0, 1]")
        self.route, self.spin = route, float(spin)
        self.sweep_spacing, self.sweep_heights = float(sweep_spacing), tuple(float(h) for h in sweep_heights)
        self.env = env
        w = self.world = env.world
        self.E, self.N = env.E, env.N
        self.speed, self.voxel, self.lookahead, self.arrive = speed, voxel, lookahead, arrive
        self.view_distance = view_distance
        self.teammate_clearance = teammate_clearance
        self.half_fov = math.radians(TELLO_FOVY_DEG / 2 - fov_margin_deg)
        # one map per layout of the world (a pool of layouts: SimConfig.layout_pool)
        layouts = list(getattr(w, "layouts", None) or [w.layout])
        index = getattr(w, "index", None)
        colliders = list(index.layout_colliders) if index is not None and len(layouts) > 1 else [None]
        starts = getattr(w, "_starts", None)
        self.maps = []
        for p, lay in enumerate(layouts):
            self.maps.append(self._room_map(w, lay, colliders[p] if len(layouts) > 1 else None,
                                            w.nominal_start if starts is None else starts[p], margin, voxel,
                                            env.cfg.reach_distance))
        self._use(self.maps[0])  # the public attributes: the first (without a pool: the only) room's
        if len(self.maps) > 1:  # every room's hiding spots without a reach point, named by room
            self.skipped = [f"{lay.name} spot {n}" for lay, m in zip(layouts, self.maps) for n in m["skipped"]]
        self.step_i = np.zeros((self.E, self.N), dtype=np.int64)
        self.diverted = np.zeros((self.E, self.N), dtype=bool)

    def _room_map(self, w, lay, colliders, starts, margin, voxel, reach) -> dict:
        """Everything the teacher knows of one room: its map (shared through ``_MAPS``), the
        furniture for lines of sight, the hiding spots it goes to and every drone's route."""
        spot_centres = np.array([[x, y, z + 0.125] for x, y, z in (s.position for s in lay.hidden)]).reshape(-1, 3)
        # goals: the pass through B of each drone, then the reach point of every hiding spot
        ct = np.asarray(lay.sphere_center, dtype=np.float64)
        spread = min(0.3, lay.sphere_radius * 0.6)
        side = np.sign(starts[:, 1] - starts[:, 1].mean())
        passes = ct[None] + np.stack([np.zeros(self.N), side * spread * (self.N > 1), np.zeros(self.N)], -1)
        views = self._sweep_points(lay) if self.route == "sweep" else np.zeros((0, 3))
        key = (np.round(views, 9).tobytes(), _geometry_key(w.model, colliders), tuple(lay.size),
               float(w.cfg.collision_radius + margin), float(voxel), np.round(starts, 9).tobytes(),
               np.round(passes, 9).tobytes(), np.round(spot_centres, 9).tobytes(), float(reach))
        self.spot_centres = spot_centres
        if key not in _MAPS:
            _MAPS[key] = self._build_map(w, lay, margin, voxel, starts, passes, reach, colliders, views)
        m = _MAPS[key]
        keep = m["keep"]
        room = {"free": m["free"], "lo": m["lo"], "shape": np.array(m["free"].shape),
                "skipped": list(m["skipped"]),  # hiding spots with no free voxel within reach (too coarse a grid)
                "spot_numbers": np.array([s.number for s in lay.hidden], dtype=np.int64)[keep],
                "spot_centres": spot_centres[keep], "goal_points": m["goal_points"], "fields": m["fields"],
                "next": m["next"], "boxes": boxes_to_arrays(lay.furniture_boxes())}
        fields, goals = room["fields"], m["goals"]
        G = len(goals)
        # routes: own pass through B, own side's spots, then the rest, each in the shortest order
        K = len(room["spot_centres"])
        flat_goals = np.array([np.ravel_multi_index(tuple(g), room["free"].shape) for g in goals])
        cost = fields.reshape(G, -1)[:, flat_goals]  # cost[i, j]: from goal j to goal i
        routes = []
        if self.route == "sweep":  # own pass, own half's viewpoints in their fixed order, the other half's
            V = len(views)
            for n in range(self.N):
                mine = [v for v in range(V) if self.N == 1 or np.sign(views[v, 1]) == side[n] or side[n] == 0]
                rest = [v for v in range(V) if v not in mine]
                routes.append([n] + [self.N + K + v for v in mine + rest] + [n])
            room["routes"] = np.array(routes, dtype=np.int64)
            return room
        for n in range(self.N):
            mine = [k for k in range(K) if self.N == 1 or np.sign(room["spot_centres"][k, 1] - starts[:, 1].mean()) == side[n]
                    or (side[n] == 0)]
            rest = [k for k in range(K) if k not in mine]
            order = self._order(cost, self.N + np.array(mine, dtype=np.int64), n)
            last = order[-1] if order else n
            order += self._order(cost, self.N + np.array(rest, dtype=np.int64), last)
            routes.append([n] + order + [n])  # and back to its pass through B, clear of the teammate
        room["routes"] = np.array(routes, dtype=np.int64)  # [N, K + 2] goal ids
        return room

    def _use(self, room: dict) -> None:
        """Make ``room`` the map the teacher's helpers read (``free``, ``lo``, ``routes``, ...)."""
        for k, v in room.items():
            if k != "skipped" or len(self.maps) == 1:
                setattr(self, k, v)

    def _sweep_points(self, lay) -> np.ndarray:
        """``[V, 3]`` the sweep's viewpoints in their order: columns of the grid from the start's wall
        (x) across, each column along y one way and the next the other, the heights at each point
        alternating low-high and high-low."""
        w, l, _ = lay.size
        sp = self.sweep_spacing
        xs = (np.arange(max(1, round(w / sp))) - (max(1, round(w / sp)) - 1) / 2) * sp  # centred in the room
        ys = (np.arange(max(1, round(l / sp))) - (max(1, round(l / sp)) - 1) / 2) * sp
        if lay.start_center[0] > 0:
            xs = xs[::-1]
        out, k = [], 0
        for i, x in enumerate(xs):
            for y in (ys if i % 2 == 0 else ys[::-1]):
                hs = self.sweep_heights if k % 2 == 0 else self.sweep_heights[::-1]
                out.extend([x, y, h] for h in hs)
                k += 1
        return np.array(out, dtype=np.float64).reshape(-1, 3)

    def _build_map(self, w, lay, margin, voxel, starts, passes, reach, colliders=None, views=()) -> dict:
        """The map of a layout (shared through ``_MAPS`` by every teacher of the same geometry);
        ``colliders``: the layout's static geoms in a model of several layouts; ``views``: the sweep's
        viewpoints (goals after the hiding spots', each at the free voxel nearest to it that the start
        reaches)."""
        near, self.lo = _near_grid(w.model, lay.size, w.cfg.collision_radius + margin, voxel, geoms=colliders)
        self.free = ~near
        goals = [self._nearest_free(p) for p in passes]
        from_start = distance_field(self.free, tuple(self._nearest_free(starts.mean(0))))
        ijk = np.argwhere(self.free & np.isfinite(from_start))
        centres = self._centre(ijk)
        skipped, keep = [], []
        for k, p in enumerate(self.spot_centres):
            # the reach point: of the free voxels well within reach of the target's centre, the one
            # with the shortest way from the start
            d = np.linalg.norm(centres - p, axis=1)
            near_ones = np.flatnonzero(d <= reach - 0.08)
            if near_ones.size == 0:
                skipped.append(int(lay.hidden[k].number))
                continue
            keep.append(k)
            goals.append(ijk[near_ones[np.argmin(from_start[tuple(ijk[near_ones].T)])]])
        for p in views:
            goals.append(ijk[int(np.argmin(np.linalg.norm(centres - p, axis=1)))])
        fields = distance_fields(self.free, goals)  # [G, X, Y, Z]
        return {"free": self.free, "lo": self.lo, "skipped": skipped, "keep": np.array(keep, dtype=np.int64),
                "goals": goals, "goal_points": np.array([self._centre(g) for g in goals]), "fields": fields,
                "next": _NextVoxel(fields)}

    # -- grid helpers
    def _centre(self, ijk) -> np.ndarray:
        return self.lo + (np.asarray(ijk, dtype=np.float64) + 0.5) * self.voxel

    def _index(self, pos: np.ndarray) -> np.ndarray:
        ijk = np.floor((pos - self.lo) / self.voxel).astype(np.int64)
        return np.clip(ijk, 0, self.shape - 1)

    def _line_free(self, a: np.ndarray, b: np.ndarray, samples: int = 12) -> np.ndarray:
        """``[...]`` bool: every sample of the segment a -> b lies in a free voxel."""
        t = np.linspace(0.0, 1.0, samples)[:, None]
        pts = a[..., None, :] + (b - a)[..., None, :] * t  # [..., S, 3]
        return self.free[tuple(np.moveaxis(self._index(pts), -1, 0))].all(-1)

    def _nearest_free(self, p) -> np.ndarray:
        ijk = np.argwhere(self.free)
        d = np.linalg.norm(self._centre(ijk) - np.asarray(p, dtype=np.float64), axis=1)
        return ijk[int(np.argmin(d))]

    def _order(self, cost: np.ndarray, goals: np.ndarray, start: int) -> list[int]:
        """The visiting order of ``goals`` from goal ``start`` with the shortest total path (exact
        over all orders up to 7 goals, nearest neighbour beyond)."""
        goals = [int(g) for g in goals]
        if not goals:
            return []
        if len(goals) <= 7:
            best, best_c = None, np.inf
            for perm in itertools.permutations(goals):
                c, at = 0.0, start
                for g in perm:
                    c += cost[g, at]
                    at = g
                if c < best_c:
                    best, best_c = list(perm), c
            return best
        out, at, left = [], start, list(goals)
        while left:
            g = min(left, key=lambda j: cost[j, at])
            out.append(g)
            left.remove(g)
            at = g
        return out

    # -- episodes
    def reset_envs(self, env_ids) -> None:
        ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        self.step_i[ids] = 0
        self.diverted[ids] = False

    def state_dict(self) -> dict:
        """Route progress per drone (for a training checkpoint); the map is rebuilt from the env."""
        return {"step_i": self.step_i.copy(), "diverted": self.diverted.copy()}

    def load_state_dict(self, d: dict) -> None:
        step_i, diverted = np.asarray(d["step_i"], dtype=np.int64), np.asarray(d["diverted"], dtype=bool)
        if step_i.shape != self.step_i.shape or diverted.shape != self.diverted.shape:
            raise ValueError(f"teacher state: shape {step_i.shape} does not match the env's {self.step_i.shape}")
        self.step_i, self.diverted = step_i.copy(), diverted.copy()

    def observe_step(self, terminated, truncated, info) -> None:
        """Restart the routes of the environments whose episode ended in this step."""
        ended = np.asarray(info["episode_done"]) if "episode_done" in info else (terminated | truncated).any(1)
        if ended.any():
            self.reset_envs(np.flatnonzero(ended))

    def _groups(self):
        """(map, environment ids) for every room the environments are in now."""
        lay = np.asarray(getattr(self.world, "env_layout", np.zeros(self.E, np.int64)))
        if len(self.maps) == 1:
            return [(self.maps[0], np.arange(self.E))]
        return [(self.maps[int(p)], np.flatnonzero(lay == p)) for p in np.unique(lay)]

    def target_in_view(self) -> np.ndarray:
        """``[E, N]`` bool: the target's centre is within the camera's field of view (less a margin),
        nearer than ``view_distance`` and not behind furniture (each environment's own). Privileged."""
        out = np.zeros((self.E, self.N), dtype=bool)
        for room, ids in self._groups():
            self._use(room)
            out[ids] = self._in_view(ids)
        return out

    def _in_view(self, ids: np.ndarray) -> np.ndarray:
        """``target_in_view`` of environments ``ids`` in the room of the current map."""
        w = self.world
        pos = np.asarray(w.drone_pos)[ids]
        tgt = np.asarray(w.target_pos)[ids][:, None].repeat(self.N, 1)
        rel = tgt - pos
        dist = np.linalg.norm(rel, axis=-1)
        fwd = np.asarray(w.camera_forward)[ids]
        cosang = np.einsum("enk,enk->en", rel, fwd) / np.maximum(dist, 1e-9)
        # the square image's half angle holds horizontally and vertically: check both planes
        yaw = np.asarray(w.drone_yaw)[ids]
        c, s = np.cos(yaw), np.sin(yaw)
        bx = c * rel[..., 0] + s * rel[..., 1]
        by = -s * rel[..., 0] + c * rel[..., 1]
        ahead = (bx > 0) & (cosang > 0)
        in_fov = ahead & (np.abs(np.arctan2(by, bx)) < self.half_fov) & (np.abs(np.arctan2(rel[..., 2], np.hypot(bx, by))) < self.half_fov)
        cand = in_fov & (dist < self.view_distance) & np.asarray(w.active)[ids]
        out = np.zeros((len(ids), self.N), dtype=bool)
        if cand.any():
            p0, p1 = pos[cand], tgt[cand]
            out[cand] = ~segments_hit_boxes(p0, p1, *self.boxes)
        return out

    def _away_from_teammates(self, pos: np.ndarray) -> np.ndarray:
        """``[E, N, 3]`` velocity away from the nearest active teammate, growing linearly from 0 at
        ``teammate_clearance`` m to ``speed`` at contact (nothing when the clearance is 0 or N = 1)."""
        if self.teammate_clearance <= 0 or self.N < 2:
            return np.zeros_like(pos)
        active = np.asarray(self.world.active)
        diff = pos[:, :, None] - pos[:, None]  # [E, N, N, 3]: from drone m to drone n
        sep = np.linalg.norm(diff, axis=-1)
        ok = active[:, :, None] & active[:, None, :] & ~np.eye(self.N, dtype=bool)[None]
        sep = np.where(ok, sep, np.inf)
        m = np.argmin(sep, axis=2)  # [E, N] nearest teammate
        d = np.take_along_axis(sep, m[..., None], 2)[..., 0]
        u = np.take_along_axis(diff, m[..., None, None], 2)[:, :, 0] / np.maximum(d, 1e-6)[..., None]
        push = np.clip(1.0 - d / self.teammate_clearance, 0.0, 1.0) * self.speed
        return np.where(np.isfinite(d)[..., None], u * push[..., None], 0.0)

    def act(self) -> np.ndarray:
        """Normalised actions ``[E, N, 4]`` (body-frame velocity / v_max, yaw rate / limit), each
        environment's from the map of its own room."""
        push = self._away_from_teammates(np.asarray(self.world.drone_pos))
        out = np.zeros((self.E, self.N, 4), dtype=np.float32)
        for room, ids in self._groups():
            self._use(room)
            out[ids] = self._act(ids, push[ids])
        return out

    def _act(self, ids: np.ndarray, push: np.ndarray) -> np.ndarray:
        """``act`` of environments ``ids`` in the room of the current map (``push``: their drones'
        velocity away from teammates)."""
        w = self.world
        E, N = len(ids), self.N
        pos = np.asarray(w.drone_pos)[ids]
        yaw = np.asarray(w.drone_yaw)[ids]
        tpos = np.asarray(w.target_pos)[ids]
        active = np.asarray(w.active)[ids]
        step_i, diverted = self.step_i[ids], self.diverted[ids]
        # route progress: a drone at its current goal moves on to the next (it stays at the last)
        last = self.routes.shape[1] - 1
        arrive = np.broadcast_to(np.asarray(self.arrive, dtype=np.float64), (self.E,))[ids][:, None]
        for _ in range(2):
            goal = self.routes[np.arange(N)[None], np.minimum(step_i, last)]
            at = np.linalg.norm(pos - self.goal_points[goal], axis=-1) < arrive
            step_i = np.where(at & ~diverted, np.minimum(step_i + 1, last + 1), step_i)
        # a target in view takes the drone off its route: to the reach point of its spot, or
        # straight at it in the open
        diverted |= self._in_view(ids)
        # one drone of a team goes for the target, the nearest of those that have seen it; the
        # others keep to their routes (two drones flying at one target collide)
        tdist = np.linalg.norm(tpos[:, None] - pos, axis=-1)
        cand = np.where(diverted & active, tdist, np.inf)
        diverted &= np.arange(N)[None] == np.argmin(cand, axis=1)[:, None]
        self.step_i[ids], self.diverted[ids] = step_i, diverted
        spot = np.asarray(w.target_spot)[ids]
        hidden_goal = np.full(E, -1, dtype=np.int64)  # the reach point of the target's spot (-1: none)
        if len(self.spot_numbers):
            k = np.clip(np.searchsorted(self.spot_numbers, spot), 0, len(self.spot_numbers) - 1)
            hidden_goal = np.where((spot > 0) & (self.spot_numbers[k] == spot), N + k, -1)
        goal = self.routes[np.arange(N)[None], np.minimum(step_i, last)]
        done_route = step_i > last
        goal = np.where(diverted & (hidden_goal[:, None] >= 0), hidden_goal[:, None], goal)
        straight = diverted & (hidden_goal[:, None] < 0)
        # steer at a point `lookahead` voxels ahead on the path to the goal
        flat = np.ravel_multi_index(tuple(np.moveaxis(self._index(pos), -1, 0)), self.free.shape)
        flat = self.next[goal, flat]
        aim = self._centre(np.stack(np.unravel_index(flat, self.free.shape), -1))
        for _ in range(self.lookahead - 1):  # farther along the path while the straight line stays free
            flat2 = self.next[goal, flat]
            aim2 = self._centre(np.stack(np.unravel_index(flat2, self.free.shape), -1))
            ok = self._line_free(pos, aim2)
            flat = np.where(ok, flat2, flat)
            aim = np.where(ok[..., None], aim2, aim)
        at_goal_voxel = flat == np.ravel_multi_index(tuple(np.moveaxis(self._index(self.goal_points[goal]), -1, 0)), self.free.shape)
        aim = np.where(at_goal_voxel[..., None], self.goal_points[goal], aim)
        aim = np.where(straight[..., None], tpos[:, None], aim)
        d = aim - pos
        dist = np.linalg.norm(d, axis=-1, keepdims=True)
        v = d / np.maximum(dist, 1e-6) * np.minimum(self.speed, 2.0 * dist)
        v = np.where(done_route[..., None] & ~diverted[..., None], 0.0, v)
        v = v + push
        # look at the spot of the current goal (or the target once diverted)
        K = len(self.spot_centres)
        to_spot = (goal >= N) & (goal < N + K)
        look = np.where(to_spot[..., None], self.spot_centres[np.clip(goal - N, 0, max(K - 1, 0))], aim) if K else aim
        look = np.where(diverted[..., None], tpos[:, None], look)
        rel = look - pos
        want = np.arctan2(rel[..., 1], rel[..., 0])
        err = (want - yaw + np.pi) % (2 * np.pi) - np.pi
        c, s = np.cos(yaw), np.sin(yaw)
        body = np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], v[..., 2]], -1)
        dyn = w.dynamics.params
        turn = np.clip(1.5 * err / dyn.yaw_rate_max, -1.0, 1.0)
        if self.route == "sweep":  # the sweep turns at a constant rate, except toward a target it saw
            turn = np.where(diverted | done_route, turn, self.spin)
        out = np.concatenate([body / dyn.v_max, turn[..., None]], -1)
        return np.clip(out, -1.0, 1.0).astype(np.float32)
