"""Emulated DJI Tello EDUs (SDK 2.0 over real UDP) backed by one simulator :class:`~acemsl.sim.world.World`.

``TelloEmulator(n)`` serves ``n`` drones from one ``World`` (E = 1, N = n). Drone ``i`` listens on
``(127.0.0.{i+1}, 8889)`` (Linux routes all of 127/8 to loopback; configurable ``first_host`` /
``hosts`` / ``cmd_port``), so several :class:`~acemsl.deploy.tello.TelloClient` from one process
fly several drones, exactly as with one Wi-Fi adapter per real drone. Only loopback addresses are
bound unless ``allow_non_loopback=True``.

Protocol, as the SDK 2.0 guide (``shared/notes/tello-facts.md``):

* Commands before ``command`` are ignored. ``command`` answers ``ok`` and records the sender's
  IP: state datagrams (``state_port``, default 8890) and video (``video_port``, 11111) go to that
  IP. Replies go to the sender's address and port.
* Read commands answer as the drone does: the SDK 2.0 reads integers (``battery?`` %,
  ``speed?`` cm/s, ``time?`` s of flight, ``wifi?``, ``sdk?`` = 20) or a string (``sn?``); the
  older reads carry their unit or are decimals: ``tof?`` in mm (``801mm``), ``height?`` in dm
  (``10dm``), ``temp?`` the range in deg C (``55~57C``), ``baro?`` m with two decimals
  (``0.98``), ``attitude?`` (``pitch:0;roll:0;yaw:0;``) and ``acceleration?``
  (``agx:0.00;agy:0.00;agz:-1000.00;``). Any other read answers ``unknown command: ...``.
* ``rc a b c d`` never answers. The latest ``rc`` holds until the next one (the real drone keeps
  flying its last stick values), while flying and no ``forward``-style move is running.
* ``takeoff`` / ``land`` / ``forward x`` ... / ``cw x`` answer ``ok`` when the manoeuvre ends
  (the client waits accordingly); ``stop`` hovers (a running move answers ``error stopped``);
  ``emergency`` stops the motors at once and, like the EDU usually, does not answer; ``streamon``/``streamoff``,
  ``speed x``, ``mon``/``moff`` (mission-pad prefix ``mid:-1;x:-100;y:-100;z:-100;mpry:0,0,0;``
  in the state), ``mdirection``, ``wifi``/``ap`` answer ``ok`` (no other effect). ``go``,
  ``curve``, ``jump``, ``flip``: ``error not supported by the emulator``. Anything else, the
  SDK 3.0 additions included (``port``, ``keepalive``, ``setfps``/``setbitrate``/``setresolution``,
  ``downvision``, ``motoron``/``motoroff``, ``throwfly``, ``reboot``, ``EXT ...``), answers
  ``unknown command: <the text>``, as an SDK 2.0 Tello does.
* Auto-land after ``autoland_timeout`` (15 s) without any datagram (``rc`` counts) while
  flying; the timer (re)starts when a takeoff reaches its hover. A move running at that moment
  answers ``error landing``.
* Events (a client entering SDK mode, hover after takeoff, landed, auto-land, low-battery
  landing, crash, emergency, fault changes, power cycles) are logged at INFO on this module's
  logger, one line each (``acemsl emulate`` prints them).

Flight model and design decisions:

* **Takeoff semantics.** The sim's drones hover at z = 1 m at their start positions; here each
  starts *landed* on its pad, the floor under its nominal start, at ``landed_height`` (collision
  radius + 2 cm: the floor touches nothing then). ``takeoff`` climbs (P-control on height,
  <= ``takeoff_speed``) to ``takeoff_height`` (default: the sim's start height, 1 m; the real
  Tello hovers at ~0.8-1.2 m) and answers ``ok`` there; ``land`` descends to the pad height
  and snaps to rest (over furniture, a landing is a collision: crash). Landed drones keep
  their camera on (view from the floor), as the real one.
* **Crash** (any collision reported by the World: furniture, wall, floor, ceiling, another drone,
  the target) and **emergency**: the drone is inactive in the World (parked, collides with
  nothing) and "down": movement commands and ``takeoff`` answer ``error Motor stop``, its camera
  sends black frames, ``poses()`` reports it where it went down, on the floor (z = 0).
  :meth:`TelloEmulator.reset` puts drones back on their pads (a power cycle).
* **rc scale and axes** (:func:`~acemsl.deploy.tello.rc_to_velocity`): 100 -> ``rc_speed`` = 1 m/s
  (the policy's v_max) and 100 -> ``rc_yaw_rate`` = 100 deg/s (the sim's ``yaw_rate_max``);
  ``a`` > 0 right = -v_y, ``b`` > 0 forward = +v_x, ``c`` > 0 up = +v_z, ``d`` > 0 clockwise =
  -omega_z, all in the drone's yaw frame (x forward, y left, z up) as ``World.step`` takes them.
  The World's velocity-tracking dynamics (tau = 0.25 s) then give the Tello-like lag.
* **Physics** advances in real time at the World's decision period (default here 2 x 0.02 s =
  25 Hz; pass ``sim`` to change it); if it falls more than a second behind it drops the backlog.
  State datagrams go out at ``state_rate`` (10 Hz) from the same thread.
* **State values** (SDK format exactly, :func:`~acemsl.deploy.tello.format_state`): ``pitch``/``roll``
  /``yaw`` in degrees in the Tello's convention (nose up, right side down, clockwise positive; yaw
  relative to the heading at power-on, i.e. the pad's), from the body attitude of the World's
  dynamics: always level (pitch = roll = 0) with ``SimConfig.dynamics = "velocity"``, tilting
  while accelerating with ``"quadrotor"`` (nose down when speeding up forward, right side down
  when speeding up to the right); ``vgx/vgy/vgz`` cm/s in that power-on
  heading frame with x forward, y right, z down; ``agx/agy/agz`` the accelerometer (specific
  force) in the body frame x forward, y right, z down, in 0.001 g (about -1000 on agz at rest);
  ``tof`` cm to the floor (>= 10), ``h`` cm (0 when landed), ``bat`` %, ``baro`` m (z),
  ``time`` s of motor-on time, ``templ/temph`` a slow rise from 55/57 deg C.
  Battery: -``battery_drain`` %/s flying, -``idle_drain`` %/s on the pad; at 5 % it auto-lands.
* **Camera / FOV.** The sim's square camera (``fovy`` = 55.6 deg, ``TELLO_FOVY_DEG``) is the centre
  720x720 crop of the Tello's 4:3 sensor: 55.6 deg is the sensor's *vertical* field of view.
  MuJoCo's ``fovy`` is vertical and the horizontal extent follows the viewport's aspect, so the
  emulator renders each drone's existing camera into a 960x720 viewport (own GL context and
  ``MjrContext``, :class:`TelloCamera`): horizontal FOV 2 atan(tan(27.8 deg) 4/3) = 70.2 deg,
  diagonal 82.6 deg, the full Tello FOV, and its centre 720x720 crop is exactly the sim's square
  image (tested). This replaces the brief's "square 960 render with fovy = 70.2 deg, crop 720
  rows": same pixels, 25 % fewer rendered, and the World's models stay untouched.
* **Video**: PyAV libx264 per streaming drone (ultrafast, zerolatency, no B-frames, GOP =
  min(30, fps) frames, repeat-headers: every key frame is an IDR with SPS/PPS, and a key frame
  is forced when ``keyframe_interval`` (0.9 s) has passed since the last one, so one arrives at
  least once a second even when rendering lags), ``bitrate`` 3 Mbps, Annex-B bytes split into
  1460-byte datagrams, the last one shorter (a frame whose length is a multiple of 1460 gets a
  trailing zero byte, legal in Annex-B). ``fps`` default 15 (CPU); 30 is the real rate.
* **Fault injection** (constructor or :meth:`TelloEmulator.set_faults`, per drone or all, at run time):
  ``drop_video``, ``drop_state``, ``packet_loss`` (probability per outgoing datagram: replies,
  state, video), ``latency`` (seconds added to every outgoing datagram).
* ``poses()`` (``name -> (xyz, wxyz)``, world frame, z up) feeds a mock motion-capture source;
  ``set_target`` moves the target box.

Uses World internals for one thing: re-placing *one* drone (``World.place_drones`` resets a
whole environment), via ``world.dynamics.reset`` with a per-drone mask, ``world.active`` and
``world._sync``.
"""

