"""Room, furniture library, hidden-location set C, sphere set B, and the MuJoCo model.

Paper: "Environment Setup" (Fig. 1: a 5x5x3 m room with sofa, bed, tables, a cupboard and a lamp;
a target box hidden at one of the numbered locations of the discrete set C(n_loc), or spawned in
the closed sphere set B(ct, rd) where the drones see it at first sight).

Every piece of furniture is a list of yaw-rotated boxes in its own frame (origin at the centre of
its footprint on the floor, front facing local +x) plus named *hiding spots*: points on a surface
(floor, shelf, top) where a target box of the largest randomised size fits at any yaw. A
:class:`Layout` places pieces in a room and numbers their hiding spots 1..9 (set C).

:func:`free_space` maps where a drone's collision sphere fits, and :func:`reachable_spots` asks
whether a drone can fly from the start area to within reach of a target on each hiding spot; the
procedural layouts declare only spots that pass.

The MuJoCo model keeps one invisible collision box per furniture part (geom group 3) and draws
the static scene as a few merged meshes, one per colour (rendering cost is draw calls, not
pixels: see ``shared/notes/measurements.md``).
"""

from __future__ import annotations

import copy
import functools
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from acemsl.config import parse_room

__all__ = [
    "Box",
    "Furniture",
    "Placed",
    "HiddenSpot",
    "Layout",
    "FURNITURE",
    "make_layout",
    "base_layout",
    "procedural_layout",
    "reachable_spots",
    "free_space",
    "DRONE_COLOURS",
    "TARGET_MAX_EDGE",
]

TARGET_MAX_EDGE = 0.3  # upper end of lambda_target ~ U(0.2, 0.3) m, Table domainR

# Colours (RGBA). Walls are white like the curtains of the paper's test room.
WHITE = (0.92, 0.92, 0.90, 1.0)
FLOOR = (0.55, 0.50, 0.45, 1.0)
CEILING = (0.85, 0.85, 0.85, 1.0)
WOOD = (0.55, 0.36, 0.20, 1.0)
DARK_WOOD = (0.33, 0.22, 0.13, 1.0)
FABRIC = (0.25, 0.35, 0.55, 1.0)
CUSHION = (0.35, 0.45, 0.65, 1.0)
BEDDING = (0.80, 0.72, 0.60, 1.0)
METAL = (0.25, 0.25, 0.27, 1.0)
SHADE = (0.95, 0.85, 0.55, 1.0)
BLACK = (0.08, 0.08, 0.08, 1.0)

# Team colours: each drone's body is painted so that teammates stand out in every camera.
DRONE_COLOURS = [
    (0.90, 0.10, 0.10, 1.0),
    (0.10, 0.30, 0.95, 1.0),
    (0.10, 0.75, 0.15, 1.0),
    (0.95, 0.80, 0.05, 1.0),
    (0.85, 0.10, 0.85, 1.0),
    (0.05, 0.80, 0.85, 1.0),
    (0.95, 0.45, 0.05, 1.0),
    (0.45, 0.15, 0.70, 1.0),
]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in some frame, then rotated by ``yaw`` about z (world boxes only)."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    yaw: float = 0.0
    label: str = ""


@dataclass(frozen=True)
class Furniture:
    kind: str
    parts: tuple[Box, ...]
    spots: tuple[tuple[str, tuple[float, float, float]], ...] = ()  # (name, (x, y, surface z))
    footprint: tuple[float, float] = (0.0, 0.0)  # half extents in x, y (local frame)


def _b(cx, cy, cz0, cz1, hx, hy, rgba, label=""):
    """Box from x/y centre, z range and x/y half extents (local furniture frame)."""
    return Box((cx, cy, 0.5 * (cz0 + cz1)), (hx, hy, 0.5 * (cz1 - cz0)), rgba, 0.0, label)


def _legs(hx, hy, h, t, rgba, label):
    """Four square legs of side 2t at the corners of a (2hx x 2hy) footprint, height h."""
    return tuple(
        _b(sx * (hx - t), sy * (hy - t), 0.0, h, t, t, rgba, label)
        for sx in (-1, 1)
        for sy in (-1, 1)
    )


def desk() -> Furniture:
    """Writing desk 0.7 x 1.2 x 0.75 m with a monitor: open space under it and behind the monitor."""
    hx, hy, h = 0.35, 0.6, 0.75
    parts = (
        _b(0, 0, h - 0.03, h, hx, hy, WOOD, "desk top"),
        *_legs(hx, hy, h - 0.03, 0.025, DARK_WOOD, "desk leg"),
        _b(0.17, 0, h, h + 0.04, 0.08, 0.12, METAL, "monitor stand"),
        _b(0.17, 0, h + 0.04, h + 0.36, 0.02, 0.28, BLACK, "monitor"),
    )
    spots = (("under the desk", (0.0, 0.0, 0.0)), ("on the desk behind the monitor", (-0.14, 0.0, h)))
    return Furniture("desk", parts, spots, (hx, hy))


def table() -> Furniture:
    """Dining table 1.2 x 0.8 x 0.72 m on four legs."""
    hx, hy, h = 0.6, 0.4, 0.72
    parts = (_b(0, 0, h - 0.04, h, hx, hy, WOOD, "table top"), *_legs(hx, hy, h - 0.04, 0.03, DARK_WOOD, "table leg"))
    return Furniture("table", parts, (("under the table", (0.0, 0.0, 0.0)),), (hx, hy))


