"""Per-episode appearance of the room: surface colours and textures, the target's tint, the lights.

An extension (not in the paper), configured by :class:`acemsl.config.AppearanceRandomiseConfig`
(``SimConfig.randomise.appearance``, every setting off by default). :class:`Appearance` draws the
parameters of new episodes from the world's generator (``World.reset`` calls it after every draw of
the paper's Table domainR) and writes them into each environment's own copy of the model, where
the renderer reads them (``mjv_updateScene`` per environment): ``geom_rgba`` and ``geom_matid`` of
the static scene's visual geoms (``SceneIndex.surface_geom``), ``mat_texrepeat`` of the texture
bank's materials, the target's ``geom_rgba``, and ``light_dir``, ``light_diffuse``,
``light_ambient``. Nothing else changes: no geom is added, the renderer's one ``MjrContext`` holds
the bank's textures from the template.

Surfaces: one per kind (walls, floor, ceiling, furniture) and colour of the static scene
(``SceneIndex.surface_kind``, ``surface_rgba``); every geom of a surface gets the same draw.

The texture bank (:func:`texture_bank`): ``VARIANTS`` procedural textures per family, made with
numpy from a fixed seed (the same bank in every process), ``TEXTURE_SIZE`` px square, periodic
(seamless when repeated), each with its physical period in metres. The meshes carry texture
coordinates in metres (``acemsl.sim.model.planar_texcoords``), so a texture repeats every
``period * scale`` metres whatever the face. A texture is multiplied by the surface's colour
(MuJoCo multiplies a material's texture by the geom's ``rgba``): the four training families are
patterns of light and dark close to white; the wide and the held-out families carry colours and
strong contrast of their own. Families :data:`TRAINING_TEXTURE_FAMILIES` are meant for training (``"training"``),
with :data:`WIDE_TEXTURE_FAMILIES` too for ``"training-wide"`` (strong contrast and colour);
:data:`HELD_OUT_TEXTURE_FAMILIES` are for the robustness table only.

The target: its six tag faces share one cube texture (black cells on white), so a tint colours
the white of the tags and their margins alike, as a tag printed on coloured paper; the black
cells stay black.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import get_args

import mujoco
import numpy as np

from acemsl.config import (TRAINING_APPEARANCE, TRAINING_APPEARANCE_WIDE, TRAINING_TEXTURE_FAMILIES, WIDE_TEXTURE_FAMILIES,
                           AppearanceRandomiseConfig, TextureFamily)
from acemsl.sim.model import CATEGORY, SceneIndex

__all__ = ["Appearance", "Texture", "texture_bank", "texture_images", "make_appearance", "TEXTURE_SIZE", "VARIANTS",
           "TRAINING_TEXTURE_FAMILIES", "WIDE_TEXTURE_FAMILIES", "HELD_OUT_TEXTURE_FAMILIES", "TRAINING_APPEARANCE",
           "TRAINING_APPEARANCE_WIDE", "HELD_OUT_APPEARANCE",
           "rgb_to_hsv", "hsv_to_rgb", "SCALE_DRAWS", "N_TEXTURES"]

TEXTURE_SIZE = 128  # px, square
VARIANTS = 3  # textures per family
TEXTURE_SEED = 0x61707065  # the bank's fixed seed
HELD_OUT_TEXTURE_FAMILIES = ("brick", "marble", "stripes", "terrazzo")
ALL_FAMILIES: tuple[str, ...] = get_args(TextureFamily)
assert set(ALL_FAMILIES) == set(TRAINING_TEXTURE_FAMILIES) | set(WIDE_TEXTURE_FAMILIES) | set(HELD_OUT_TEXTURE_FAMILIES)
N_TEXTURES = VARIANTS * len(ALL_FAMILIES)
#: Texture-scale draws per episode and environment: one per texture of the first eight families;
#: texture ``i`` of the bank uses draw ``i % SCALE_DRAWS``, so that the families added after them
#: leave every episode's draws (and the tables made before) as they were.
SCALE_DRAWS = VARIANTS * 8


#: Beyond :data:`TRAINING_APPEARANCE`: every band starts where the training band ends, the
#: textures come from families training never draws, every surface is textured.
HELD_OUT_APPEARANCE: dict = {
    "hue_shift_deg": (25.0, 90.0),
    "saturation_stops": (0.5, 1.0),
    "value_stops": (0.4, 0.8),
    "texture": 1.0,
    "texture_families": HELD_OUT_TEXTURE_FAMILIES,
    "texture_scale_stops": (0.5, 1.0),
    "target_saturation": (0.25, 0.5),
    "target_value": (0.7, 0.85),
    "light_yaw_deg": (45.0, 180.0),
    "light_elevation_deg": (15.0, 30.0),
    "light_warmth_stops": (0.4, 0.8),
    "light_intensity_stops": (0.3, 0.6),
}

_LUMA = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709: the light colour's luminance stays that of white
_ELEVATION = (math.radians(10.0), math.radians(90.0))  # below the horizon


# ---------------------------------------------------------------------------------------------
# colours


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """``[..., 3]`` RGB in [0, 1] -> HSV, hue in [0, 1)."""
    rgb = np.asarray(rgb, np.float64)
    mx, mn = rgb.max(-1), rgb.min(-1)
    d = mx - mn
    r, g, b = np.moveaxis(rgb, -1, 0)
    safe = np.where(d > 0, d, 1.0)
    h = np.where(mx == r, (g - b) / safe, np.where(mx == g, 2.0 + (b - r) / safe, 4.0 + (r - g) / safe))
    h = np.where(d > 0, (h / 6.0) % 1.0, 0.0)
    s = np.where(mx > 0, d / np.where(mx > 0, mx, 1.0), 0.0)
    return np.stack([h, s, mx], -1)


def hsv_to_rgb(hsv: np.ndarray) -> np.ndarray:
    """``[..., 3]`` HSV (hue in [0, 1)) -> RGB in [0, 1]."""
    h, s, v = np.moveaxis(np.asarray(hsv, np.float64), -1, 0)
    k = (np.array([5.0, 3.0, 1.0]) + 6.0 * h[..., None]) % 6.0
    return v[..., None] - (v * s)[..., None] * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)


# ---------------------------------------------------------------------------------------------
# the texture bank


@dataclass(frozen=True)
class Texture:
    name: str  # "<family><variant>", also the texture's and its material's name in the model
    family: str
    variant: int
    period: float  # metres covered by the image
    image: np.ndarray  # [TEXTURE_SIZE, TEXTURE_SIZE, 3] uint8 RGB


def _grid(S: int) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates in [0, 1) of the texel centres: u along the columns, v along the rows."""
    t = (np.arange(S) + 0.5) / S
    return np.meshgrid(t, t)  # (u, v), each [S, S]


