"""Our own DJI Tello (EDU) SDK 2.0 client: text commands, state packets and the H.264 video stream.

Why not djitellopy: it binds the wildcard ports ``("", 8889)`` and ``("", 8890)`` module-globally,
so one computer drives one drone (and an emulator cannot share the host). Here every
:class:`TelloClient` owns its sockets, each bound to ``bind_ip`` (the local address of the Wi-Fi
adapter that reaches *its* drone, or a loopback address for the emulator) with an ephemeral
command port, so several drones fly from one process.

Protocol (SDK 2.0 user guide, ``shared/notes/tello-facts.md``):

* Commands are UTF-8 text datagrams to ``host:8889``; the reply goes back to the sender's
  address. ``command`` enters SDK mode. Control commands answer ``ok`` / ``error ...``, read
  commands (``battery?`` ...) answer the value; ``rc a b c d`` never answers. ``tof?`` and
  ``height?`` answer with a unit (``801mm``, ``10dm``): :meth:`TelloClient.tof` and
  :meth:`TelloClient.height` convert to cm (:func:`parse_distance`).
* State: text datagrams at ~10 Hz to the client's port 8890,
  ``pitch:%d;roll:%d;yaw:%d;vgx:%d;...;agz:%.2f;\\r\\n`` (:func:`parse_state`).
* Video after ``streamon``: raw H.264 Annex-B to port 11111 in 1460-byte datagrams; a shorter
  datagram ends a frame (:class:`VideoReceiver`). Each reassembled frame is decoded as one
  ``av.Packet`` by an ``h264`` decoder context (no container probing, no parser lag: every
  frame comes out of the decoder as soon as its last datagram arrives).

Reply matching: the protocol has no sequence numbers, so a reply that comes after its command
timed out would be taken for the next command's. :meth:`TelloClient.send` therefore drops every
datagram waiting on the command socket before it sends, ignores datagrams not from ``host``,
skips ``ok`` while waiting for a read command's value, and after ``emergency`` (which the EDU
may or may not answer) first waits ``stray_window`` s. Commands are serialised by a lock; ``rc``
bypasses it (no reply).

Times returned by :meth:`TelloClient.state` and :meth:`VideoReceiver.latest` are
``time.monotonic()`` seconds (use them for ages, not for wall-clock time).

Several drones on one computer: all Tellos answer at 192.168.10.1 on their own access point, one
Wi-Fi adapter per drone. Binding a socket to the adapter's address makes replies, state and
video of that drone arrive on that socket only, but on Linux the *outgoing* interface is still
chosen by the routing table, not by the bound source address, when several adapters share
192.168.10.0/24: pass ``bind_device="wlan1"`` (``SO_BINDTODEVICE``, may need CAP_NET_RAW) or set
up policy routing (``ip rule add from <adapter ip> table N``).

Sockets: the state and video sockets set ``SO_REUSEADDR`` (default ``reuse_addr=True``) so that
a specific-address bind coexists with another of our sockets bound to the wildcard address on the
same port (Linux delivers unicast to the most specific bind). Caveat: two sockets bound to the
*same* address and port then both succeed and one of them silently gets the datagrams; the command
socket (ephemeral port) never sets it.

The stick scale of ``rc`` used by :func:`rc_to_velocity` / :func:`velocity_to_rc` (and by the
emulator): ``|rc| = 100`` is 1 m/s (the policy's v_max) and 100 deg/s of yaw (the sim's
``yaw_rate_max``). Axes: ``a`` > 0 flies right (body -y in our x-forward, y-left, z-up frame),
``b`` > 0 forward (+x), ``c`` > 0 up (+z), ``d`` > 0 turns clockwise seen from above (-omega_z).
"""

from __future__ import annotations

import logging
import math
import socket
import threading
import time
from collections import deque
from typing import Any

import numpy as np

__all__ = [
    "TelloError",
    "TelloClient",
    "StateReceiver",
    "VideoReceiver",
    "parse_state",
    "parse_distance",
    "format_state",
    "STATE_FIELDS",
    "rc_to_velocity",
    "velocity_to_rc",
    "RC_SPEED",
    "RC_YAW_RATE",
    "DATAGRAM_SIZE",
]

log = logging.getLogger(__name__)

DATAGRAM_SIZE = 1460  # Tello video datagram payload; a shorter one ends a frame
RC_SPEED = 1.0  # m/s at |rc| = 100 (assumption shared with the emulator; the policy's v_max)
RC_YAW_RATE = math.radians(100.0)  # rad/s at |rc yaw| = 100