from __future__ import annotations

import heapq
import ipaddress
import logging
import math
import random
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field, fields
from fractions import Fraction
from typing import Any

import numpy as np

from acemsl.config import SimConfig
from acemsl.deploy.tello import DATAGRAM_SIZE, RC_SPEED, RC_YAW_RATE, format_state, rc_to_velocity

__all__ = ["TelloEmulator", "Faults", "TelloCamera", "H264Encoder", "packetize", "MODES"]

log = logging.getLogger(__name__)

LANDED, TAKEOFF, FLYING, LANDING, DOWN = "landed", "takeoff", "flying", "landing", "down"
MODES = (LANDED, TAKEOFF, FLYING, LANDING, DOWN)
AIRBORNE = (TAKEOFF, FLYING, LANDING)
_G = 9.81
_MOVES = {"forward": (1, 0, 0), "back": (-1, 0, 0), "left": (0, 1, 0), "right": (0, -1, 0),
          "up": (0, 0, 1), "down": (0, 0, -1)}


@dataclass
class Faults:
    """Fault injection for one emulated drone (all outgoing datagrams: replies, state, video)."""

    drop_video: bool = False
    drop_state: bool = False
    packet_loss: float = 0.0  # probability that an outgoing datagram is dropped
    latency: float = 0.0  # seconds added to every outgoing datagram

    def __post_init__(self) -> None:
        if not 0.0 <= self.packet_loss <= 1.0:
            raise ValueError(f"packet_loss must be in [0, 1], got {self.packet_loss}")
        if self.latency < 0.0:
            raise ValueError(f"latency must be >= 0, got {self.latency}")


def packetize(data: bytes, size: int = DATAGRAM_SIZE) -> list[bytes]:
    """Split one encoded frame into ``size``-byte datagrams, the last one shorter (a frame that
    fills its last datagram exactly gets a trailing zero byte, so that the receiver sees its end)."""
    if len(data) % size == 0:
        data = data + b"\x00"
    return [data[i:i + size] for i in range(0, len(data), size)]


# ---------------------------------------------------------------------------------------------
# camera and encoder