def _noise(rng: np.random.Generator, S: int, cu: float, cv: float | None = None) -> np.ndarray:
    """Periodic Gaussian noise ``[S, S]`` (zero mean, unit std): white noise low-passed in the Fourier
    domain with a Gaussian of ``cu`` cycles per image along u and ``cv`` along v."""
    cv = cu if cv is None else cv
    f = np.fft.fftfreq(S) * S
    fu, fv = np.meshgrid(f, f)
    x = np.fft.ifft2(np.fft.fft2(rng.standard_normal((S, S))) * np.exp(-0.5 * ((fu / cu) ** 2 + (fv / cv) ** 2))).real
    return (x - x.mean()) / max(x.std(), 1e-12)


def _cells(coord: np.ndarray, n: int, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Index of the cell of ``n`` per period that each coordinate lies in, and whether it lies in the
    joint (a band of ``gap`` of a cell's width centred on the cells' boundaries)."""
    x = coord * n
    frac = x % 1.0
    return np.floor(x).astype(np.int64) % n, (frac < gap / 2) | (frac > 1 - gap / 2)


def _wood(rng, S, variant):
    u, v = _grid(S)
    planks = (4, 6, 8)[variant]
    row, seam = _cells(v, planks, 0.04)
    shift = rng.random(planks)  # each plank's end joint and grain phase
    col, joint = _cells((u + shift[row]) % 1.0, 1, 0.012)
    warp = _noise(rng, S, 2.0, 6.0)
    rings = np.sin(2 * np.pi * ((3, 3, 2)[variant] * planks * v + 0.35 * warp + 7.0 * shift[row]))
    fibres = _noise(rng, S, 3.0, S / 4)  # long along u, fine across
    lum = 0.86 + 0.07 * (rng.random(planks)[row] - 0.5) + 0.06 * rings + 0.035 * fibres
    lum = np.where(seam | joint, 0.55, lum)
    return lum, (1.0, 0.96, 0.9)


def _fabric(rng, S, variant):
    u, v = _grid(S)
    n = (32, 32, 16)[variant]
    i, j = np.floor(u * n).astype(np.int64), np.floor(v * n).astype(np.int64)
    fu, fv = (u * n) % 1.0, (v * n) % 1.0
    over = ((i + j) % 2 == 0) if variant == 0 else ((i + j) % 4 < 2) if variant == 1 else ((i // 2 + j // 2) % 2 == 0)
    thread = np.where(over, np.sin(np.pi * fv), np.sin(np.pi * fu)) ** 0.5  # the visible thread's rounded profile
    lum = 0.72 + 0.2 * thread + 0.04 * _noise(rng, S, 6.0) + 0.03 * _noise(rng, S, S / 3)
    return lum, (1.0, 1.0, 1.0)


def _paint(rng, S, variant):
    coarse = _noise(rng, S, (3.0, 6.0, 4.0)[variant])
    fine = _noise(rng, S, (S / 4, S / 3, S / 6)[variant])
    amp = (0.025, 0.03, 0.05)[variant]
    lum = 0.92 + amp * coarse + (0.02, 0.045, 0.04)[variant] * fine
    if variant == 2:  # plaster: raised blobs
        lum += 0.05 * (_noise(rng, S, 10.0) > 0.8)
    return lum, (1.0, 1.0, 1.0)


def _tiles(rng, S, variant):
    u, v = _grid(S)
    n = (2, 4, 4)[variant]
    row, hjoint = _cells(v, n if variant < 2 else 2 * n, 0.05 if variant < 2 else 0.1)
    off = 0.5 * (row % 2) / n if variant == 2 else 0.0  # running bond of oblong tiles
    col, vjoint = _cells((u + off) % 1.0, n, 0.05)
    tone = rng.random((2 * n, n))
    lum = 0.9 + 0.06 * (tone[row, col] - 0.5) + 0.015 * _noise(rng, S, S / 4)
    lum = np.where(hjoint | vjoint, 0.62, lum)
    return lum, (1.0, 1.0, 1.0)


def _brick(rng, S, variant):
    u, v = _grid(S)
    rows, per = (8, 10, 6)[variant], (3, 4, 2)[variant]
    row, hjoint = _cells(v, rows, 0.14)
    col, vjoint = _cells((u + 0.5 * (row % 2) / per) % 1.0, per, 0.06)
    base = np.array([(0.95, 0.55, 0.42), (0.98, 0.85, 0.6), (0.8, 0.8, 0.82)])[variant]
    tone = 0.8 + 0.3 * rng.random((rows, per))
    rgb = base * (tone[row, col] * (1 + 0.05 * _noise(rng, S, S / 5)))[..., None]
    rgb = np.where((hjoint | vjoint)[..., None], (0.9, 0.9, 0.88), rgb)
    return rgb, None


def _marble(rng, S, variant):
    u, v = _grid(S)
    turb = _noise(rng, S, 3.0) + 0.5 * _noise(rng, S, 8.0)
    veins = np.abs(np.sin(np.pi * ((1 + variant) * (u + v) + 0.6 * turb))) ** (6 + 4 * variant)
    cloud = 0.04 * _noise(rng, S, 5.0)
    if variant == 1:  # dark stone, light veins
        lum = 0.35 + cloud + 0.55 * veins
        return lum, (0.9, 0.95, 1.0)
    lum = 0.97 + cloud - 0.45 * veins
    return lum, ((1.0, 1.0, 1.0), None, (0.85, 1.0, 0.9))[variant]


def _stripes(rng, S, variant):
    u, v = _grid(S)
    if variant == 0:  # pinstripes
        lum = np.where((u * 16) % 1.0 < 0.12, 0.6, 0.95)
        return lum, (1.0, 1.0, 1.0)
    if variant == 1:  # wide two-tone stripes
        a = (u * 4) % 1.0 < 0.5
        return np.where(a[..., None], (0.95, 0.95, 0.95), (0.75, 0.85, 1.0)), None
    # diamonds between stripes (a damask-like wallpaper)
    x, y = (u * 4) % 1.0 - 0.5, (v * 4) % 1.0 - 0.5
    lum = np.where(np.abs(x) + np.abs(y) < 0.3, 0.7, 0.95)
    return np.where((u * 8) % 1.0 < 0.06, 0.55, lum), (1.0, 0.95, 0.85)


def _terrazzo(rng, S, variant):
    u, v = _grid(S)
    n = (120, 60, 250)[variant]
    cx, cy = rng.random(n), rng.random(n)
    r = (0.012 + 0.03 * rng.random(n)) * (1.0, 1.6, 0.6)[variant]
    dx = np.abs(u[None] - cx[:, None, None])
    dy = np.abs(v[None] - cy[:, None, None])
    d2 = np.minimum(dx, 1 - dx) ** 2 + np.minimum(dy, 1 - dy) ** 2  # periodic distances [n, S, S]
    inside = d2 < (r * r)[:, None, None]
    chips = hsv_to_rgb(np.stack([rng.random(n), 0.2 + 0.6 * rng.random(n), 0.4 + 0.55 * rng.random(n)], -1))
    top = np.where(inside.any(0), inside.shape[0] - 1 - np.argmax(inside[::-1], 0), -1)
    base = np.full((S, S, 3), 0.9) * (1 + 0.02 * _noise(rng, S, S / 4))[..., None]
    return np.where((top >= 0)[..., None], chips[np.maximum(top, 0)], base), None


# The wide training families (``WIDE_TEXTURE_FAMILIES``): strong contrast and colour.


def _hsv_colours(rng, n, sat=(0.2, 0.9), val=(0.3, 0.95)) -> np.ndarray:
    """``n`` random colours ``[n, 3]``: hue uniform, saturation and value uniform in the ranges."""
    return hsv_to_rgb(np.stack([rng.random(n), rng.uniform(*sat, n), rng.uniform(*val, n)], -1))


def _checker(rng, S, variant):
    u, v = _grid(S)
    n = (4, 8, 2)[variant]
    odd = ((np.floor(u * n) + np.floor(v * n)) % 2).astype(bool)
    if variant == 1:  # two random colours
        a, b = _hsv_colours(rng, 2)
        return np.where(odd[..., None], a, b), None
    lum = np.where(odd, (0.3, 0.0, 0.55)[variant], 0.95) + 0.03 * _noise(rng, S, S / 4)
    return lum, (1.0, 1.0, 1.0)


def _dots(rng, S, variant):
    u, v = _grid(S)
    n, r = (6, 10, 4)[variant], (0.3, 0.25, 0.38)[variant]  # dots per period, radius in cells
    x = (u * n + 0.5 * (np.floor(v * n) % 2) * (variant == 1)) % 1.0 - 0.5  # variant 1: rows offset
    y = (v * n) % 1.0 - 0.5
    dot = x * x + y * y < r * r
    if variant == 1:  # dots of one random colour on a dark ground
        return np.where(dot[..., None], _hsv_colours(rng, 1, (0.5, 0.9), (0.7, 0.95))[0], 0.2), None
    bg, fg = ((0.95, 0.25), None, (0.4, 0.95))[variant]
    return np.where(dot, fg, bg), (1.0, 1.0, 1.0)


def _voronoi(rng, S, n):
    """Periodic Voronoi cells of ``n`` random sites: each texel's cell and its distance to the cell's edge."""
    u, v = _grid(S)
    cx, cy = rng.random(n), rng.random(n)
    dx = np.abs(u[None] - cx[:, None, None])
    dy = np.abs(v[None] - cy[:, None, None])
    d = np.sqrt(np.minimum(dx, 1 - dx) ** 2 + np.minimum(dy, 1 - dy) ** 2)  # [n, S, S]
    two = np.partition(d, 1, axis=0)[:2]
    return np.argmin(d, 0), two[1] - two[0]


def _crackle(rng, S, variant):
    n = (24, 40, 60)[variant]
    cell, edge = _voronoi(rng, S, n)
    if variant == 0:  # flagstones: a tone per stone, light joints
        tone = 0.55 + 0.4 * rng.random(n)
        lum = np.where(edge < 0.012, 0.85, tone[cell] + 0.03 * _noise(rng, S, S / 5))
        return lum, (1.0, 0.97, 0.92)
    if variant == 1:  # coloured cells, dark edges (stained glass, leather)
        cols = _hsv_colours(rng, n, (0.3, 0.9), (0.45, 0.95))
        return np.where((edge < 0.01)[..., None], 0.15, cols[cell]), None
    lum = np.where(edge < 0.006, 0.3, 0.92 + 0.03 * _noise(rng, S, 8.0))  # cracks in plaster
    return lum, (1.0, 1.0, 1.0)


def _blotches(rng, S, variant):
    x = _noise(rng, S, (4.0, 6.0, 3.0)[variant]) + 0.3 * _noise(rng, S, 16.0)
    level = np.digitize(x, np.quantile(x, (0.25, 0.5, 0.75)))  # four patches of equal area
    if variant == 0:  # earth and leaf colours
        cols = hsv_to_rgb(np.stack([rng.uniform(0.05, 0.35, 4), rng.uniform(0.3, 0.8, 4), rng.uniform(0.25, 0.85, 4)], -1))
    elif variant == 1:
        cols = _hsv_colours(rng, 4)
    else:  # greys from dark to light
        cols = np.repeat(np.array([0.15, 0.4, 0.65, 0.95])[:, None], 3, 1)
    return cols[level], None


def _patchwork(rng, S, variant):
    u, v = _grid(S)
    if variant == 2:  # oblongs of random widths in each row (the last wraps round into the first)
        rows = 5
        row = np.floor((v + 0.5 / rows) % 1.0 * rows).astype(np.int64)
        cuts = np.sort(rng.random((rows, 4)), 1)
        col = (u[..., None] > cuts[row]).sum(-1) % 4
        return _hsv_colours(rng, rows * 4)[row * 4 + col], None
    n = (4, 6)[variant]
    cols = _hsv_colours(rng, n * n, (0.1, 0.8), (0.35, 0.95))
    i, j = (np.floor((x + 0.5 / n) % 1.0 * n).astype(np.int64) for x in (u, v))  # the seams run through patches
    return cols[j * n + i], None


def _colour_noise(rng, S, variant):
    c = (4.0, 12.0, 32.0)[variant]  # cycles per image
    x = np.stack([_noise(rng, S, c) for _ in range(3)], -1)
    return 0.6 + 0.2 * x, None


def _parquet(rng, S, variant):
    u, v = _grid(S)
    n, k = (4, 3, 2)[variant], (4, 5, 6)[variant]  # blocks per period, planks per block
    bi, bj = np.floor(u * n), np.floor(v * n)
    across = ((bi + bj) % 2).astype(bool)  # basketweave: planks alternate direction block by block
    w = np.where(across, u, v) * n * k
    plank = np.floor(w).astype(np.int64) + 1000 * (bi + n * bj).astype(np.int64)
    seam = (w % 1.0 < 0.08) | ((u * n) % 1.0 < 0.02) | ((v * n) % 1.0 < 0.02)
    grain = np.where(across, _noise(rng, S, 2.0, S / 4), _noise(rng, S, S / 4, 2.0))
    tone = 0.65 + 0.3 * ((plank * 2654435761) % 1000) / 1000.0
    lum = np.where(seam, 0.35, tone + 0.05 * grain)
    return lum, ((0.95, 0.7, 0.45), (0.8, 0.55, 0.35), (1.0, 0.9, 0.75))[variant]


def _gradient(rng, S, variant):
    """Smooth clouds of three random colours, one to two cycles across the period."""
    cols = _hsv_colours(rng, 3, (0.3, 0.9), (0.3, 0.95))
    c = (1.0, 1.5, 2.0)[variant]
    w = np.exp(1.2 * np.stack([_noise(rng, S, c) for _ in range(3)], -1))
    return (w / w.sum(-1, keepdims=True)) @ cols, None


# family -> (generator, period in metres at scale 1)
_FAMILIES = {
    "wood": (_wood, 1.2), "fabric": (_fabric, 0.3), "paint": (_paint, 2.0), "tiles": (_tiles, 1.2),
    "brick": (_brick, 0.6), "marble": (_marble, 1.5), "stripes": (_stripes, 1.0), "terrazzo": (_terrazzo, 0.4),
    "checker": (_checker, 0.8), "dots": (_dots, 0.6), "crackle": (_crackle, 1.5), "blotches": (_blotches, 2.0),
    "patchwork": (_patchwork, 1.2), "noise": (_colour_noise, 1.0), "parquet": (_parquet, 1.0), "gradient": (_gradient, 3.0),
}
assert tuple(_FAMILIES) == ALL_FAMILIES


@lru_cache(maxsize=None)
def texture_bank(size: int = TEXTURE_SIZE) -> tuple[Texture, ...]:
    """Every family's ``VARIANTS`` textures in the order of ``TextureFamily`` (``N_TEXTURES`` in all),
    the same in every process (fixed seeds)."""
    out = []
    for fi, (family, (make, period)) in enumerate(_FAMILIES.items()):
        for k in range(VARIANTS):
            rng = np.random.default_rng([TEXTURE_SEED, fi, k])
            pattern, colour = make(rng, size, k)
            rgb = pattern if colour is None else pattern[..., None] * np.asarray(colour)
            img = np.round(np.clip(rgb, 0.0, 1.0) * 255).astype(np.uint8)
            img.setflags(write=False)
            out.append(Texture(f"tex_{family}{k}", family, k, period, img))
    return tuple(out)


def texture_images(cfg: AppearanceRandomiseConfig) -> dict[str, np.ndarray] | None:
    """``build_model``'s ``textures``: the whole bank when ``cfg`` textures surfaces, else None."""
    return {t.name: t.image for t in texture_bank()} if cfg.textures else None


# ---------------------------------------------------------------------------------------------
# per-episode draws


def _bank_scales(drawn: np.ndarray) -> np.ndarray:
    """``[k, SCALE_DRAWS]`` scale draws -> ``[k, N_TEXTURES]``: texture ``i`` takes draw ``i % SCALE_DRAWS``."""
    return np.tile(drawn, (1, -(-N_TEXTURES // SCALE_DRAWS)))[:, :N_TEXTURES]


def _band(rng: np.random.Generator, lohi, shape) -> np.ndarray:
    """``s * m``, ``m ~ U(lo, hi)``, ``s = +-1`` with equal probability."""
    m = rng.uniform(lohi[0], lohi[1], shape)
    return np.where(rng.random(shape) < 0.5, -m, m)


class Appearance:
    """The appearance of ``n_envs`` environments of one model template (see the module docstring).

    ``params`` holds the current episode's draws per environment: ``surface_rgba [E, S, 4]``,
    ``surface_material [E, S]`` (a material id, -1: flat colour), ``texrepeat [E, T]`` (repeats per
    metre of each bank texture), ``target_rgba [E, 4]``, ``light_dir``, ``light_diffuse``,
    ``light_ambient [E, L, 3]``."""

    def __init__(self, cfg: AppearanceRandomiseConfig, model: mujoco.MjModel, index: SceneIndex, n_envs: int):
        self.cfg, self.E = cfg, int(n_envs)
        ix = index
        if cfg.textures and len(ix.texture_material) != N_TEXTURES:
            raise ValueError("randomise.appearance.texture: the model has no texture bank "
                             "(build_model(textures=texture_images(cfg)))")
        if cfg.surfaces and (cfg.colours or cfg.textures) and len(ix.surface_geom) == 0:
            raise ValueError("randomise.appearance: the model has no surfaces to recolour (merge_static='atlas')")
        self.geoms, self.of_geom = ix.surface_geom, ix.surface_of_geom
        self.base_rgba = ix.surface_rgba.copy()
        self.base_hsv = rgb_to_hsv(self.base_rgba[:, :3])
        self.on = np.isin(ix.surface_kind, [CATEGORY[k] for k in cfg.surfaces])  # [S] surfaces randomised
        bank = texture_bank()
        self.materials = ix.texture_material  # [T] ids (empty without the bank)
        self.period = np.array([t.period for t in bank])
        self.allowed = np.array([i for i, t in enumerate(bank) if t.family in cfg.texture_families], dtype=np.int64)
        self.target_geoms = np.concatenate([[ix.target_geom], ix.target_face_geom]).astype(np.int64)
        self.base_light = (model.light_dir.copy(), model.light_diffuse.copy(), model.light_ambient.copy())
        E, S = self.E, len(self.base_rgba)
        self.params: dict[str, np.ndarray] = {
            "surface_rgba": np.tile(self.base_rgba, (E, 1, 1)),
            "surface_material": np.full((E, S), -1, dtype=np.int64),
            "texrepeat": np.tile(1.0 / self.period, (E, 1)),
            "target_rgba": np.tile(model.geom_rgba[ix.target_geom], (E, 1)),
            "light_dir": np.tile(self.base_light[0], (E, 1, 1)),
            "light_diffuse": np.tile(self.base_light[1], (E, 1, 1)),
            "light_ambient": np.tile(self.base_light[2], (E, 1, 1)),
        }

    def draw(self, rng: np.random.Generator, env_ids) -> None:
        """Draw new episodes' appearance in ``env_ids``: every quantity in a fixed order whatever is
        enabled (switching one setting on leaves the others' draws unchanged)."""
        ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        c, p = self.cfg, self.params
        k, S, L = len(ids), len(self.base_rgba), len(self.base_light[0])
        # surfaces
        hue = _band(rng, c.hue_shift_deg, (k, S)) / 360.0
        sat = 2.0 ** _band(rng, c.saturation_stops, (k, S))
        val = 2.0 ** _band(rng, c.value_stops, (k, S))
        random = rng.random((k, S)) < c.random_colour
        rand_hsv = np.stack([rng.random((k, S)), rng.uniform(*c.random_saturation, (k, S)),
                             rng.uniform(*c.random_value, (k, S))], -1)
        textured = rng.random((k, S)) < c.texture
        pick = rng.integers(0, len(self.allowed), (k, S))
        scale = _bank_scales(2.0 ** _band(rng, c.texture_scale_stops, (k, SCALE_DRAWS)))
        # target
        target_hsv = np.stack([rng.random(k), rng.uniform(*c.target_saturation, k), rng.uniform(*c.target_value, k)], -1)
        # lights
        yaw = np.radians(_band(rng, c.light_yaw_deg, (k, L)))
        elev = np.radians(_band(rng, c.light_elevation_deg, (k, L)))
        warmth = _band(rng, c.light_warmth_stops, (k, L))
        gain = 2.0 ** _band(rng, c.light_intensity_stops, (k, L))

        on = self.on[None, :]
        rgba = np.broadcast_to(self.base_rgba, (k, S, 4)).copy()
        if c.colours:
            h0, s0, v0 = np.moveaxis(self.base_hsv, -1, 0)
            hsv = np.stack([(h0 + hue) % 1.0, np.clip(s0 * sat, 0.0, 1.0), np.clip(v0 * val, 0.0, 1.0)], -1)
            hsv = np.where(random[..., None], rand_hsv, hsv)
            rgba[..., :3] = np.where(on[..., None], hsv_to_rgb(hsv), rgba[..., :3])
        p["surface_rgba"][ids] = rgba
        if c.textures:
            mat = self.materials[self.allowed[pick]]
            p["surface_material"][ids] = np.where(textured & on, mat, -1)
            p["texrepeat"][ids] = 1.0 / (self.period * scale)
        if c.target:
            p["target_rgba"][ids] = np.concatenate([hsv_to_rgb(target_hsv), np.ones((k, 1))], -1)
        if c.lights:
            d0, dif0, amb0 = self.base_light
            if max(c.light_yaw_deg) > 0 or max(c.light_elevation_deg) > 0:
                az = np.arctan2(d0[:, 1], d0[:, 0]) + yaw
                el = np.clip(np.arctan2(-d0[:, 2], np.hypot(d0[:, 0], d0[:, 1])) + elev, *_ELEVATION)
                p["light_dir"][ids] = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)], -1)
            tint = 2.0 ** (warmth[..., None] * np.array([0.5, 0.0, -0.5]))
            tint /= (tint @ _LUMA)[..., None]
            tint = tint * gain[..., None]
            p["light_diffuse"][ids] = dif0 * tint
            p["light_ambient"][ids] = amb0 * tint

    def apply(self, models: list[mujoco.MjModel], env_ids=None) -> None:
        """Write the drawn appearance of ``env_ids`` (all by default) into their models."""
        ids = range(self.E) if env_ids is None else np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        c, p, g = self.cfg, self.params, self.geoms
        for e in ids:
            m = models[int(e)]
            if c.colours:
                m.geom_rgba[g] = p["surface_rgba"][e][self.of_geom]
            if c.textures:
                m.geom_matid[g] = p["surface_material"][e][self.of_geom]
                m.mat_texrepeat[self.materials] = p["texrepeat"][e][:, None]
            if c.target:
                m.geom_rgba[self.target_geoms] = p["target_rgba"][e]
            if c.lights:
                m.light_dir[:] = p["light_dir"][e]
                m.light_diffuse[:] = p["light_diffuse"][e]
                m.light_ambient[:] = p["light_ambient"][e]

    def textures_in_use(self) -> list[str]:
        """Names of the bank textures the environments show now."""
        names = {int(m): t.name for m, t in zip(self.materials, texture_bank())}
        return sorted({names[int(m)] for m in np.unique(self.params["surface_material"]) if m >= 0})

    # ------------------------------------------------------------------ snapshots
    def get_state(self) -> dict:
        return {k: v.copy() for k, v in self.params.items()}

    def set_state(self, state: dict, models: list[mujoco.MjModel]) -> None:
        """Restore :meth:`get_state`'s draws; a state saved with a smaller bank (its first textures)
        gives the others their scale draw as :meth:`draw` would (``SCALE_DRAWS``)."""
        for k, v in state.items():
            v = np.asarray(v)
            if k == "texrepeat" and v.shape[-1] < N_TEXTURES:
                if v.shape[-1] < SCALE_DRAWS:
                    raise ValueError(f"appearance state: texrepeat has {v.shape[-1]} textures, expected {N_TEXTURES}")
                v = 1.0 / (self.period * _bank_scales(1.0 / (self.period[:SCALE_DRAWS] * v[..., :SCALE_DRAWS])))
            self.params[k][...] = v
        self.apply(models)


def make_appearance(cfg: AppearanceRandomiseConfig, model: mujoco.MjModel, index: SceneIndex,
                    n_envs: int) -> Appearance | None:
    """An :class:`Appearance` when ``cfg`` changes anything, else None."""
    return Appearance(cfg, model, index, n_envs) if cfg.enabled else None