# SDK 2.0 state fields in order, with their printf formats (mission-pad fields come first when on)
STATE_FIELDS: tuple[tuple[str, str], ...] = (
    ("pitch", "%d"), ("roll", "%d"), ("yaw", "%d"),
    ("vgx", "%d"), ("vgy", "%d"), ("vgz", "%d"),
    ("templ", "%d"), ("temph", "%d"), ("tof", "%d"), ("h", "%d"), ("bat", "%d"),
    ("baro", "%.2f"), ("time", "%d"),
    ("agx", "%.2f"), ("agy", "%.2f"), ("agz", "%.2f"),
)
MISSION_PAD_FIELDS: tuple[tuple[str, str], ...] = (("mid", "%d"), ("x", "%d"), ("y", "%d"), ("z", "%d"))


class TelloError(RuntimeError):
    """A Tello command failed: ``error`` reply, unknown command or no reply after the retries."""


# ---------------------------------------------------------------------------------------------
# state text


def _number(text: str) -> int | float | str:
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def parse_state(text: str | bytes) -> dict[str, Any]:
    """``"pitch:0;roll:0;...;agz:-1000.00;\\r\\n"`` -> ``{"pitch": 0, ..., "agz": -1000.0}``.

    Integers stay ``int``, decimals become ``float``, comma lists (``mpry:0,0,0``) become tuples of
    numbers; a value that is not a number is kept as its string.
    """
    if isinstance(text, (bytes, bytearray)):
        text = bytes(text).decode("ascii", errors="replace")
    out: dict[str, Any] = {}
    for field in text.strip().split(";"):
        key, sep, value = field.partition(":")
        key = key.strip()
        if not sep or not key:
            continue
        value = value.strip()
        if "," in value:
            out[key] = tuple(_number(v) for v in value.split(","))
        else:
            out[key] = _number(value)
    return out


_CM_PER_UNIT = {"mm": 0.1, "cm": 1.0, "dm": 10.0, "m": 100.0}


def parse_distance(text: str) -> float:
    """A distance reading in cm: ``"801mm"`` (``tof?``) -> 80.1, ``"10dm"`` (``height?``) -> 100.0,
    ``"35cm"`` -> 35.0; a bare number is taken as cm. Raises ``ValueError`` on anything else."""
    t = text.strip().lower()
    for unit in ("mm", "cm", "dm", "m"):
        if t.endswith(unit):
            return float(t[:-len(unit)]) * _CM_PER_UNIT[unit]
    return float(t)


def format_state(values: dict[str, float], mission_pad: dict[str, Any] | None = None) -> str:
    """The SDK 2.0 state text from numbers (the inverse of :func:`parse_state`).

    ``values`` needs every key of :data:`STATE_FIELDS`; ``mission_pad`` (``mid, x, y, z, mpry``)
    adds the EDU's mission-pad prefix ``mid:%d;x:%d;y:%d;z:%d;mpry:%d,%d,%d;``.
    """
    parts = []
    if mission_pad is not None:
        for key, fmt in MISSION_PAD_FIELDS:
            parts.append(f"{key}:{fmt % round(mission_pad[key])}")
        parts.append("mpry:" + ",".join(str(int(round(v))) for v in mission_pad.get("mpry", (0, 0, 0))))
    for key, fmt in STATE_FIELDS:
        v = values[key]
        parts.append(f"{key}:{fmt % (int(round(v)) if fmt == '%d' else float(v))}")
    return ";".join(parts) + ";\r\n"


# ---------------------------------------------------------------------------------------------
# stick scale


def rc_to_velocity(a: float, b: float, c: float, d: float, speed: float = RC_SPEED,
                   yaw_rate: float = RC_YAW_RATE) -> np.ndarray:
    """``rc a b c d`` (each -100..100) -> yaw-frame ``(v_x, v_y, v_z, omega_z)`` (m/s, rad/s).

    x forward, y left, z up: ``a`` > 0 (right) is -v_y, ``d`` > 0 (clockwise) is -omega_z.
    """
    a, b, c, d = (float(np.clip(v, -100, 100)) / 100.0 for v in (a, b, c, d))
    return np.array([b * speed, -a * speed, c * speed, -d * yaw_rate])