def sofa() -> Furniture:
    """Three-seat couch 0.85 x 1.8 m, seat 0.42 m, back 0.85 m; front +x, back towards -x."""
    hx, hy = 0.425, 0.9
    parts = (
        _b(0.05, 0, 0.0, 0.30, 0.375, 0.72, FABRIC, "couch base"),
        _b(0.07, 0, 0.30, 0.42, 0.35, 0.70, CUSHION, "couch cushion"),
        _b(-0.325, 0, 0.0, 0.85, 0.10, hy, FABRIC, "couch back"),
        _b(0.05, -0.81, 0.0, 0.60, 0.375, 0.09, FABRIC, "couch arm"),
        _b(0.05, 0.81, 0.0, 0.60, 0.375, 0.09, FABRIC, "couch arm"),
    )
    return Furniture("sofa", parts, (("behind the couch", (-hx - 0.27, 0.0, 0.0)),), (hx, hy))


def cupboard() -> Furniture:
    """Cupboard 0.6 x 1.0 x 1.8 m on 0.36 m legs: space below it and on top of it."""
    hx, hy, z0, h = 0.3, 0.5, 0.36, 1.8
    parts = (
        _b(0, 0, z0, h, hx, hy, WOOD, "cupboard body"),
        _b(hx + 0.005, 0, z0 + 0.05, h - 0.05, 0.005, 0.005, DARK_WOOD, "cupboard door gap"),
        *_legs(hx, hy, z0, 0.03, DARK_WOOD, "cupboard leg"),
    )
    spots = (("below the cupboard", (0.0, 0.0, 0.0)), ("above the cupboard", (0.0, 0.0, h)))
    return Furniture("cupboard", parts, spots, (hx, hy))


def lamp() -> Furniture:
    """Arc floor lamp: base and pole at the back, the shade hanging 0.6 m in front of it."""
    reach = 0.6
    parts = (
        _b(0, 0, 0.0, 0.04, 0.16, 0.16, METAL, "lamp base"),
        _b(0, 0, 0.04, 1.75, 0.015, 0.015, METAL, "lamp pole"),
        _b(reach / 2, 0, 1.72, 1.75, reach / 2, 0.015, METAL, "lamp arm"),
        _b(reach, 0, 1.35, 1.60, 0.18, 0.18, SHADE, "lamp shade"),
    )
    return Furniture("lamp", parts, (("below the lamp", (reach, 0.0, 0.0)),), (reach / 2 + 0.18, 0.18))


def bed() -> Furniture:
    """Single bed 2.0 x 1.4 m, frame on legs with 0.34 m clearance, headboard at local -x."""
    hx, hy = 1.0, 0.7
    parts = (
        _b(0, 0, 0.34, 0.44, hx, hy, DARK_WOOD, "bed frame"),
        _b(0.02, 0, 0.44, 0.64, hx - 0.04, hy - 0.03, BEDDING, "mattress"),
        _b(-hx + 0.03, 0, 0.0, 1.0, 0.03, hy, DARK_WOOD, "headboard"),
        *_legs(hx, hy, 0.34, 0.04, DARK_WOOD, "bed leg"),
    )
    return Furniture("bed", parts, (("under the bed", (0.25, 0.0, 0.0)),), (hx, hy))


def chair() -> Furniture:
    """Chair 0.45 x 0.45 m, seat 0.45 m, backrest to 0.9 m at local -x."""
    hx = hy = 0.225
    parts = (
        _b(0, 0, 0.42, 0.46, hx, hy, WOOD, "chair seat"),
        *_legs(hx, hy, 0.42, 0.02, DARK_WOOD, "chair leg"),
        _b(-hx + 0.02, 0, 0.46, 0.90, 0.02, hy, WOOD, "chair back"),
    )
    return Furniture("chair", parts, (), (hx, hy))


def bookcase() -> Furniture:
    """Open bookcase 0.46 x 0.8 x 1.6 m; the bottom shelf is a hiding spot."""
    hx, hy, h = 0.23, 0.4, 1.6
    shelves = tuple(_b(0, 0, z, z + 0.02, hx, hy - 0.02, WOOD, "shelf") for z in (0.06, 0.56, 1.06))
    parts = (
        _b(0, -hy + 0.01, 0.0, h, hx, 0.01, DARK_WOOD, "bookcase side"),
        _b(0, hy - 0.01, 0.0, h, hx, 0.01, DARK_WOOD, "bookcase side"),
        _b(0, 0, h - 0.02, h, hx, hy, DARK_WOOD, "bookcase top"),
        _b(-hx + 0.005, 0, 0.0, h, 0.005, hy, DARK_WOOD, "bookcase back"),
        *shelves,
    )
    return Furniture("bookcase", parts, (("on the bottom shelf of the bookcase", (0.01, 0.0, 0.08)),), (hx, hy))


FURNITURE = {f.__name__: f for f in (desk, table, sofa, cupboard, lamp, bed, chair, bookcase)}


@dataclass(frozen=True)
class Placed:
    furniture: Furniture
    x: float
    y: float
    yaw: float  # radians, local +x (front) -> world direction (cos yaw, sin yaw)

    def world_boxes(self) -> list[Box]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        out = []
        for p in self.furniture.parts:
            lx, ly, lz = p.center
            out.append(Box((self.x + c * lx - s * ly, self.y + s * lx + c * ly, lz), p.half, p.rgba, self.yaw, p.label))
        return out

    def world_spots(self) -> list[tuple[str, tuple[float, float, float]]]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return [(n, (self.x + c * lx - s * ly, self.y + s * lx + c * ly, lz)) for n, (lx, ly, lz) in self.furniture.spots]


@dataclass(frozen=True)
class HiddenSpot:
    """One element of the hidden set C: a point on a surface where the target box rests."""

    number: int
    name: str
    position: tuple[float, float, float]  # (x, y, surface z); the target's centre is z + edge / 2


