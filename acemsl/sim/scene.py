"""Room, furniture library, hidden-location set C, sphere set B, and the MuJoCo model.

Paper: "Environment Setup" (Fig. 1: a 5x5x3 m room with sofa, bed, tables, a cupboard and a lamp;
a target box hidden at one of the numbered locations of the discrete set C(n_loc), or spawned in
the closed sphere set B(ct, rd) where the drones see it at first sight).

Every piece of furniture is a list of yaw-rotated boxes in its own frame (origin at the centre of
its footprint on the floor, front facing local +x) plus named *hiding spots*: points on a surface
(floor, shelf, top) where a target box of the largest randomised size fits at any yaw. A
:class:`Layout` places pieces in a room and numbers their hiding spots 1..9 (set C).

The MuJoCo model keeps one invisible collision box per furniture part (geom group 3) and draws
the static scene as a few merged meshes, one per colour (rendering cost is draw calls, not
pixels: see ``shared/notes/measurements.md``).
"""

from __future__ import annotations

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
    """A seeded furnished room of any size: pieces along the walls and in the open, start area kept free.

    Every piece type appears at least once; bigger rooms get more pieces (about one per 3 m^2).
    Pieces keep 0.45 m of clearance from each other so that drones can pass; the hidden set C
    takes up to ``n_loc`` valid spots, spread over different pieces.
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


def make_layout(room: str | tuple[float, float, float] = "5x5x3", seed: int = 0,
                sphere_radius: float | None = None) -> Layout:
    """The base layout for 5x5x3, else a seeded procedural layout of that size; ``sphere_radius``
    replaces the radius rd of the layout's sphere set B."""
    size = parse_room(room) if isinstance(room, str) else tuple(float(v) for v in room)
    if tuple(size) == (5.0, 5.0, 3.0) and seed == 0:
        layout = base_layout()
    else:
        layout = procedural_layout(size, seed)  # type: ignore[arg-type]
    if sphere_radius is not None:
        layout.sphere_radius = float(sphere_radius)
    return layout
