"""MP4 (H.264) writing and reading with PyAV, for demos and replays, and captions burned into frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["Mp4Writer", "with_caption"]


class Mp4Writer:
    """``with Mp4Writer(path, fps=10) as w: w.write(rgb_uint8_HxWx3)``; sizes are padded to even."""

    def __init__(self, path: str | Path, fps: int = 10, crf: int = 23):
        import av

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(self.path), mode="w")
        self.stream = self.container.add_stream("libx264", rate=fps)
        self.stream.pix_fmt = "yuv420p"
        self.stream.options = {"crf": str(crf), "preset": "veryfast"}
        self.size = None
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        import av

        h, w = rgb.shape[:2]
        if self.size is None:
            self.size = (w + w % 2, h + h % 2)
            self.stream.width, self.stream.height = self.size
        if (w, h) != self.size:
            pad = np.zeros((self.size[1], self.size[0], 3), np.uint8)
            pad[: min(h, self.size[1]), : min(w, self.size[0])] = rgb[: self.size[1], : self.size[0]]
            rgb = pad
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        for packet in self.stream.encode(frame):
            self.container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        if self.container is not None:
            for packet in self.stream.encode():
                self.container.mux(packet)
            self.container.close()
            self.container = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def with_caption(rgb: np.ndarray, lines, colours=None, line_height: int = 24, scale: float = 0.55) -> np.ndarray:
    """``rgb`` under a black strip with one line of text per entry of ``lines`` (white unless ``colours``
    gives an RGB triple per line); the width is kept, the height grows by ``len(lines) * line_height + 8``."""
    import cv2

    lines = list(lines)
    colours = list(colours) if colours is not None else [(255, 255, 255)] * len(lines)
    h, w = rgb.shape[:2]
    top = len(lines) * line_height + 8
    out = np.zeros((h + top, w, 3), np.uint8)
    out[top:] = rgb
    for i, (text, col) in enumerate(zip(lines, colours)):
        cv2.putText(out, text, (8, (i + 1) * line_height), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    tuple(int(c) for c in col), 1, cv2.LINE_AA)
    return out