@dataclass
class Layout:
    """A furnished room: pieces, hidden set C (numbered 1..), sphere set B(ct, rd), start area."""

    size: tuple[float, float, float]
    pieces: list[Placed]
    hidden: list[HiddenSpot]
    sphere_center: tuple[float, float, float]
    sphere_radius: float
    start_center: tuple[float, float, float]
    start_yaw: float = 0.0
    name: str = ""
    _boxes: list[Box] | None = field(default=None, repr=False)
    _arrays: tuple | None = field(default=None, repr=False)

    def room_boxes(self, thickness: float = 0.1) -> list[Box]:
        """Floor, ceiling and four walls as slabs just outside the room volume."""
        w, l, h = self.size
        t = thickness / 2
        return [
            Box((0, 0, -t), (w / 2 + 2 * t, l / 2 + 2 * t, t), FLOOR, 0.0, "floor"),
            Box((0, 0, h + t), (w / 2 + 2 * t, l / 2 + 2 * t, t), CEILING, 0.0, "ceiling"),
            Box((w / 2 + t, 0, h / 2), (t, l / 2 + 2 * t, h / 2), WHITE, 0.0, "wall"),
            Box((-w / 2 - t, 0, h / 2), (t, l / 2 + 2 * t, h / 2), WHITE, 0.0, "wall"),
            Box((0, l / 2 + t, h / 2), (w / 2, t, h / 2), WHITE, 0.0, "wall"),
            Box((0, -l / 2 - t, h / 2), (w / 2, t, h / 2), WHITE, 0.0, "wall"),
        ]

    def furniture_boxes(self) -> list[Box]:
        if self._boxes is None:
            self._boxes = [b for p in self.pieces for b in p.world_boxes()]
        return self._boxes

    def static_boxes(self) -> list[Box]:
        return self.room_boxes() + self.furniture_boxes()

    def cube_overlaps(self, pos, yaw: float, edge: float) -> bool:
        """Would a cube (a target) of ``edge`` at ``pos``, rotated by ``yaw``, overlap furniture,
        walls, floor or ceiling, or lie (partly) outside the room?"""
        x, y, z = (float(v) for v in pos)
        reach = edge / 2 * (abs(math.cos(yaw)) + abs(math.sin(yaw)))  # the rotated cube's half extent in x and y
        w, l, h = self.size
        if abs(x) + reach > w / 2 or abs(y) + reach > l / 2 or not edge / 2 <= z <= h - edge / 2:
            return True
        if self._arrays is None:
            self._arrays = boxes_to_arrays(self.static_boxes())
        return bool(box_overlaps(pos, np.full(3, edge / 2), yaw, *self._arrays).any())

    def spot_pieces(self) -> list[tuple[HiddenSpot, Placed]]:
        """Every hidden spot of C with the piece it belongs to (matched by its world position)."""
        out = []
        for spot in self.hidden:
            owner = next((p for p in self.pieces for _, xyz in p.world_spots()
                          if np.allclose(xyz, spot.position, atol=1e-9)), None)
            if owner is None:
                raise ValueError(f"layout {self.name}: hidden spot {spot.number} ({spot.name}) belongs to no piece")
            out.append((spot, owner))
        return out

    def start_positions(self, n: int, spacing: float = 0.65) -> np.ndarray:
        """Nominal start positions ci of n drones: rows of up to 4 across y, facing ``start_yaw``."""
        cx, cy, cz = self.start_center
        per_row = min(n, 4)
        out = []
        for i in range(n):
            row, col = divmod(i, 4)
            k = per_row if row < n // 4 else (n - 4 * row) or per_row
            y = cy + (col - (k - 1) / 2) * spacing
            x = cx + row * spacing * math.cos(self.start_yaw)
            out.append((x, y, cz))
        return np.asarray(out, dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# Geometry helpers (exact for yaw-only boxes), vectorised over boxes.


def boxes_to_arrays(boxes: list[Box]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c = np.array([b.center for b in boxes], dtype=np.float64).reshape(-1, 3)
    h = np.array([b.half for b in boxes], dtype=np.float64).reshape(-1, 3)
    y = np.array([b.yaw for b in boxes], dtype=np.float64).reshape(-1)
    return c, h, y


def box_overlaps(center, half, yaw, centers, halves, yaws, margin: float = 0.0) -> np.ndarray:
    """Do the yaw-rotated box (center, half, yaw) and each of many others overlap?

    Separating-axis test in the xy-plane (4 axes for two rectangles) plus a z-interval test; exact
    for boxes rotated only about z. ``margin`` inflates the single box.
    """
    center = np.asarray(center, dtype=np.float64)
    half = np.asarray(half, dtype=np.float64) + margin
    dz = np.abs(centers[:, 2] - center[2]) < (halves[:, 2] + half[2])
    d = centers[:, :2] - center[:2]
    a0 = np.array([[math.cos(yaw), math.sin(yaw)], [-math.sin(yaw), math.cos(yaw)]])  # 2 axes
    cb, sb = np.cos(yaws), np.sin(yaws)
    b0 = np.stack([np.stack([cb, sb], -1), np.stack([-sb, cb], -1)], 1)  # [M, 2, 2]
    sep = np.zeros(len(centers), dtype=bool)
    for k in range(2):  # axes of the single box
        ax = a0[k]
        ra = half[k]
        rb = halves[:, 0] * np.abs(b0[:, 0] @ ax) + halves[:, 1] * np.abs(b0[:, 1] @ ax)
        sep |= np.abs(d @ ax) > ra + rb
    for k in range(2):  # axes of the others
        ax = b0[:, k]  # [M, 2]
        ra = half[0] * np.abs(ax @ a0[0]) + half[1] * np.abs(ax @ a0[1])
        rb = halves[:, k]
        sep |= np.abs(np.einsum("ij,ij->i", d, ax)) > ra + rb
    return dz & ~sep


def spot_fits(layout_boxes, spot_xyz, edge: float = TARGET_MAX_EDGE, yaws=None, margin: float = 0.005) -> bool:
    """True when a target cube of ``edge`` rests at the spot without touching anything, at all ``yaws``."""
    c, h, y = layout_boxes
    yaws = np.linspace(0, math.pi / 2, 7) if yaws is None else yaws
    x, yy, z = spot_xyz
    center = (x, yy, z + edge / 2 + 2 * margin)
    half = (edge / 2, edge / 2, edge / 2)
    return not any(box_overlaps(center, half, float(a), c, h, y, margin).any() for a in yaws)


# ---------------------------------------------------------------------------------------------
# Free space: where a drone's collision sphere fits, and which points the start area connects to.

#: defaults of the free-space map shared by the approach check below and the search teacher
MAP_VOXEL = 0.1  # m, edge of the map's cubes
MAP_CLEARANCE = 0.14  # m, a drone's collision sphere (0.1 m, SimConfig.collision_radius) + 0.04 m
DRONE_RADIUS = 0.1  # m, SimConfig.collision_radius
#: a hiding spot counts as reachable when a connected free point lies this close to the target's centre:
#: the success distance (EnvConfig.reach_distance, 0.5 m) less 5 cm for the flight's tolerance
APPROACH_WITHIN = 0.45


def box_distances(points: np.ndarray, centers, halves, yaws) -> np.ndarray:
    """``[P, K]`` Euclidean distance from each point ``[P, 3]`` to each yaw-rotated box (0 inside)."""
    d = np.asarray(points, dtype=np.float64)[:, None, :] - centers[None]
    c, s = np.cos(yaws), np.sin(yaws)
    local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)
    gap = np.maximum(np.abs(local) - halves[None], 0.0)
    return np.sqrt((gap * gap).sum(-1))


def free_space(boxes: list[Box] | tuple, size, clearance: float = MAP_CLEARANCE,
               voxel: float = MAP_VOXEL) -> tuple[np.ndarray, np.ndarray]:
    """Voxel grid over the room's interior (cubes of ``voxel`` m from the corner ``lo`` = (-w/2,
    -l/2, 0)): True where the voxel's centre is farther than ``clearance`` from every box of
    ``boxes`` (a list of :class:`Box`, or the arrays of :func:`boxes_to_arrays`) and from the walls,
    floor and ceiling. Vectorised over each box's neighbourhood. Returns ``(free, lo)``.

    A straight move between two free centres at most ``voxel * sqrt(3)`` apart keeps at least
    ``sqrt(clearance^2 - 3 voxel^2 / 4)`` from everything (0.11 m at the defaults)."""
    centers, halves, yaws = boxes_to_arrays(boxes) if isinstance(boxes, list) else boxes
    size = np.asarray(size, dtype=np.float64)
    lo = np.array([-size[0] / 2, -size[1] / 2, 0.0])
    shape = np.maximum(np.ceil(size / voxel - 1e-9).astype(int), 1)
    axes = [lo[k] + (np.arange(shape[k]) + 0.5) * voxel for k in range(3)]
    free = np.ones(shape, dtype=bool)
    for k in range(3):  # walls, floor and ceiling
        hi = size[k] if k < 2 else size[2]
        bad = (axes[k] - lo[k] <= clearance) | (lo[k] + hi - axes[k] <= clearance)
        idx = [slice(None)] * 3
        idx[k] = bad
        free[tuple(idx)] = False
    for c, h, a in zip(centers, halves, yaws):
        ext = np.array([abs(math.cos(a)) * h[0] + abs(math.sin(a)) * h[1],
                        abs(math.sin(a)) * h[0] + abs(math.cos(a)) * h[1], h[2]]) + clearance
        i0 = np.clip(np.floor((c - ext - lo) / voxel - 0.5).astype(int), 0, shape)
        i1 = np.clip(np.ceil((c + ext - lo) / voxel + 0.5).astype(int), 0, shape)
        if np.any(i1 <= i0):
            continue
        px, py, pz = (axes[k][i0[k]:i1[k]] - c[k] for k in range(3))
        cs, sn = math.cos(a), math.sin(a)
        gx = np.maximum(np.abs(cs * px[:, None] + sn * py[None, :]) - h[0], 0.0)
        gy = np.maximum(np.abs(-sn * px[:, None] + cs * py[None, :]) - h[1], 0.0)
        gz = np.maximum(np.abs(pz) - h[2], 0.0)
        d2 = (gx * gx + gy * gy)[:, :, None] + (gz * gz)[None, None, :]
        free[i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]] &= d2 > clearance * clearance
    return free, lo


