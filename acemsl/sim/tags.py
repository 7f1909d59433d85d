"""AprilTag tag36h11 textures for the target box (paper: "the cubic textured with AprilTag").

Each of the six faces of the target carries a different tag36h11 marker (ids ``TARGET_TAG_IDS``)
with a white quiet zone around it, generated with OpenCV's ArUco module. The images are PNG
bytes handed to MuJoCo as in-memory assets, so nothing is written to disk.

MuJoCo cube-texture faces in the order of :data:`CUBE_FACES`; for a box geom they land on the
local faces +x, -x, +y, -y, +z, -z respectively.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

__all__ = ["TARGET_TAG_IDS", "CUBE_FACES", "tag_image", "cube_texture_assets"]

TARGET_TAG_IDS = (0, 1, 2, 3, 4, 5)
CUBE_FACES = ("right", "left", "up", "down", "front", "back")
_DICT = cv2.aruco.DICT_APRILTAG_36h11


@lru_cache(maxsize=None)
def _dictionary():
    return cv2.aruco.getPredefinedDictionary(_DICT)


def tag_image(tag_id: int, cell_px: int = 16, border_cells: int = 1) -> np.ndarray:
    """Greyscale uint8 image of a tag36h11 marker (8x8 cells incl. its black border) + white margin."""
    marker = cv2.aruco.generateImageMarker(_dictionary(), int(tag_id), 8 * cell_px)
    pad = border_cells * cell_px
    return cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


@lru_cache(maxsize=None)
def cube_texture_assets(prefix: str = "tag") -> dict[str, bytes]:
    """``{filename: png_bytes}`` for the six faces, names ``{prefix}_{face}.png``."""
    out = {}
    for face, tid in zip(CUBE_FACES, TARGET_TAG_IDS):
        img = cv2.cvtColor(tag_image(tid), cv2.COLOR_GRAY2RGB)
        ok, buf = cv2.imencode(".png", img)
        assert ok
        out[f"{prefix}_{face}.png"] = buf.tobytes()
    return out
