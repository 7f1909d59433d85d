"""Pose sources beyond the in-process ones of ``fly.py``: a UDP pose stream served by
``acemsl emulate`` (the emulator's mock motion capture), and real motion-capture systems through
the ``motioncapture`` package (vrpn, optitrack, vicon, qualisys, mock).

``motioncapture``'s optitrack and vicon constructors block forever (holding the GIL) when no
server answers, so :class:`MotionCapturePoses` runs the client in a child process and gives up
with a clear error after ``connect_timeout`` seconds: the flight process can never hang on it.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import socket
import threading
import time

import numpy as np

from acemsl.deploy.fly import y_up_to_z_up

__all__ = ["UdpPoseServer", "UdpPoses", "MotionCapturePoses", "open_pose_source"]


class UdpPoseServer:
    """Answers every datagram with a JSON object ``{name: [x, y, z, qw, qx, qy, qz], ...}`` of the
    emulator's poses (its drones and ``target``). Binds loopback unless told otherwise."""

    def __init__(self, emulator, host: str = "127.0.0.1", port: int = 7777):
        self.emu = emulator
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(0.2)
        self.address = self.sock.getsockname()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True, name="pose-server")
        self.thread.start()

    def _serve(self):
        while not self._stop.is_set():
            try:
                _, addr = self.sock.recvfrom(64)
            except (socket.timeout, OSError):
                continue
            out = {k: [*map(float, p), *map(float, q)] for k, (p, q) in self.emu.poses().items()}
            out["target"] = [*map(float, self.emu.target_pos), 1.0, 0.0, 0.0, 0.0]
            try:
                self.sock.sendto(json.dumps(out).encode(), addr)
            except OSError:
                pass

    def close(self):
        self._stop.set()
        self.thread.join(timeout=1)
        self.sock.close()


class UdpPoses:
    """Client of :class:`UdpPoseServer`: one request per ``poses()`` call (timeout -> last poses)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 7777, timeout: float = 0.2):
        self.addr = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(timeout)
        self._last: dict = {}

    def poses(self):
        try:
            self.sock.sendto(b"poses?", self.addr)
            data, _ = self.sock.recvfrom(65536)
            now = time.monotonic()
            self._last = {k: (np.array(v[:3]), np.array(v[3:7]), now) for k, v in json.loads(data).items()}
        except (socket.timeout, OSError, ValueError):
            pass  # stale poses age out in the safety layer
        return dict(self._last)

    def close(self):
        self.sock.close()


def _mocap_child(kind: str, host: str, options: dict, queue, stop):
    try:
        import motioncapture

        mc = motioncapture.connect(kind, {"hostname": host, **options})
        queue.put(("connected", None))
        while not stop.is_set():
            mc.waitForNextFrame()
            out = {name: (list(rb.position), [rb.rotation.w, rb.rotation.x, rb.rotation.y, rb.rotation.z])
                   for name, rb in mc.rigidBodies.items()}
            queue.put(("poses", out))
    except Exception as err:  # reported to the parent
        queue.put(("error", f"{type(err).__name__}: {err}"))


class MotionCapturePoses:
    """A ``motioncapture`` system in a child process; ``y_up`` converts Motive-style frames."""

    def __init__(self, kind: str, host: str, y_up: bool = False, connect_timeout: float = 5.0, options: dict | None = None):
        """``options``: extra ``motioncapture.connect`` settings, e.g. for ``mock``:
        ``{"rigid_bodies": "name(x,y,z,qw,qx,qy,qz);...", "frequency": "120"}``."""
        ctx = mp.get_context("spawn")
        self.queue, self.stop = ctx.Queue(maxsize=1000), ctx.Event()
        opts = {k: str(v) for k, v in (options or {}).items()}
        self.proc = ctx.Process(target=_mocap_child, args=(kind, host, opts, self.queue, self.stop), daemon=True)
        self.proc.start()
        self.y_up = y_up
        self._last: dict = {}
        try:
            status, msg = self.queue.get(timeout=connect_timeout)
        except Exception:
            self.close()
            raise TimeoutError(f"motion capture {kind}://{host}: no connection within {connect_timeout:g} s") from None
        if status == "error":
            self.close()
            raise ConnectionError(f"motion capture {kind}://{host}: {msg}")

    def poses(self):
        while True:
            try:
                status, msg = self.queue.get_nowait()
            except Exception:
                break
            if status == "poses":
                now = time.monotonic()
                for k, (p, q) in msg.items():
                    p, q = (y_up_to_z_up(p, q) if self.y_up else (np.asarray(p, float), np.asarray(q, float)))
                    self._last[k] = (p, q, now)
        return dict(self._last)

    def close(self):
        self.stop.set()
        self.proc.join(timeout=1)
        if self.proc.is_alive():
            self.proc.terminate()


def open_pose_source(url: str):
    """``emulator://HOST:PORT`` (default 127.0.0.1:7777), or ``KIND://HOST[?y_up=1]`` for
    ``motioncapture`` kinds (vrpn, optitrack, vicon, qualisys)."""
    from urllib.parse import parse_qs, urlparse

    u = urlparse(url)
    if u.scheme == "emulator":
        return UdpPoses(u.hostname or "127.0.0.1", u.port or 7777)
    if u.scheme in ("vrpn", "optitrack", "vicon", "qualisys", "mock"):
        q = parse_qs(u.query)
        return MotionCapturePoses(u.scheme, u.netloc.split("?")[0], y_up=q.get("y_up", ["0"])[0] in ("1", "true"))
    raise ValueError(f"--mocap {url!r}: expected emulator://HOST:PORT or vrpn|optitrack|vicon|qualisys://HOST")