def connected(free: np.ndarray, seeds) -> np.ndarray:
    """The free voxels that a chain of 26-neighbour moves through free voxels links to any of
    ``seeds`` (``[S, 3]`` voxel indices; seeds that are not free link nothing)."""
    reached = np.zeros_like(free)
    seeds = np.atleast_2d(np.asarray(seeds, dtype=np.int64))
    reached[tuple(seeds.T)] = True
    reached &= free
    while True:
        grown = reached.copy()
        for k in range(3):  # dilation by the 3x3x3 cube, one axis at a time
            g = grown.copy()
            lo_, hi_ = [slice(None)] * 3, [slice(None)] * 3
            lo_[k], hi_[k] = slice(1, None), slice(None, -1)
            g[tuple(lo_)] |= grown[tuple(hi_)]
            g[tuple(hi_)] |= grown[tuple(lo_)]
            grown = g
        grown &= free
        if np.array_equal(grown, reached):
            return reached
        reached = grown


def nearest_voxel(free: np.ndarray, lo, voxel: float, point) -> np.ndarray:
    """Index ``[3]`` of the free voxel whose centre is nearest to ``point``."""
    ijk = np.argwhere(free)
    d = np.linalg.norm(lo + (ijk + 0.5) * voxel - np.asarray(point, dtype=np.float64), axis=1)
    return ijk[int(np.argmin(d))]


def spot_target_centres(position, edges=(0.2, TARGET_MAX_EDGE)) -> np.ndarray:
    """``[len(edges), 3]``: where a target of each edge resting on the spot has its centre."""
    x, y, z = position
    return np.array([[x, y, z + e / 2 + 0.005] for e in edges])


