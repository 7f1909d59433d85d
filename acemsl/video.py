"""MP4 (H.264) writing and reading with PyAV, for demos and replays."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["Mp4Writer", "count_frames"]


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


def count_frames(path: str | Path) -> tuple[int, tuple[int, int]]:
    """Decode an MP4 back: (number of frames, (width, height))."""
    import av

    n, size = 0, (0, 0)
    with av.open(str(path)) as c:
        for frame in c.decode(video=0):
            n += 1
            size = (frame.width, frame.height)
    return n, size