def velocity_to_rc(v_x: float, v_y: float, v_z: float, omega_z: float, speed: float = RC_SPEED,
                   yaw_rate: float = RC_YAW_RATE) -> tuple[int, int, int, int]:
    """Yaw-frame velocity command -> ``(a, b, c, d)`` integers in -100..100 (inverse of
    :func:`rc_to_velocity`, rounded and clamped)."""

    def q(x: float) -> int:
        return int(np.clip(round(100.0 * x), -100, 100))

    return q(-v_y / speed), q(v_x / speed), q(v_z / speed), q(-omega_z / yaw_rate)


# ---------------------------------------------------------------------------------------------
# sockets


def _resolve(host: str) -> str:
    return socket.gethostbyname(host)


def _udp_socket(bind_ip: str, port: int, reuse_addr: bool = False, rcvbuf: int | None = None,
                bind_device: str | None = None) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        if reuse_addr:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if rcvbuf:
            try:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(rcvbuf))
            except OSError:  # pragma: no cover - capped by net.core.rmem_max anyway
                pass
        if bind_device:
            s.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_BINDTODEVICE", 25), bind_device.encode() + b"\0")
        s.bind((bind_ip, int(port)))
    except OSError as err:
        s.close()
        raise OSError(err.errno, f"cannot bind UDP {bind_ip}:{port}: {err.strerror}") from err
    return s