def approach_points(static, linked: np.ndarray, lo, voxel: float, target_centres, target_edge: float,
                    within: float = APPROACH_WITHIN, radius: float = DRONE_RADIUS, step: float = 0.04):
    """Where a drone can hover near a target: ``(points [M, 3], voxels [M, 3])``.

    The points lie on a ``step`` m lattice within ``within`` m of every one of ``target_centres``
    (``[T, 3]``: the centres of targets of several sizes on one spot), farther than ``radius`` +
    1 cm from every box of ``static`` (arrays of :func:`boxes_to_arrays`) and from a target cube
    of ``target_edge`` there at any yaw (its bounding cylinder); each is joined by a clear
    straight segment to a voxel of ``linked`` (a map of :func:`free_space` restricted to what
    the start area connects to), given in ``voxels``."""
    tc = np.atleast_2d(np.asarray(target_centres, dtype=np.float64))
    mid = tc.mean(0)
    n = int(math.ceil(within / step))
    g = np.arange(-n, n + 1) * step
    q = mid + np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    q = q[(np.linalg.norm(q[:, None] - tc[None], axis=-1) <= within).all(1)]
    none = np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    if not len(q):
        return none
    centers, halves, yaws = static
    near = box_distances(mid[None], centers, halves, yaws)[0] < within + radius + 0.5
    centers, halves, yaws = centers[near], halves[near], yaws[near]
    clear = radius + 0.01
    radial = np.maximum(np.linalg.norm(q[:, :2] - tc[-1, :2], axis=1) - target_edge / math.sqrt(2), 0.0)
    vertical = np.maximum(np.abs(q[:, 2] - tc[:, 2].mean()) - target_edge / 2 - np.ptp(tc[:, 2]) / 2, 0.0)
    ok = np.hypot(radial, vertical) > clear
    if len(centers):
        ok[ok] = box_distances(q[ok], centers, halves, yaws).min(1) > clear
    q = q[ok]
    if not len(q):
        return none
    # the linked voxel nearest to each point among the 27 around it, and a clear segment to it
    base = np.floor((q - lo) / voxel).astype(np.int64)
    offs = np.array(list(itertools.product((-1, 0, 1), repeat=3)), dtype=np.int64)
    cand = base[:, None] + offs[None]  # [Q, 27, 3]
    inside = ((cand >= 0) & (cand < np.asarray(linked.shape))).all(-1)
    cc = np.clip(cand, 0, np.asarray(linked.shape) - 1)
    good = inside & linked[cc[..., 0], cc[..., 1], cc[..., 2]]
    dist = np.where(good, np.linalg.norm(lo + (cc + 0.5) * voxel - q[:, None], axis=-1), np.inf)
    j = np.argmin(dist, axis=1)
    has = np.isfinite(dist[np.arange(len(q)), j])
    q, v = q[has], cc[np.arange(len(q)), j][has]
    if not len(q) or not len(centers):
        return q, v
    t = np.linspace(0.0, 1.0, 6)[None, :, None]
    seg = q[:, None] + (lo + (v + 0.5) * voxel - q)[:, None] * t  # [M, 6, 3]
    ok = box_distances(seg.reshape(-1, 3), centers, halves, yaws).min(1).reshape(len(q), -1).min(1) > radius + 0.005
    return q[ok], v[ok]


def start_voxels(layout: "Layout", free: np.ndarray, lo, voxel: float, n: int = 8) -> np.ndarray:
    """The free voxels nearest to the nominal starts of up to ``n`` drones: where flights begin."""
    return np.array([nearest_voxel(free, lo, voxel, p) for p in layout.start_positions(n)])


def reachable_spots(layout: "Layout", spots=None, within: float = APPROACH_WITHIN, clearance: float = MAP_CLEARANCE,
                    voxel: float = MAP_VOXEL, edges=(0.2, TARGET_MAX_EDGE)) -> list[bool]:
    """For each hiding spot (default: the layout's hidden set C; else ``(name, xyz)`` pairs): can a
    drone fly from the start area to a point within ``within`` m of the centre of a target of every
    edge of ``edges`` resting there (one point for all of them), its collision sphere touching
    neither the room, the furniture nor the target? The way there runs through the free-space map
    of :func:`free_space` (``clearance``, ``voxel``), the last stretch is checked against the boxes
    themselves (:func:`approach_points`). The search teacher takes its reach points from the same
    functions, so it has one for every spot that passes.

    The continuous form of the question (points sampled in the ball, MuJoCo's collision test) is
    ``experiments/probes/hidden_reach.py``."""
    static = boxes_to_arrays(layout.static_boxes())
    free, lo = free_space(static, layout.size, clearance, voxel)
    linked = connected(free, start_voxels(layout, free, lo, voxel))
    positions = [s.position for s in layout.hidden] if spots is None else [xyz for _, xyz in spots]
    return [len(approach_points(static, linked, lo, voxel, spot_target_centres(xyz, edges), max(edges), within)[0]) > 0
            for xyz in positions]


# ---------------------------------------------------------------------------------------------
# Layouts