class TelloCamera:
    """Renders drones' forward cameras at ``width x height`` (4:3) with the full Tello FOV.

    Uses each drone's camera of the World's model (``fovy`` = the sensor's vertical FOV, 55.6 deg)
    in a non-square viewport: MuJoCo keeps ``fovy`` vertical and widens the horizontal extent to
    the aspect, 70.2 deg at 4:3. Owns a GL context: create, use and close it in one thread.
    """

    def __init__(self, world, width: int = 960, height: int = 720):
        import mujoco

        from acemsl.sim.camera import offscreen_scene

        self._mj = mujoco
        self.width, self.height = int(width), int(height)
        template = world.model
        template.vis.global_.offwidth = max(template.vis.global_.offwidth, self.width)
        template.vis.global_.offheight = max(template.vis.global_.offheight, self.height)
        self.model = world.models[0]
        self.cam_ids = np.asarray(world.index.drone_cam, dtype=np.int64)
        self.gl, self.con, self.scn, self.opt = offscreen_scene(template, self.width, self.height)
        self.pert = mujoco.MjvPerturb()
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.cam.fixedcamid = int(self.cam_ids[0])
        self.data = mujoco.MjData(self.model)  # private copy: the physics thread keeps its own
        self.rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buf = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def render(self, qpos: np.ndarray, drones, active: np.ndarray, light: float = 1.0) -> dict[int, np.ndarray]:
        """Images ``[H, W, 3]`` uint8 for drone indices ``drones`` at the poses in ``qpos``
        (inactive drones: black); ``light`` scales every light as the World does (I_v)."""
        mj = self._mj
        self.gl.make_current()
        m, d = self.model, self.data
        d.qpos[:] = qpos
        mj.mj_kinematics(m, d)
        mj.mj_camlight(m, d)
        mj.mjv_updateScene(m, d, self.opt, self.pert, self.cam, int(mj.mjtCatBit.mjCAT_ALL), self.scn)
        for i in range(self.scn.nlight):
            lt = self.scn.lights[i]
            lt.diffuse[:] = m.light_diffuse[i] * light
            lt.ambient[:] = m.light_ambient[i] * light
        out = {}
        for n in drones:
            if not active[n]:
                out[n] = np.zeros((self.height, self.width, 3), dtype=np.uint8)
                continue
            self.cam.fixedcamid = int(self.cam_ids[n])
            mj.mjv_updateCamera(m, d, self.cam, self.scn)
            mj.mjr_render(self.rect, self.scn, self.con)
            mj.mjr_readPixels(self._buf, None, self.rect, self.con)
            out[n] = np.ascontiguousarray(self._buf[::-1])
        return out

    def close(self) -> None:
        if getattr(self, "gl", None) is not None:
            try:  # its own context current: MjrContext.free frees the GL objects of the current context
                self.gl.make_current()
                self.con.free()
            except Exception:  # pragma: no cover
                pass
            self.gl.free()
            self.gl = None


class H264Encoder:
    """RGB frames -> H.264 Annex-B access units with PyAV's libx264, tuned like the Tello's stream:
    ultrafast, zerolatency, no B-frames, ``gop`` frames per key frame, SPS/PPS before every key
    frame (repeat-headers), scene-cut off; ``encode(rgb, force_key)`` forces an IDR on demand."""

    def __init__(self, width: int = 960, height: int = 720, fps: float = 15.0, bitrate: int = 3_000_000,
                 gop: int | None = None, threads: int = 1):
        import av

        self._av = av
        self.gop = int(gop or max(1, min(30, round(fps))))
        ctx = av.CodecContext.create("libx264", "w")
        ctx.width, ctx.height = int(width), int(height)
        ctx.pix_fmt = "yuv420p"
        rate = Fraction(fps).limit_denominator(1000)
        ctx.time_base = 1 / rate
        ctx.framerate = rate
        ctx.bit_rate = int(bitrate)
        ctx.gop_size = self.gop
        ctx.max_b_frames = 0
        ctx.options = {
            "preset": "ultrafast",
            "tune": "zerolatency",
            "x264-params": f"keyint={self.gop}:min-keyint=1:scenecut=0:bframes=0:repeat-headers=1:threads={int(threads)}",
        }
        self.ctx = ctx
        self.pts = 0
        self.encode_s = 0.0
        self.frames = 0

    def encode(self, rgb: np.ndarray, force_key: bool = False) -> tuple[bytes, bool]:
        """One frame -> (Annex-B bytes, is a key frame)."""
        t0 = time.perf_counter()
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        frame.pts = self.pts
        self.pts += 1
        if force_key:
            frame.pict_type = self._av.video.frame.PictureType.I
        packets = self.ctx.encode(frame)
        data = b"".join(bytes(p) for p in packets)
        key = any(p.is_keyframe for p in packets)
        self.encode_s += time.perf_counter() - t0
        self.frames += 1
        return data, key

    def close(self) -> None:
        try:
            self.ctx.close()
        except Exception:  # pragma: no cover
            pass


# ---------------------------------------------------------------------------------------------
# per-drone state


@dataclass
class _Drone:
    index: int
    name: str
    host: str
    sn: str
    faults: Faults
    sock: socket.socket | None = None
    mode: str = LANDED
    sdk: bool = False
    client_ip: str | None = None
    rc: tuple[int, int, int, int] = (0, 0, 0, 0)
    last_cmd: float = 0.0
    stream: bool = False
    mission_pad: bool = False
    speed_cm_s: float = 100.0
    battery: float = 100.0
    motor_time: float = 0.0
    goal: tuple | None = None  # ("move", world xyz) or ("turn", [rad left]) while a move command runs
    pending: list = field(default_factory=list)  # reply addresses waiting for the manoeuvre's end
    down_reason: str = ""
    down_pos: np.ndarray | None = None
    down_yaw: float = 0.0
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw0: float = 0.0  # heading at power-on: the Tello's yaw counts from here
    # counters
    commands: int = 0
    replies: int = 0
    states_sent: int = 0
    frames_sent: int = 0
    keyframes_sent: int = 0
    datagrams_dropped: int = 0


class _DelayLine:
    """Sends datagrams after a delay (fault injection: latency), in due order, from one thread."""

    def __init__(self):
        self._heap: list = []
        self._seq = 0
        self._cv = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="tello-emu-delay", daemon=True)
        self._thread.start()

    def put(self, due: float, sock: socket.socket, data: bytes, addr) -> None:
        with self._cv:
            heapq.heappush(self._heap, (due, self._seq, sock, data, addr))
            self._seq += 1
            self._cv.notify()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._stop and (not self._heap or self._heap[0][0] > time.monotonic()):
                    timeout = None if not self._heap else max(0.0, self._heap[0][0] - time.monotonic())
                    self._cv.wait(timeout if timeout is not None else 0.5)
                if self._stop:
                    return
                _, _, sock, data, addr = heapq.heappop(self._heap)
            _sendto(sock, data, addr)

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(timeout=2.0)


def _describe_faults(f: Faults) -> str:
    """``"packet_loss=0.1, latency=0.05"`` (the settings that differ from none), or ``"none"``."""
    on = [f"{x.name}={getattr(f, x.name)}" for x in fields(Faults) if getattr(f, x.name) != x.default]
    return ", ".join(on) or "none"


