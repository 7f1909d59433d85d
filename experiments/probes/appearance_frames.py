"""Pictures of the appearance randomisation (``SimConfig.randomise.appearance``).

Writes into ``--out``:

* ``appearance_training.png``: the start views of both drones (rows) in ``--envs`` environments
  (columns) drawn with the training ranges ``acemsl.sim.appearance.TRAINING_APPEARANCE``;
* ``appearance_training_wide.png``: the same with ``TRAINING_APPEARANCE_WIDE`` (``"training-wide"``:
  the training ranges with the wide texture families too);
* ``appearance_held_out.png``: the same with ``HELD_OUT_APPEARANCE`` (textures, colours and lights
  training never draws);
* ``appearance_textures.png``: the texture bank, 64 px per texture, 12 per row: the training
  families (first row), the wide families (second and third), the held-out ones (last).

The light intensity I_v is fixed at 1 so that the pictures show the appearance alone.

Usage: ``python experiments/probes/appearance_frames.py [--out docs/img] [--envs 4] [--size 128] [--seed 0]``
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from acemsl.config import SimConfig, validate  # noqa: E402
from acemsl.sim.appearance import (  # noqa: E402
    HELD_OUT_APPEARANCE,
    HELD_OUT_TEXTURE_FAMILIES,
    TRAINING_APPEARANCE,
    TRAINING_APPEARANCE_WIDE,
    TRAINING_TEXTURE_FAMILIES,
    WIDE_TEXTURE_FAMILIES,
    texture_bank,
)
from acemsl.sim.world import World  # noqa: E402


def start_views(appearance: dict, envs: int, size: int, seed: int) -> np.ndarray:
    """Both drones' start views (rows) in ``envs`` environments (columns), one RGB image."""
    cfg = validate(SimConfig, {"n_envs": envs, "n_drones": 2, "image_size": size, "light_intensity": (1.0, 1.0),
                               "randomise": {"appearance": appearance}})
    world = World(cfg, seed=seed)
    world.reset()
    rgb = world.render()["rgb"]  # [E, N, H, W, 3]
    world.close()
    return np.concatenate([np.concatenate(list(rgb[:, n]), 1) for n in range(rgb.shape[1])], 0)


def bank_picture(px: int = 64) -> np.ndarray:
    tiles = [cv2.resize(t.image, (px, px), interpolation=cv2.INTER_AREA)
             for families in (TRAINING_TEXTURE_FAMILIES, WIDE_TEXTURE_FAMILIES, HELD_OUT_TEXTURE_FAMILIES)
             for t in texture_bank() if t.family in families]
    return np.concatenate([np.concatenate(tiles[i:i + 12], 1) for i in range(0, len(tiles), 12)], 0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pictures = {"appearance_training.png": start_views(TRAINING_APPEARANCE, args.envs, args.size, args.seed),
                "appearance_training_wide.png": start_views(TRAINING_APPEARANCE_WIDE, args.envs, args.size, args.seed),
                "appearance_held_out.png": start_views(HELD_OUT_APPEARANCE, args.envs, args.size, args.seed),
                "appearance_textures.png": bank_picture()}
    for name, img in pictures.items():
        cv2.imwrite(str(out / name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        print(out / name)


if __name__ == "__main__":
    main()