def base_layout() -> Layout:
    """The 5x5x3 m base environment (our reading of the paper's Fig. 1), with nine hidden spots.

    The drones start near the wall at x = -2.5 and face +x. Hidden set C, numbered as in Fig. 1's
    spirit: 1 under the desk, 2 behind the couch, 3 below the cupboard, 4 below the lamp, 5 above
    the cupboard (the paper's five), 6 under the table, 7 under the bed, 8 on the desk behind the
    monitor, 9 on the bottom shelf of the bookcase. B is a 0.5 m sphere in plain view, 2.4 m
    in front of the start.
    """
    pi = math.pi
    P = Placed
    pieces = [
        P(desk(), 2.13, 0.6, pi),  # against the far wall, front facing the room
        P(chair(), 1.5, 0.6, 0.0),
        P(sofa(), 1.0, -0.95, pi),  # faces the start area, its back towards the far wall
        P(cupboard(), 1.95, -2.18, pi / 2),  # against the right wall
        P(lamp(), 2.27, 2.27, 1.25 * pi),  # far-left corner, shade over the floor
        P(table(), -0.7, -1.93, 0.0),
        P(bed(), 0.4, 1.78, pi),  # along the left wall, headboard at the far end
        P(bookcase(), 0.75, -2.26, pi / 2),
    ]
    order = [
        "under the desk",
        "behind the couch",
        "below the cupboard",
        "below the lamp",
        "above the cupboard",
        "under the table",
        "under the bed",
        "on the desk behind the monitor",
        "on the bottom shelf of the bookcase",
    ]
    spots = {n: xyz for p in pieces for n, xyz in p.world_spots()}
    hidden = [HiddenSpot(i + 1, n, spots[n]) for i, n in enumerate(order)]
    return Layout((5.0, 5.0, 3.0), pieces, hidden, (0.4, 0.0, 1.3), 0.5, (-1.95, 0.0, 1.0), 0.0, "base-5x5x3")


def procedural_layout(size: tuple[float, float, float], seed: int = 0, n_loc: int = 9) -> Layout:
    """A seeded furnished room of any size, its start area and the view from it to B kept free.

    Every piece type appears at least once: the bed, couch, desk with its chair, table, cupboard,
    bookcase and lamp, placed in that order, the big ones first. Desk, cupboard, bookcase and bed
    stand against a wall (the bed by its headboard or its long side), the lamp in a corner or by a wall,
    its shade over the floor, the couch and the table in the open (the couch with room behind it), the chair at
    the desk. Bigger rooms get more pieces (about one per 3 m^2; another desk brings another
    chair). Pieces keep 0.45 m from each other so that drones can pass; a piece that does not fit
    after some draws is shortened along its long side (to 85 %, then 70 %, the last draws with
    0.35 m of clearance), and a room where one still does not fit is drawn again from the same
    generator. The hidden set C takes up to ``n_loc`` spots, spread over different pieces, each
    one where the largest target fits at any yaw (:func:`spot_fits`) and that a drone can reach
    from the start area (:func:`reachable_spots`).

    Seed 0 of a size other than the base room's is the room of the paper's Table tests as the
    first version of this generator drew it (:func:`_first_procedural_layout`), kept as it was.
    """
    size = tuple(float(v) for v in size)
    if seed == 0:
        return _first_procedural_layout(size, 0, n_loc)
    rng = np.random.default_rng(seed)
    for _ in range(30):
        layout = _furnish(size, rng, seed)
        if layout is not None:
            break
    else:
        raise RuntimeError(f"procedural_layout: no room {size} with every piece type for seed {seed}")
    static = boxes_to_arrays(layout.static_boxes())
    cand = [(n, xyz) for p in layout.pieces for n, xyz in p.world_spots()]
    cand = [c for c in cand if spot_fits(static, c[1])]
    cand = [c for c, ok in zip(cand, reachable_spots(layout, cand)) if ok]
    order = rng.permutation(len(cand))
    chosen, seen = [], set()
    for i in order:  # distinct names first, then fill up
        if cand[i][0] not in seen:
            chosen.append(int(i))
            seen.add(cand[i][0])
    chosen += [int(i) for i in order if int(i) not in chosen]
    layout.hidden = [HiddenSpot(k + 1, *cand[i]) for k, i in enumerate(chosen[:n_loc])]
    return layout


_PIECE_ORDER = ("bed", "sofa", "desk", "table", "cupboard", "bookcase", "lamp")
_EXTRA_SHARE = (0.05, 0.1, 0.15, 0.2, 0.15, 0.2, 0.15)  # the extra pieces of bigger rooms, by _PIECE_ORDER
_WALL_PIECES = {"desk", "cupboard", "bookcase", "bed"}
_SHRINKABLE = {"bed", "sofa", "table", "desk", "cupboard", "bookcase"}


def shortened(f: Furniture, s: float) -> Furniture:
    """The piece ``f`` with its long side (the longer footprint axis) scaled by ``s``: parts, spots
    and footprint; heights and the short side stay."""
    k = 0 if f.footprint[0] >= f.footprint[1] else 1
    def sc(v):
        v = list(v)
        v[k] *= s
        return tuple(v)
    parts = tuple(Box(sc(p.center), sc(p.half), p.rgba, p.yaw, p.label) for p in f.parts)
    return Furniture(f.kind, parts, tuple((n, sc(xyz)) for n, xyz in f.spots), sc(f.footprint))


def _extent(f: Furniture, yaw: float) -> tuple[float, float, float, float]:
    """World-frame x and y bounds (xmin, xmax, ymin, ymax) of the piece placed at the origin."""
    xs, ys = [], []
    for b in Placed(f, 0.0, 0.0, yaw).world_boxes():
        c, s = abs(math.cos(b.yaw)), abs(math.sin(b.yaw))
        ex, ey = b.half[0] * c + b.half[1] * s, b.half[0] * s + b.half[1] * c
        xs += [b.center[0] - ex, b.center[0] + ex]
        ys += [b.center[1] - ey, b.center[1] + ey]
    return min(xs), max(xs), min(ys), max(ys)