def _sendto(sock: socket.socket, data: bytes, addr) -> None:
    try:
        sock.sendto(data, addr)
    except OSError:  # closed socket, ICMP port unreachable from an earlier datagram, full buffer
        pass


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _euler_zyx(q: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) rad of a (w, x, y, z) quaternion, ZYX convention in our z-up frame."""
    w, x, y, z = (float(v) for v in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _rotmat(q: np.ndarray) -> np.ndarray:
    from acemsl.sim.dynamics import quat_to_rotmat

    return quat_to_rotmat(np.asarray(q, dtype=np.float64))


# ---------------------------------------------------------------------------------------------
# the emulator


class TelloEmulator:
    """``n_drones`` emulated Tello EDUs on loopback UDP, flying in one simulator World.

    >>> with TelloEmulator(2) as emu:                    # doctest: +SKIP
    ...     c = TelloClient("127.0.0.2", bind_ip="127.0.0.102"); c.connect(); c.takeoff()

    See the module docstring for the protocol, the flight model and the fault injection.
    """

    keyframe_interval = 0.9  # s: force a key frame when none was sent for this long
    low_battery = 5.0  # %: auto-land

    def __init__(
        self,
        n_drones: int = 1,
        *,
        first_host: str = "127.0.0.1",
        hosts: list[str] | None = None,
        names: list[str] | None = None,
        cmd_port: int = 8889,
        state_port: int = 8890,
        video_port: int = 11111,
        sim: SimConfig | None = None,
        seed: int = 0,
        fps: float = 15.0,
        width: int = 960,
        height: int = 720,
        bitrate: int = 3_000_000,
        gop: int | None = None,
        encoder_threads: int = 1,
        state_rate: float = 10.0,
        autoland_timeout: float = 15.0,
        rc_speed: float = RC_SPEED,
        rc_yaw_rate: float = RC_YAW_RATE,
        takeoff_height: float | None = None,
        takeoff_speed: float = 1.0,
        land_speed: float = 0.6,
        landed_height: float | None = None,
        light: float | None = 1.0,
        battery: float = 100.0,
        battery_drain: float = 0.12,
        idle_drain: float = 0.005,
        drop_video: bool = False,
        drop_state: bool = False,
        packet_loss: float = 0.0,
        latency: float = 0.0,
        allow_non_loopback: bool = False,
    ):
        from acemsl.sim.world import World

        n = int(n_drones)
        if not 1 <= n <= 8:
            raise ValueError(f"n_drones must be in [1, 8], got {n}")
        if hosts is None:
            base = ipaddress.ip_address(first_host)
            hosts = [str(base + i) for i in range(n)]
        if len(hosts) != n:
            raise ValueError(f"hosts: need {n} addresses, got {len(hosts)}")
        for h in hosts:
            ip = ipaddress.ip_address(h)
            if not ip.is_loopback and not allow_non_loopback:
                raise ValueError(f"host {h} is not a loopback address; pass allow_non_loopback=True to serve on it")
        if fps <= 0 or state_rate <= 0:
            raise ValueError("fps and state_rate must be > 0")
        names = names or [f"tello{i}" for i in range(n)]
        if len(names) != n:
            raise ValueError(f"names: need {n}, got {len(names)}")
        self.n = n
        self.hosts = list(hosts)
        self.names = list(names)
        self.cmd_port, self.state_port, self.video_port = int(cmd_port), int(state_port), int(video_port)
        self.fps, self.width, self.height = float(fps), int(width), int(height)
        self.bitrate, self.gop, self.encoder_threads = int(bitrate), gop, int(encoder_threads)
        self.state_rate = float(state_rate)
        self.autoland_timeout = float(autoland_timeout)
        self.rc_speed, self.rc_yaw_rate = float(rc_speed), float(rc_yaw_rate)
        self.takeoff_speed, self.land_speed = float(takeoff_speed), float(land_speed)
        self.battery_full = float(battery)
        self.battery_drain, self.idle_drain = float(battery_drain), float(idle_drain)

        base_cfg = sim if sim is not None else SimConfig(decision_period=2, image_size=64)
        cfg = base_cfg.model_copy(update={"n_envs": 1, "n_drones": n, "render_workers": 1})
        self.world = World(cfg, seed=seed)
        self.world.reset(seed=seed)
        if light is not None:
            self.world.light[0] = float(light)
        self.dt = cfg.decision_dt
        r = cfg.collision_radius
        self.landed_height = float(landed_height) if landed_height is not None else r + 0.02
        self.pads = self.world.nominal_start.copy()  # [N, 3], z = the sim's start height
        self.takeoff_height = float(takeoff_height) if takeoff_height is not None else float(self.pads[0, 2])
        self.pads[:, 2] = self.landed_height
        self.pad_yaw = float(self.world.layout.start_yaw)

        self._lock = threading.RLock()
        self._rand = random.Random(seed)
        self._drones = [
            _Drone(i, names[i], hosts[i], f"0TQZEMU{i:07d}",
                   Faults(drop_video, drop_state, float(packet_loss), float(latency)), battery=self.battery_full)
            for i in range(n)
        ]
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._delay: _DelayLine | None = None
        self._running = False
        self.video_error: str | None = None
        self.render_s = 0.0
        self.rendered = 0
        self.encode_s = 0.0
        self.encoded = 0
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "TelloEmulator":
        if self._running:
            return self
        socks = []
        try:
            for d in self._drones:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
                s.bind((d.host, self.cmd_port))
                d.sock = s
        except OSError as err:
            for s in socks:
                s.close()
            raise OSError(err.errno, f"TelloEmulator: cannot bind {d.host}:{self.cmd_port}: {err.strerror}") from err
        self._stop.clear()
        self._delay = _DelayLine()
        now = time.monotonic()
        with self._lock:
            for d in self._drones:
                d.last_cmd = now
        for target, name in ((self._net_loop, "net"), (self._physics_loop, "physics"), (self._video_loop, "video")):
            t = threading.Thread(target=target, name=f"tello-emu-{name}", daemon=True)
            t.start()
            self._threads.append(t)
        self._running = True
        log.info("TelloEmulator: %d drones on %s port %d", self.n, ", ".join(self.hosts), self.cmd_port)
        for d in self._drones:
            if d.faults != Faults():
                log.info("TelloEmulator %s: faults %s", d.name, _describe_faults(d.faults))
        return self

    def stop(self) -> None:
        if not self._running:
            return
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5.0)
        self._threads.clear()
        if self._delay is not None:
            self._delay.close()
            self._delay = None
        for d in self._drones:
            if d.sock is not None:
                d.sock.close()
                d.sock = None
        self._running = False

    def close(self) -> None:
        self.stop()
        self.world.close()

    def __enter__(self) -> "TelloEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ control from Python
    def reset(self, drones=None) -> None:
        """Power-cycle drones (all by default): back on their pads, landed, SDK mode and video off,
        battery full, no crash. Fault settings stay."""
        ids = range(self.n) if drones is None else np.atleast_1d(drones).tolist()
        with self._lock:
            for i in ids:
                d = self._drones[int(i)]
                self._place(d.index, self.pads[d.index], self.pad_yaw)
                d.mode, d.sdk, d.client_ip, d.stream, d.mission_pad = LANDED, False, None, False, False
                d.rc, d.goal, d.pending = (0, 0, 0, 0), None, []
                d.battery, d.motor_time, d.speed_cm_s = self.battery_full, 0.0, 100.0
                d.down_reason, d.down_pos, d.acc = "", None, np.zeros(3)
                d.yaw0 = self.pad_yaw
                d.last_cmd = time.monotonic()
                if self._running:
                    log.info("TelloEmulator %s: power cycled, landed on its pad", d.name)

    def set_faults(self, drone: int | None = None, **faults: Any) -> None:
        """Change fault injection at run time for one drone (index) or all (None):
        ``drop_video``, ``drop_state``, ``packet_loss``, ``latency``. No keywords: clear them."""
        known = {f.name for f in fields(Faults)}
        bad = set(faults) - known
        if bad:
            raise ValueError(f"unknown faults {sorted(bad)}; known: {sorted(known)}")
        ids = range(self.n) if drone is None else [int(drone)]
        with self._lock:
            for i in ids:
                d = self._drones[i]
                values = {k: getattr(d.faults, k) for k in known} if faults else {}
                values.update(faults)
                d.faults = Faults(**values)
                log.info("TelloEmulator %s: faults %s", d.name, _describe_faults(d.faults))

    def faults(self, drone: int) -> Faults:
        return self._drones[drone].faults

    def poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``name -> (position xyz [m], quaternion wxyz)`` in the world frame (z up) of every drone,
        for a mock motion-capture source; a drone that is down lies on the floor where it went down."""
        from acemsl.sim.dynamics import yaw_to_quat

        out = {}
        with self._lock:
            pos, quat = self.world.drone_pos[0], self.world.drone_quat[0]
            for d in self._drones:
                if d.mode == DOWN and d.down_pos is not None:
                    out[d.name] = (d.down_pos.copy(), yaw_to_quat(np.float64(d.down_yaw)))
                else:
                    out[d.name] = (pos[d.index].copy(), quat[d.index].copy())
        return out

    def set_target(self, pos, yaw: float | None = None, edge: float | None = None) -> None:
        """Move the target box (centre xyz in m; yaw rad; cube edge m: default the current ones)."""
        with self._lock:
            w = self.world
            w.set_target(0, np.asarray(pos, dtype=np.float64), float(w.target_yaw[0] if yaw is None else yaw),
                         float(w.target_edge[0] if edge is None else edge), int(w.target_spot[0]))

    @property
    def target_pos(self) -> np.ndarray:
        with self._lock:
            return self.world.target_pos[0].copy()

    def mode(self, drone: int) -> str:
        """``landed``, ``takeoff``, ``flying``, ``landing`` or ``down``."""
        with self._lock:
            return self._drones[drone].mode

    def status(self, drone: int) -> dict[str, Any]:
        with self._lock:
            d = self._drones[drone]
            return {"name": d.name, "host": d.host, "mode": d.mode, "active": bool(self.world.active[0, drone]),
                    "down_reason": d.down_reason, "battery": d.battery, "stream": d.stream, "sdk": d.sdk,
                    "client_ip": d.client_ip, "rc": d.rc, "commands": d.commands, "replies": d.replies,
                    "states_sent": d.states_sent, "frames_sent": d.frames_sent,
                    "keyframes_sent": d.keyframes_sent, "datagrams_dropped": d.datagrams_dropped,
                    "pos": self.world.drone_pos[0, drone].copy(), "yaw": float(self.world.drone_yaw[0, drone])}

    @property
    def timings(self) -> dict[str, float]:
        """Mean render and encode time per frame (ms) so far."""
        return {"render_ms": 1000 * self.render_s / max(self.rendered, 1), "rendered": self.rendered,
                "encode_ms": 1000 * self.encode_s / max(self.encoded, 1), "encoded": self.encoded}

    # ------------------------------------------------------------------ world helpers (lock held)
    def _place(self, i: int, pos, yaw: float) -> None:
        w = self.world
        full_pos = np.array(w.drone_pos, dtype=np.float64)
        full_yaw = np.array(w.drone_yaw, dtype=np.float64)
        full_pos[0, i] = pos
        full_yaw[0, i] = yaw
        mask = np.zeros((1, self.n), dtype=bool)
        mask[0, i] = True
        w.dynamics.reset(full_pos, full_yaw, mask)
        w.active[0, i] = True
        w._sync([0])

    def _motors_off(self, d: _Drone, reason: str) -> list:
        """The drone goes down (emergency, crash): inactive in the World; returns error replies."""
        w = self.world
        p = np.array(w.drone_pos[0, d.index])
        d.down_pos = np.array([p[0], p[1], 0.0])
        d.down_yaw = float(w.drone_yaw[0, d.index])
        d.mode, d.down_reason, d.rc, d.goal = DOWN, reason, (0, 0, 0, 0), None
        if w.active[0, d.index]:
            w.active[0, d.index] = False
            w._sync([0])
        out = [(d, f"error Motor stop ({reason})", a) for a in d.pending]
        d.pending = []
        return out

    # ------------------------------------------------------------------ outgoing datagrams
    def _send(self, d: _Drone, data: bytes, addr) -> None:
        f, sock = d.faults, d.sock
        if sock is None:
            return
        if f.packet_loss > 0.0 and self._rand.random() < f.packet_loss:
            d.datagrams_dropped += 1
            return
        if f.latency > 0.0 and self._delay is not None:
            self._delay.put(time.monotonic() + f.latency, sock, data, addr)
        else:
            _sendto(sock, data, addr)

    def _reply_all(self, replies) -> None:
        for d, text, addr in replies:
            d.replies += 1
            self._send(d, text.encode("utf-8"), addr)

    # ------------------------------------------------------------------ commands
    def _net_loop(self) -> None:
        sel = selectors.DefaultSelector()
        for d in self._drones:
            sel.register(d.sock, selectors.EVENT_READ, d)
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(timeout=0.1):
                    d: _Drone = key.data
                    try:
                        data, addr = d.sock.recvfrom(2048)
                    except OSError:
                        continue
                    text = data.decode("utf-8", errors="replace").strip()
                    try:
                        with self._lock:
                            replies = self._command(d, text, addr)
                    except Exception:  # pragma: no cover - a bad command must not stop the server
                        log.exception("TelloEmulator %s: command %r", d.name, text)
                        replies = [(d, "error", addr)]
                    self._reply_all(replies)
        finally:
            sel.close()

    def _command(self, d: _Drone, text: str, addr) -> list:
        """Handle one command (lock held); returns the replies to send now."""
        d.last_cmd = time.monotonic()
        d.commands += 1
        parts = text.split()
        if not parts:
            return []
        word, args = parts[0].lower(), parts[1:]
        ok = [(d, "ok", addr)]

        def err(msg: str) -> list:
            return [(d, f"error {msg}", addr)]

        if word == "command":
            if not d.sdk or d.client_ip != addr[0]:
                log.info("TelloEmulator %s: SDK mode, client %s:%d", d.name, addr[0], addr[1])
            d.sdk, d.client_ip = True, addr[0]
            return ok
        if not d.sdk:
            return []  # the real drone ignores text commands outside SDK mode
        if word == "rc":
            try:
                vals = tuple(int(np.clip(round(float(v)), -100, 100)) for v in args)
            except ValueError:
                return []
            if len(vals) == 4 and d.mode == FLYING and d.goal is None:
                d.rc = vals
            return []  # rc never answers
        if word.endswith("?"):
            return [(d, self._read(d, word), addr)]
        if word == "emergency":  # no reply, as the EDU usually does (pending moves get an error)
            if d.mode == DOWN:
                return []
            log.info("TelloEmulator %s: emergency, motors off (%s)", d.name, d.mode)
            return self._motors_off(d, "emergency")
        if word == "streamon":
            d.stream = True
            return ok
        if word == "streamoff":
            d.stream = False
            return ok
        if word in ("mon", "moff"):
            d.mission_pad = word == "mon"
            return ok
        if word in ("mdirection", "wifi", "ap"):  # SDK 2.0 settings without an effect here
            return ok
        if word == "speed":
            try:
                v = float(args[0])
            except (IndexError, ValueError):
                return err("invalid speed")
            if not 10 <= v <= 100:
                return err("out of range")
            d.speed_cm_s = v
            return ok
        if word in ("go", "curve", "jump", "flip"):
            return err("not supported by the emulator")
        if word == "takeoff":
            if d.mode == DOWN:
                return err(f"Motor stop ({d.down_reason})")
            if d.mode == LANDED:
                d.mode, d.rc, d.goal = TAKEOFF, (0, 0, 0, 0), None
            if d.mode == TAKEOFF:
                d.pending.append(addr)
                return []
            return err("Already flying")
        if word == "land":
            if d.mode == DOWN:
                return err(f"Motor stop ({d.down_reason})")
            if d.mode == LANDED:
                return ok
            out = []
            if d.mode != LANDING:  # a climbing takeoff or a running move is cancelled
                out = [(d, "error landing", a) for a in d.pending]
                d.pending = []
            d.mode, d.rc, d.goal = LANDING, (0, 0, 0, 0), None
            d.pending.append(addr)
            return out
        if word == "stop":
            if d.mode == DOWN:
                return err(f"Motor stop ({d.down_reason})")
            out = ok
            if d.mode == FLYING:
                if d.goal is not None:
                    out = [(d, "error stopped", a) for a in d.pending] + ok
                    d.pending = []
                d.goal, d.rc = None, (0, 0, 0, 0)
            return out
        if word in _MOVES or word in ("cw", "ccw"):
            if d.mode == DOWN:
                return err(f"Motor stop ({d.down_reason})")
            if d.mode != FLYING:
                return err("Not flying")
            if d.goal is not None:
                return err("busy")
            try:
                x = float(args[0])
            except (IndexError, ValueError):
                return err(f"invalid argument for {word}")
            w = self.world
            if word in _MOVES:
                if not 20 <= x <= 500:
                    return err("out of range")
                yaw = float(w.drone_yaw[0, d.index])
                bx, by, bz = (x / 100.0 * c for c in _MOVES[word])
                c, s = math.cos(yaw), math.sin(yaw)
                goal = np.array(w.drone_pos[0, d.index]) + np.array([c * bx - s * by, s * bx + c * by, bz])
                d.goal = ("move", goal)
            else:
                if not 1 <= x <= 360:
                    return err("out of range")
                sign = -1.0 if word == "cw" else 1.0  # clockwise seen from above = -z
                d.goal = ("turn", [sign * math.radians(x)])  # the angle still to turn (360 works)
            d.rc = (0, 0, 0, 0)
            d.pending.append(addr)
            return []
        return [(d, f"unknown command: {text}", addr)]

    def _read(self, d: _Drone, word: str) -> str:
        """The answer to the read command ``word`` (``battery?`` ...), in the drone's formats."""
        v = self._state_values(d)
        if word == "battery?":
            return str(int(v["bat"]))
        if word == "speed?":
            return str(int(round(d.speed_cm_s)))
        if word == "time?":
            return str(int(v["time"]))
        if word == "wifi?":
            return "90"
        if word == "sdk?":
            return "20"
        if word == "sn?":
            return d.sn
        if word == "height?":  # dm, with the unit: "10dm"
            return f"{int(round(v['h'] / 10.0))}dm"
        if word == "tof?":  # mm, with the unit: "801mm"
            return f"{int(round(v['tof'] * 10.0))}mm"
        if word == "temp?":  # the range low~high in deg C: "55~57C"
            return f"{int(v['templ'])}~{int(v['temph'])}C"
        if word == "baro?":
            return f"{v['baro']:.2f}"
        if word == "attitude?":
            return f"pitch:{int(v['pitch'])};roll:{int(v['roll'])};yaw:{int(v['yaw'])};"
        if word == "acceleration?":
            return f"agx:{v['agx']:.2f};agy:{v['agy']:.2f};agz:{v['agz']:.2f};"
        return f"unknown command: {word}"

    # ------------------------------------------------------------------ state
    def _state_values(self, d: _Drone) -> dict[str, float]:
        """The SDK state fields of drone ``d`` from the sim (lock held). Conventions in the module doc."""
        w, i = self.world, d.index
        if d.mode == DOWN:
            pos, vel, quat = d.down_pos, np.zeros(3), None
            roll = pitch = 0.0
            yaw = d.down_yaw
            acc = np.zeros(3)
        else:
            pos, vel, quat = np.asarray(w.drone_pos[0, i]), np.asarray(w.drone_vel[0, i]), np.asarray(w.drone_quat[0, i])
            roll, pitch, yaw = _euler_zyx(quat)
            acc = d.acc
        z = float(pos[2])
        # velocity in the power-on heading frame, x forward, y right, z down
        c, s = math.cos(d.yaw0), math.sin(d.yaw0)
        vf, vl = c * vel[0] + s * vel[1], -s * vel[0] + c * vel[1]
        # accelerometer: specific force in body FRD, milli-g
        f_world = acc + np.array([0.0, 0.0, _G])
        f_body = (_rotmat(quat).T @ f_world) if quat is not None else np.array([0.0, 0.0, _G])
        ag = np.array([f_body[0], -f_body[1], -f_body[2]]) / _G * 1000.0
        templ = 55.0 + min(25.0, d.motor_time / 20.0)
        return {
            "pitch": -math.degrees(pitch), "roll": math.degrees(roll), "yaw": -math.degrees(_wrap(yaw - d.yaw0)),
            "vgx": 100 * vf, "vgy": -100 * vl, "vgz": -100 * vel[2],
            "templ": templ, "temph": templ + 2.0,
            "tof": max(10.0, 100.0 * z), "h": 0.0 if d.mode in (LANDED, DOWN) else 100.0 * z,
            "bat": max(0.0, math.ceil(d.battery)), "baro": z, "time": d.motor_time,
            "agx": float(ag[0]), "agy": float(ag[1]), "agz": float(ag[2]),
        }

    def _state_datagrams(self) -> list:
        out = []
        with self._lock:
            for d in self._drones:
                if d.client_ip is None or d.faults.drop_state:
                    continue
                pad = {"mid": -1, "x": -100, "y": -100, "z": -100, "mpry": (0, 0, 0)} if d.mission_pad else None
                text = format_state(self._state_values(d), pad)
                d.states_sent += 1
                out.append((d, text.encode("ascii"), (d.client_ip, self.state_port)))
        return out

    # ------------------------------------------------------------------ physics
    def _physics_loop(self) -> None:
        dt = self.dt
        state_dt = 1.0 / self.state_rate
        next_t = next_state = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            wait = min(next_t, next_state) - now
            if wait > 0:
                self._stop.wait(wait)
                continue
            if now >= next_t:
                try:
                    with self._lock:
                        replies = self._step(dt)
                except Exception:  # pragma: no cover - keep serving; the log tells
                    log.exception("TelloEmulator: physics step failed")
                    replies = []
                self._reply_all(replies)
                next_t += dt
                if now - next_t > 1.0:  # more than a second behind: drop the backlog
                    next_t = now + dt
            if now >= next_state:
                for d, data, addr in self._state_datagrams():
                    self._send(d, data, addr)
                next_state += state_dt
                if now - next_state > 1.0:
                    next_state = now + state_dt

    def _step(self, dt: float) -> list:
        """One decision step of the World under the drones' commands (lock held); returns replies."""
        w = self.world
        now = time.monotonic()
        replies: list = []
        pos, yaw, vel0 = np.array(w.drone_pos[0]), np.array(w.drone_yaw[0]), np.array(w.drone_vel[0])
        yaw0 = yaw
        cmd = np.zeros((1, self.n, 4))
        for d in self._drones:
            i = d.index
            if d.mode == FLYING and now - d.last_cmd > self.autoland_timeout:
                log.info("TelloEmulator %s: no command for %.1f s, landing", d.name, now - d.last_cmd)
                replies += [(d, "error landing", a) for a in d.pending]
                d.pending, d.mode, d.rc, d.goal = [], LANDING, (0, 0, 0, 0), None
            if d.mode == FLYING and d.battery <= self.low_battery:
                log.info("TelloEmulator %s: battery %.0f %%, landing", d.name, d.battery)
                replies += [(d, "error low battery", a) for a in d.pending]
                d.pending, d.mode, d.rc, d.goal = [], LANDING, (0, 0, 0, 0), None
            if d.mode == TAKEOFF:
                cmd[0, i, 2] = np.clip(2.0 * (self.takeoff_height - pos[i, 2]), -self.takeoff_speed, self.takeoff_speed)
            elif d.mode == LANDING:
                cmd[0, i, 2] = np.clip(2.0 * (self.landed_height + 0.03 - pos[i, 2]), -self.land_speed, self.land_speed)
            elif d.mode == FLYING and d.goal is not None:
                kind, g = d.goal
                if kind == "move":
                    e = g - pos[i]
                    v = 2.0 * e
                    vmax = d.speed_cm_s / 100.0
                    nv = np.linalg.norm(v)
                    if nv > vmax:
                        v *= vmax / nv
                    c, s = math.cos(yaw[i]), math.sin(yaw[i])
                    cmd[0, i, :3] = (c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2])
                else:
                    cmd[0, i, 3] = np.clip(3.0 * g[0], -self.rc_yaw_rate, self.rc_yaw_rate)
            elif d.mode == FLYING:
                cmd[0, i] = rc_to_velocity(*d.rc, speed=self.rc_speed, yaw_rate=self.rc_yaw_rate)
        rep = w.step(cmd)
        pos, yaw, vel = np.array(w.drone_pos[0]), np.array(w.drone_yaw[0]), np.array(w.drone_vel[0])
        omega = np.array(w.dynamics.omega[0])
        for d in self._drones:
            i = d.index
            d.acc = (vel[i] - vel0[i]) / dt
            if d.mode in AIRBORNE:
                d.motor_time += dt
                d.battery -= self.battery_drain * dt
            elif d.mode == LANDED:
                d.battery -= self.idle_drain * dt
            d.battery = max(d.battery, 0.0)
            if d.mode != DOWN and not w.active[0, i]:
                what = w.category_name(rep.contact_category[0, i]) if rep.collided[0, i] else "collision"
                log.info("TelloEmulator %s: crashed (%s)", d.name, what)
                replies += self._motors_off(d, f"crash: {what}")
                continue
            if d.mode == TAKEOFF and abs(pos[i, 2] - self.takeoff_height) < 0.03 and abs(vel[i, 2]) < 0.1:
                log.info("TelloEmulator %s: took off, hovering at %.2f m", d.name, pos[i, 2])
                d.mode = FLYING
                d.last_cmd = max(d.last_cmd, now)  # the auto-land timer starts at the hover
                replies += [(d, "ok", a) for a in d.pending]
                d.pending = []
            elif d.mode == LANDING and pos[i, 2] <= self.landed_height + 0.05 and abs(vel[i, 2]) < 0.15:
                p = pos[i].copy()
                p[2] = self.landed_height
                self._place(i, p, float(yaw[i]))
                log.info("TelloEmulator %s: landed at (%.2f, %.2f)", d.name, p[0], p[1])
                d.mode = LANDED
                replies += [(d, "ok", a) for a in d.pending]
                d.pending = []
            elif d.mode == FLYING and d.goal is not None:
                kind, g = d.goal
                if kind == "move":
                    done = np.linalg.norm(g - pos[i]) < 0.03 and np.linalg.norm(vel[i]) < 0.1
                else:
                    g[0] -= _wrap(yaw[i] - yaw0[i])
                    done = abs(g[0]) < math.radians(1.0) and abs(omega[i, 2]) < 0.05
                if done:
                    d.goal = None
                    replies += [(d, "ok", a) for a in d.pending]
                    d.pending = []
        return replies

    # ------------------------------------------------------------------ video
    def _video_loop(self) -> None:
        cam: TelloCamera | None = None
        encoders: dict[int, H264Encoder] = {}
        last_key: dict[int, float] = {}
        period = 1.0 / self.fps
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now < next_t:
                    self._stop.wait(next_t - now)
                    continue
                next_t += period
                if now - next_t > period:  # behind: skip frames rather than burst
                    next_t = now + period
                with self._lock:
                    jobs = [d for d in self._drones if d.stream and d.client_ip is not None and not d.faults.drop_video]
                    stopped = [i for i in encoders if not self._drones[i].stream]
                    if jobs:
                        qpos = np.array(self.world.datas[0].qpos)
                        active = np.array(self.world.active[0])
                        light = float(self.world.light[0])
                        dests = {d.index: (d.client_ip, self.video_port) for d in jobs}
                for i in stopped:
                    encoders.pop(i).close()
                    last_key.pop(i, None)
                if not jobs or self.video_error is not None:
                    continue
                if cam is None:
                    try:
                        cam = TelloCamera(self.world, self.width, self.height)
                    except Exception as err:  # no GL: serve everything but video
                        self.video_error = f"cannot render video: {err}"
                        log.error("TelloEmulator: %s", self.video_error)
                        continue
                try:
                    self._video_frame(cam, jobs, qpos, active, light, dests, encoders, last_key)
                except Exception as err:  # pragma: no cover - keep the other services alive
                    self.video_error = f"video failed: {err!r}"
                    log.exception("TelloEmulator: video failed")
        finally:
            for enc in encoders.values():
                enc.close()
            if cam is not None:
                cam.close()

    def _video_frame(self, cam, jobs, qpos, active, light, dests, encoders, last_key) -> None:
        """Render, encode and send one frame of every streaming drone (video thread)."""
        t0 = time.perf_counter()
        images = cam.render(qpos, [d.index for d in jobs], active, light)
        self.render_s += time.perf_counter() - t0
        self.rendered += len(images)
        for d in jobs:
            i = d.index
            enc = encoders.get(i)
            if enc is None:
                try:
                    enc = encoders[i] = H264Encoder(self.width, self.height, self.fps, self.bitrate, self.gop,
                                                    self.encoder_threads)
                except Exception as err:
                    self.video_error = f"cannot encode video: {err}"
                    log.error("TelloEmulator: %s", self.video_error)
                    break
                last_key[i] = -math.inf
            t1 = time.monotonic()
            data, key = enc.encode(images[i], force_key=t1 - last_key[i] >= self.keyframe_interval)
            self.encode_s += time.monotonic() - t1
            self.encoded += 1
            if not data:
                continue
            if key:
                last_key[i] = t1
                d.keyframes_sent += 1
            d.frames_sent += 1
            for chunk in packetize(data):
                self._send(d, chunk, dests[i])