class _Receiver:
    """A daemon thread reading one UDP socket (poll with a short timeout so that close() is prompt)."""

    poll_s = 0.1

    def __init__(self, bind_ip: str, port: int, source: str | None, name: str, reuse_addr: bool,
                 rcvbuf: int | None, bind_device: str | None, bufsize: int):
        self.bind_ip, self.port = bind_ip, int(port)
        self.source = _resolve(source) if source else None
        self.name = name
        self.sock = _udp_socket(bind_ip, port, reuse_addr, rcvbuf, bind_device)
        self.sock.settimeout(self.poll_s)
        self.bufsize = bufsize
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.dropped_source = 0  # datagrams from another address than ``source``

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def _wait_newer(self, attr: str, timeout: float, newer_than: float | None):
        """Block on ``self._cond`` until ``self.<attr>`` is set and newer than ``newer_than``."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while getattr(self, attr) is None or (newer_than is not None and self._t <= newer_than):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(left)
            return getattr(self, attr), self._t

    def start(self):
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(self.bufsize)
            except socket.timeout:
                continue
            except OSError:
                if self._stop.is_set():
                    break
                time.sleep(self.poll_s)  # transient error (e.g. ICMP); keep receiving
                continue
            if self.source is not None and addr[0] != self.source:
                self.dropped_source += 1
                continue
            try:
                self._handle(data, time.monotonic())
            except Exception:  # pragma: no cover - never let a bad datagram kill the thread
                log.exception("%s: cannot handle a datagram", self.name)

    def _handle(self, data: bytes, t: float) -> None:
        raise NotImplementedError

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        try:
            self.sock.close()
        except OSError:  # pragma: no cover
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class StateReceiver(_Receiver):
    """Receives the Tello's state datagrams on ``(bind_ip, port)`` and keeps the newest, parsed.

    ``source`` (an IP) drops datagrams from anyone else. ``latest() -> (dict or None, t)``.
    """

    def __init__(self, bind_ip: str = "0.0.0.0", port: int = 8890, source: str | None = None,
                 reuse_addr: bool = True, bind_device: str | None = None, start: bool = True):
        super().__init__(bind_ip, port, source, f"tello-state@{bind_ip}:{port}", reuse_addr, None, bind_device, 2048)
        self._cond = self._lock = threading.Condition()
        self._latest: dict[str, Any] | None = None
        self._t = 0.0
        self.count = 0
        if start:
            self.start()

    def _handle(self, data: bytes, t: float) -> None:
        state = parse_state(data)
        if not state:
            return
        with self._lock:
            self._latest, self._t = state, t
            self.count += 1
            self._cond.notify_all()

    def latest(self) -> tuple[dict[str, Any] | None, float]:
        with self._lock:
            return self._latest, self._t

    def wait(self, timeout: float = 1.0, newer_than: float | None = None) -> tuple[dict[str, Any] | None, float]:
        """Block until a state newer than ``newer_than`` (default: any) arrives or ``timeout`` passes."""
        return self._wait_newer("_latest", timeout, newer_than)


class VideoReceiver(_Receiver):
    """Receives the Tello's H.264 stream on ``(bind_ip, port)``, decodes it, keeps the newest frame.

    Datagrams of ``datagram_size`` (1460) bytes are appended to the current frame; a shorter one
    completes it. The frame's Annex-B bytes go to an ``av.CodecContext.create("h264", "r")`` as one
    ``av.Packet``; the decoded picture is converted to an RGB ``uint8 [H, W, 3]`` array.
    ``latest() -> (frame or None, t)`` returns the newest (never modified afterwards: keep it).
    Until the first key frame with SPS/PPS arrives the decoder fails quietly (``stats["errors"]``).
    """

    def __init__(self, bind_ip: str = "0.0.0.0", port: int = 11111, source: str | None = None,
                 datagram_size: int = DATAGRAM_SIZE, max_frame_bytes: int = 4 << 20, rcvbuf: int = 4 << 20,
                 reuse_addr: bool = True, bind_device: str | None = None, start: bool = True):
        import av  # PyAV: `pip install av` (wheels include FFmpeg)

        self._av = av
        self.datagram_size = int(datagram_size)
        self.max_frame_bytes = int(max_frame_bytes)
        self._codec = av.CodecContext.create("h264", "r")
        self._buf = bytearray()
        self._cond = self._lock = threading.Condition()
        self._frame: np.ndarray | None = None
        self._t = 0.0
        self.frames = 0  # decoded frames
        self.keyframes = 0
        self.keyframe_times: deque[float] = deque(maxlen=256)  # monotonic receive times of key frames
        self.errors = 0  # frames the decoder rejected (before the first key frame, after losses)
        self.datagrams = 0
        self.bytes = 0
        self.overflows = 0  # frames dropped because no end datagram came within max_frame_bytes
        self.decode_s = 0.0  # total decode + RGB conversion time
        super().__init__(bind_ip, port, source, f"tello-video@{bind_ip}:{port}", reuse_addr, rcvbuf, bind_device,
                         65536)
        if start:
            self.start()

    def _handle(self, data: bytes, t: float) -> None:
        self.datagrams += 1
        self.bytes += len(data)
        self._buf += data
        if len(data) >= self.datagram_size:
            if len(self._buf) > self.max_frame_bytes:
                self._buf.clear()
                self.overflows += 1
            return
        payload = bytes(self._buf)
        self._buf.clear()
        self._decode(payload, t)

    def _decode(self, payload: bytes, t: float) -> None:
        t0 = time.perf_counter()
        try:
            frames = self._codec.decode(self._av.Packet(payload))
        except Exception:  # av.error.FFmpegError and friends: corrupt or headerless data
            self.errors += 1
            return
        for fr in frames:
            key = bool(fr.key_frame)
            rgb = fr.to_ndarray(format="rgb24")
            with self._lock:
                self._frame, self._t = rgb, t
                self.frames += 1
                if key:
                    self.keyframes += 1
                    self.keyframe_times.append(t)
                self._lock.notify_all()
        self.decode_s += time.perf_counter() - t0

    def latest(self) -> tuple[np.ndarray | None, float]:
        with self._lock:
            return self._frame, self._t

    def wait_frame(self, timeout: float = 5.0, newer_than: float | None = None) -> tuple[np.ndarray | None, float]:
        """Block until a frame newer than ``newer_than`` (default: any) is decoded or ``timeout`` passes."""
        return self._wait_newer("_frame", timeout, newer_than)

    @property
    def stats(self) -> dict[str, float]:
        n = max(self.frames, 1)
        return {"frames": self.frames, "keyframes": self.keyframes, "errors": self.errors,
                "datagrams": self.datagrams, "bytes": self.bytes, "overflows": self.overflows,
                "dropped_source": self.dropped_source, "decode_ms": 1000.0 * self.decode_s / n}

    def close(self) -> None:
        super().close()
        try:
            self._codec.close()
        except Exception:  # pragma: no cover - older PyAV has no close()
            pass


# ---------------------------------------------------------------------------------------------
# the client


class TelloClient:
    """One Tello EDU over SDK 2.0, on sockets of its own (several per process are fine).

    >>> with TelloClient("127.0.0.1", bind_ip="127.0.0.101") as t:   # doctest: +SKIP
    ...     t.connect(); t.takeoff(); t.rc(0, 30, 0, 0); t.land()

    ``host``/``cmd_port``: the drone. ``bind_ip``: local address for all three sockets (the
    adapter that reaches this drone; "0.0.0.0" for one drone). ``local_cmd_port`` 0 picks an
    ephemeral port. ``state_port``/``video_port``: where the drone sends state and video on
    ``bind_ip`` (None: do not listen). ``timeout``/``retries``: per reply and attempts per
    command. ``filter_source`` drops state/video datagrams not sent from ``host``.
    """

    motion_timeout = 20.0  # takeoff / land replies come when the manoeuvre ends
    stray_window = 0.3  # s after `emergency` during which late replies are expected

    def __init__(self, host: str = "192.168.10.1", cmd_port: int = 8889, bind_ip: str = "0.0.0.0",
                 local_cmd_port: int = 0, state_port: int | None = 8890, video_port: int | None = 11111,
                 timeout: float = 1.0, retries: int = 3, name: str | None = None, filter_source: bool = True,
                 bind_device: str | None = None, reuse_addr: bool = True):
        if retries < 1:
            raise ValueError(f"retries must be >= 1, got {retries}")
        self.host = _resolve(host)
        self.cmd_port = int(cmd_port)
        self.bind_ip = bind_ip
        self.state_port, self.video_port = state_port, video_port
        self.timeout, self.retries = float(timeout), int(retries)
        self.name = name or f"{host}:{cmd_port} via {bind_ip}"
        self.filter_source = filter_source
        self.bind_device = bind_device
        self.reuse_addr = reuse_addr
        self._sock = _udp_socket(bind_ip, local_cmd_port, False, None, bind_device)
        self._cmd_lock = threading.Lock()
        self._state: StateReceiver | None = None
        self.video: VideoReceiver | None = None
        self.last_command_time = 0.0  # monotonic time of the last datagram sent (the 15 s auto-land)
        self._stray_until = 0.0  # replies to `emergency` may still come until then: wait, then drain
        self._closed = False

    # -- sockets ---------------------------------------------------------------------------
    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def _source(self) -> str | None:
        return self.host if self.filter_source else None

    def start_state(self) -> StateReceiver:
        """Listen for state datagrams on ``(bind_ip, state_port)`` (idempotent)."""
        if self._state is None:
            if self.state_port is None:
                raise TelloError(f"Tello {self.name}: state_port is None, no state receiver")
            self._state = StateReceiver(self.bind_ip, self.state_port, self._source(), self.reuse_addr, self.bind_device)
        return self._state

    def start_video(self) -> VideoReceiver:
        """Listen for and decode the video on ``(bind_ip, video_port)`` (idempotent)."""
        if self.video is None:
            if self.video_port is None:
                raise TelloError(f"Tello {self.name}: video_port is None, no video receiver")
            self.video = VideoReceiver(self.bind_ip, self.video_port, self._source(), reuse_addr=self.reuse_addr,
                                       bind_device=self.bind_device)
        return self.video

    # -- commands --------------------------------------------------------------------------
    def _sendto(self, cmd: str) -> None:
        self._sock.sendto(cmd.encode("utf-8"), (self.host, self.cmd_port))
        self.last_command_time = time.monotonic()

    def _drain(self) -> None:
        """Drop replies that arrived after an earlier command timed out (they would shift every
        later reply by one)."""
        self._sock.setblocking(False)
        try:
            while True:
                self._sock.recvfrom(2048)
        except (BlockingIOError, OSError):
            pass
        finally:
            self._sock.setblocking(True)

    def send(self, cmd: str, timeout: float | None = None, retries: int | None = None) -> str:
        """Send ``cmd``, return the reply text; resend after ``timeout`` s up to ``retries`` times.

        Raises :class:`TelloError` (naming the drone and the command) on an ``error``/``unknown``
        reply or when no reply came.
        """
        timeout = self.timeout if timeout is None else float(timeout)
        retries = self.retries if retries is None else max(1, int(retries))
        with self._cmd_lock:
            settle = self._stray_until - time.monotonic()
            if settle > 0:  # a fire-and-forget command that may answer (emergency) was just sent
                time.sleep(settle)
            self._drain()
            for attempt in range(retries):
                self._sendto(cmd)
                reply = self._await_reply(timeout, skip_ok=cmd.rstrip().endswith("?"))
                if reply is None:
                    log.debug("Tello %s: no reply to %r (attempt %d/%d)", self.name, cmd, attempt + 1, retries)
                    continue
                low = reply.lower()
                if low.startswith("error") or low.startswith("unknown command") or low.startswith("out of range"):
                    raise TelloError(f"Tello {self.name}: command {cmd!r} failed: {reply!r}")
                return reply
        raise TelloError(f"Tello {self.name}: no reply to command {cmd!r} after {retries} tries of {timeout:g} s")

    def _await_reply(self, timeout: float, skip_ok: bool = False) -> str | None:
        """The next reply from the drone within ``timeout``; ``skip_ok``: a read command's answer is
        never ``ok``, so an ``ok`` is a late reply to an earlier command and is skipped."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._sock.settimeout(left)
            try:
                data, addr = self._sock.recvfrom(2048)
            except socket.timeout:
                return None
            except OSError:  # e.g. ICMP port unreachable reported on the socket
                time.sleep(min(0.05, max(left, 0.0)))
                continue
            finally:
                self._sock.settimeout(None)
            if addr[0] != self.host:
                continue
            text = data.decode("utf-8", errors="replace").strip()
            if skip_ok and text.lower() == "ok":
                continue
            return text

    def send_nowait(self, cmd: str) -> None:
        """Send without waiting for a reply (``rc``; ``emergency``)."""
        self._sendto(cmd)

    def connect(self) -> str:
        """Start the state receiver and enter SDK mode (``command``)."""
        if self.state_port is not None:
            self.start_state()
        return self.send("command")

    def rc(self, a: float, b: float, c: float, d: float) -> None:
        """``rc a b c d`` (left/right, forward/back, up/down, yaw), clamped to -100..100 integers;
        fire-and-forget."""
        vals = [int(np.clip(round(float(v)), -100, 100)) for v in (a, b, c, d)]
        self.send_nowait("rc {} {} {} {}".format(*vals))

    def takeoff(self, timeout: float | None = None) -> str:
        """Take off; the reply comes when the drone hovers. Sent once: a resent ``takeoff`` while the
        first climbs is answered ``error`` by some firmware."""
        return self.send("takeoff", timeout=self.motion_timeout if timeout is None else timeout, retries=1)

    def land(self, timeout: float | None = None) -> str:
        return self.send("land", timeout=self.motion_timeout if timeout is None else timeout)

    def stop(self, timeout: float | None = None) -> str:
        """Hover where it is (``stop``). Answered at once, so unlike the fire-and-forget ``rc 0 0 0 0``
        it is confirmed, and resent when lost."""
        return self.send("stop", timeout=timeout)

    def streamon(self) -> str:
        """Start the video receiver first (so the first key frame is not missed), then ``streamon``."""
        if self.video_port is not None:
            self.start_video()
        return self.send("streamon")

    def streamoff(self) -> str:
        return self.send("streamoff")

    def emergency(self, repeats: int = 3) -> None:
        """Stop the motors at once. The EDU often does not answer, so no reply is awaited; the
        datagram is sent ``repeats`` times (harmless, and survives a lost datagram). A reply that
        does come would be taken for the next command's: the next :meth:`send` first waits until
        ``stray_window`` s after the emergency, then drops whatever arrived."""
        for _ in range(max(1, repeats)):
            self.send_nowait("emergency")
        self._stray_until = time.monotonic() + self.stray_window

    def query(self, what: str) -> str:
        """A read command: ``query("battery")`` sends ``battery?``."""
        return self.send(what if what.endswith("?") else what + "?")

    def battery(self) -> int:
        return int(float(self.query("battery?")))

    def height(self) -> float:
        """``height?``: height above the take-off point in cm (the drone answers in dm, ``10dm``)."""
        return parse_distance(self.query("height?"))

    def tof(self) -> float:
        """``tof?``: distance to the floor under the drone (time-of-flight sensor) in cm (the drone
        answers in mm, ``801mm``)."""
        return parse_distance(self.query("tof?"))

    # -- state and video -------------------------------------------------------------------
    def state(self) -> tuple[dict[str, Any] | None, float]:
        """The newest state packet, parsed, and its receive time (monotonic); ``(None, 0.0)`` before any."""
        if self._state is None:
            return None, 0.0
        return self._state.latest()

    def wait_state(self, timeout: float = 1.0, newer_than: float | None = None):
        return self.start_state().wait(timeout, newer_than)

    def frame(self) -> tuple[np.ndarray | None, float]:
        """The newest decoded video frame (RGB ``[720, 960, 3]`` on a Tello) and its receive time."""
        if self.video is None:
            return None, 0.0
        return self.video.latest()

    # -- teardown --------------------------------------------------------------------------
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for r in (self._state, self.video):
            if r is not None:
                r.close()
        self._sock.close()

    def __enter__(self) -> "TelloClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"TelloClient({self.name})"