def _draw_placement(f: Furniture, rng: np.random.Generator, size) -> Placed:
    """One candidate placement of ``f`` by its kind's habit (see :func:`procedural_layout`)."""
    w, l, _ = size
    gap = 0.02
    kind = f.kind
    if kind == "lamp" and rng.random() < 0.5:  # a corner, the shade hanging towards the room's centre
        sx, sy = rng.choice([-1.0, 1.0]), rng.choice([-1.0, 1.0])
        yaw = math.atan2(-sy, -sx) + rng.uniform(-0.2, 0.2)
        x0, x1, y0, y1 = _extent(f, yaw)
        x = w / 2 - gap - x1 if sx > 0 else -w / 2 + gap - x0
        y = l / 2 - gap - y1 if sy > 0 else -l / 2 + gap - y0
        return Placed(f, float(x), float(y), float(yaw))
    if kind in _WALL_PIECES or kind == "lamp" or (kind == "table" and rng.random() < 0.5):
        side = int(rng.integers(4))
        nx, ny = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][side]  # outward normal of the wall
        yaw = math.atan2(-ny, -nx)  # front into the room
        if kind == "bed" and rng.random() < 0.4:
            yaw += rng.choice([-0.5, 0.5]) * math.pi  # long side along the wall
        x0, x1, y0, y1 = _extent(f, yaw)
        if nx:
            x = w / 2 - gap - x1 if nx > 0 else -w / 2 + gap - x0
            y = rng.uniform(-l / 2 + gap - y0, l / 2 - gap - y1)
        else:
            y = l / 2 - gap - y1 if ny > 0 else -l / 2 + gap - y0
            x = rng.uniform(-w / 2 + gap - x0, w / 2 - gap - x1)
        return Placed(f, float(x), float(y), float(yaw))
    # in the open: couch, table
    yaw = float(rng.integers(4)) * math.pi / 2 + rng.uniform(-0.25, 0.25)
    x0, x1, y0, y1 = _extent(f, yaw)
    x = rng.uniform(-w / 2 + 0.3 - x0, w / 2 - 0.3 - x1)
    y = rng.uniform(-l / 2 + 0.3 - y0, l / 2 - 0.3 - y1)
    return Placed(f, float(x), float(y), float(yaw))


def _chair_at(desk_or_table: Placed, chair: Furniture, rng: np.random.Generator) -> Placed:
    """A chair facing the desk from its front (or a table from one of its four sides)."""
    f = desk_or_table.furniture
    if f.kind == "desk":
        side = 0.0
    else:
        side = float(rng.integers(4)) * math.pi / 2
    yaw = desk_or_table.yaw + side
    reach = (f.footprint[0] if side in (0.0, math.pi) else f.footprint[1]) + 0.05
    reach = f.footprint[0] + 0.05 if f.kind == "desk" else reach
    off = rng.uniform(-0.2, 0.2) if f.kind == "desk" else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    x = desk_or_table.x + c * reach - s * off
    y = desk_or_table.y + s * reach + c * off
    return Placed(chair, float(x), float(y), float(yaw + math.pi))


def _furnish(size, rng: np.random.Generator, seed: int) -> Layout | None:
    """Pieces for one procedural room (None when a piece type does not fit: draw the room again)."""
    w, l, h = size
    start = (-w / 2 + 0.55, 0.0, 1.0)
    view = min(2.4, w - 2.0)
    ct = (start[0] + view, 0.0, 1.3)
    rd = 0.5
    keep = _KeepFree(size, start, ct, rd)
    n_pieces = max(len(_PIECE_ORDER) + 1, int(w * l / 3.0))
    extras = list(rng.choice(_PIECE_ORDER, size=max(0, n_pieces - len(_PIECE_ORDER) - 1), p=_EXTRA_SHARE))
    pieces: list[Placed] = []
    boxes: list[Box] = []

    def place(kind: str, tries: int, required: bool) -> Placed | None:
        """Draw placements of ``kind`` until one fits (a desk together with its chair)."""
        base = FURNITURE[kind]()
        chair = FURNITURE["chair"]()
        stages = [(1.0, 0.45)] + ([(0.85, 0.45), (0.7, 0.35)] if required and kind in _SHRINKABLE else
                                  [(1.0, 0.35)] if required else [])
        for scale, clearance in stages:
            f = base if scale == 1.0 else shortened(base, scale)
            for _ in range(tries):
                cand = _draw_placement(f, rng, size)
                if not keep.ok(cand, boxes, clearance):
                    continue
                new = [cand]
                if kind == "desk":
                    seat = _chair_at(cand, chair, rng)
                    if not (keep.ok(seat, boxes, clearance) and keep.ok(seat, cand.world_boxes(), 0.03)):
                        continue
                    new.append(seat)
                for p in new:
                    pieces.append(p)
                    boxes.extend(p.world_boxes())
                return cand
        return None

    for kind in _PIECE_ORDER:
        if place(kind, 150, True) is None:
            return None
    for kind in extras:
        place(str(kind), 30, False)
    return Layout(size, pieces, [], ct, rd, start, 0.0, f"procedural-{w:g}x{l:g}x{h:g}-seed{seed}")


class _KeepFree:
    """Where a procedural piece may stand: inside the room, clear of the start area, of the lane
    from the start to B and of B itself, and ``clearance`` m from the pieces already placed."""

    def __init__(self, size, start, ct, rd):
        self.size, self.start, self.ct, self.rd = size, start, np.asarray(ct, dtype=np.float64), rd
        # the start area (rows of up to 4 drones across y, 0.65 m apart) and the lane to B
        w, l, _ = size
        x0 = -w / 2
        self.zones = boxes_to_arrays([
            Box((0.5 * (x0 + start[0] + 1.1), 0.0, 1.5), (0.5 * (start[0] + 1.1 - x0), 1.7, 1.5), WHITE),
            Box((0.5 * (x0 + ct[0]), 0.0, 1.5), (0.5 * (ct[0] - x0), 0.9, 1.5), WHITE),
        ])

    def ok(self, p: Placed, placed: list[Box], clearance: float) -> bool:
        w, l, _ = self.size
        boxes = p.world_boxes()
        for b in boxes:
            c, s = abs(math.cos(b.yaw)), abs(math.sin(b.yaw))
            ex, ey = b.half[0] * c + b.half[1] * s, b.half[0] * s + b.half[1] * c
            if abs(b.center[0]) + ex > w / 2 - 0.01 or abs(b.center[1]) + ey > l / 2 - 0.01:
                return False
        c, hh, yy = boxes_to_arrays(boxes)
        if (box_distances(self.ct[None], c, hh, yy) < self.rd + 0.3).any():
            return False
        for b in boxes:
            if box_overlaps(b.center, b.half, b.yaw, *self.zones).any():
                return False
        if placed:
            pc, ph, py = boxes_to_arrays(placed)
            for b in boxes:
                if box_overlaps(b.center, b.half, b.yaw, pc, ph, py, margin=clearance).any():
                    return False
        return True


def _first_procedural_layout(size: tuple[float, float, float], seed: int = 0, n_loc: int = 9) -> Layout:
    """The first procedural generator, kept for the rooms of Table tests (seed 0 at 8x8x3 and
    10x10x3): pieces along the walls and in the open, the start area kept free, pieces 0.45 m apart;
    a piece with no free place after 200 draws is left out.
    """
    rng = np.random.default_rng(seed)
    w, l, h = size
    start = (-w / 2 + 0.55, 0.0, 1.0)
    view = min(2.4, w - 2.0)
    ct = (start[0] + view, 0.0, 1.3)
    rd = 0.5
    kinds = ["desk", "sofa", "cupboard", "lamp", "table", "bed", "bookcase", "chair"]
    n_pieces = max(len(kinds), int(w * l / 3.0))
    kinds = kinds + list(rng.choice(kinds[:7], size=n_pieces - len(kinds)))
    against_wall = {"desk", "cupboard", "bed", "bookcase", "lamp"}
    pieces: list[Placed] = []
    placed_boxes: list[Box] = []
    for kind in kinds:
        f = FURNITURE[kind]()
        for _ in range(200):
            if kind in against_wall:
                side = rng.integers(4)
                yaw_out = [0.0, math.pi / 2, math.pi, -math.pi / 2][side]  # wall normal direction
                yaw = yaw_out + math.pi  # front faces into the room
                depth = f.footprint[0] + 0.02 + (0.25 if kind == "lamp" else 0.0)
                along = rng.uniform(-1, 1) * ((l if side in (0, 2) else w) / 2 - f.footprint[1] - 0.1)
                nx, ny = math.cos(yaw_out), math.sin(yaw_out)
                dist = (w / 2 if side in (0, 2) else l / 2) - depth
                x, y = nx * dist - ny * along, ny * dist + nx * along
                if kind == "lamp":
                    x, y = x - nx * 0.0, y - ny * 0.0
            else:
                yaw = float(rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]) + rng.uniform(-0.3, 0.3))
                x = rng.uniform(-w / 2 + 1.0, w / 2 - 1.0)
                y = rng.uniform(-l / 2 + 1.0, l / 2 - 1.0)
            cand = Placed(f, float(x), float(y), float(yaw))
            if _placement_ok(cand, placed_boxes, size, start, ct, rd):
                pieces.append(cand)
                placed_boxes.extend(cand.world_boxes())
                break
    layout = Layout(size, pieces, [], ct, rd, start, 0.0, f"procedural-{w:g}x{l:g}x{h:g}-seed{seed}")
    arrays = boxes_to_arrays(layout.static_boxes())
    cand_spots = [(n, xyz) for p in pieces for n, xyz in p.world_spots()]
    valid = [(n, xyz) for n, xyz in cand_spots if spot_fits(arrays, xyz)]
    rng.shuffle(valid)
    # prefer distinct names first, then fill up
    chosen, seen = [], set()
    for n, xyz in valid:
        if n not in seen:
            chosen.append((n, xyz))
            seen.add(n)
    for n, xyz in valid:
        if (n, xyz) not in chosen and len(chosen) < n_loc:
            chosen.append((n, xyz))
    layout.hidden = [HiddenSpot(i + 1, n, xyz) for i, (n, xyz) in enumerate(chosen[:n_loc])]
    return layout


def _placement_ok(p: Placed, placed: list[Box], size, start, ct, rd) -> bool:
    w, l, _ = size
    boxes = p.world_boxes()
    c, hh, yy = boxes_to_arrays(boxes)
    # inside the room
    for b in boxes:
        cy, sy = abs(math.cos(b.yaw)), abs(math.sin(b.yaw))
        ex = b.half[0] * cy + b.half[1] * sy
        ey = b.half[0] * sy + b.half[1] * cy
        if abs(b.center[0]) + ex > w / 2 - 0.01 or abs(b.center[1]) + ey > l / 2 - 0.01:
            return False
    # keep the start area (1.6 m deep strip along the start wall) and the sphere B free
    if np.any(c[:, 0] - np.abs(hh[:, 0]) - np.abs(hh[:, 1]) < start[0] + 1.1):
        return False
    if np.any(np.linalg.norm(c - np.asarray(ct), axis=1) < rd + 0.3 + np.linalg.norm(hh, axis=1)):
        return False
    if placed:
        pc, ph, py = boxes_to_arrays(placed)
        for b in boxes:
            if box_overlaps(b.center, b.half, b.yaw, pc, ph, py, margin=0.45).any():
                return False
    return True


@functools.lru_cache(maxsize=256)
def _layout_of(size: tuple[float, float, float], seed: int) -> Layout:
    """The layout of a size and seed, drawn once per process (a procedural room takes about a second)."""
    if size == (5.0, 5.0, 3.0) and seed == 0:
        return base_layout()
    return procedural_layout(size, seed)


def make_layout(room: str | tuple[float, float, float] = "5x5x3", seed: int = 0,
                sphere_radius: float | None = None) -> Layout:
    """The base layout for 5x5x3, else a seeded procedural layout of that size; ``sphere_radius``
    replaces the radius rd of the layout's sphere set B."""
    size = parse_room(room) if isinstance(room, str) else tuple(float(v) for v in room)
    layout = copy.deepcopy(_layout_of(tuple(size), int(seed)))
    if sphere_radius is not None:
        layout.sphere_radius = float(sphere_radius)
    return layout
