"""Tello SDK 2.0 client against the emulator, over real UDP on loopback.

One emulator (2 drones) serves the whole module (``reset()`` between tests). Addresses are in a
127.x.y.0/24 chosen from the process id and ports are probed free, so parallel runs do not
collide; everything binds loopback only.
"""

from __future__ import annotations

import math
import os
import socket
import time

import numpy as np
import pytest

from acemsl.deploy.emulator import TelloEmulator, packetize
from acemsl.deploy.tello import (
    STATE_FIELDS,
    TelloClient,
    TelloError,
    format_state,
    parse_state,
    rc_to_velocity,
    velocity_to_rc,
)

_NET = f"127.{100 + os.getpid() % 100}.{os.getpid() // 100 % 250}"
DRONES = [f"{_NET}.11", f"{_NET}.12"]  # emulated drones
CLIENTS = [f"{_NET}.111", f"{_NET}.112"]  # one client bind address per drone (one "adapter" each)


def _free_port(ips: list[str]) -> int:
    """A UDP port free on every address in ``ips``."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind((ips[0], 0))
            port = s.getsockname()[1]
        try:
            socks = []
            for ip in ips:
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind((ip, port))
            return port
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no free UDP port")


PORTS = {"cmd": _free_port(DRONES), "state": _free_port(CLIENTS), "video": _free_port(CLIENTS)}


@pytest.fixture(scope="module")
def emu():
    e = TelloEmulator(2, hosts=DRONES, cmd_port=PORTS["cmd"], state_port=PORTS["state"], video_port=PORTS["video"],
                      fps=10, seed=0)
    e.start()
    yield e
    e.close()


@pytest.fixture(autouse=True)
def _fresh(request):
    if "emu" in request.fixturenames:
        e = request.getfixturevalue("emu")
        e.set_faults()
        e.autoland_timeout = 15.0
        e.reset()
    yield


def _client(i: int, **kw) -> TelloClient:
    kw.setdefault("timeout", 0.5)
    return TelloClient(DRONES[i], cmd_port=PORTS["cmd"], bind_ip=CLIENTS[i], state_port=PORTS["state"],
                       video_port=PORTS["video"], **kw)


def _wait(pred, timeout: float, dt: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(dt)
    return bool(pred())


def _pos(emu, i: int) -> np.ndarray:
    return emu.poses()[f"tello{i}"][0]


# ------------------------------------------------------------------------------- pure helpers
def test_state_text_roundtrip_and_stick_scale():
    vals = {k: 0 for k, _ in STATE_FIELDS} | {"h": 101, "bat": 87, "baro": 1.2345, "agz": -999.5, "yaw": -45}
    text = format_state(vals)
    assert text.startswith("pitch:0;roll:0;yaw:-45;vgx:0;") and text.endswith(";agz:-999.50;\r\n")
    s = parse_state(text)
    assert list(s) == [k for k, _ in STATE_FIELDS]
    assert s["h"] == 101 and isinstance(s["h"], int) and s["baro"] == pytest.approx(1.23) and s["agz"] == -999.5
    pad = parse_state(format_state(vals, {"mid": -1, "x": -100, "y": -100, "z": -100, "mpry": (0, 0, 0)}))
    assert pad["mid"] == -1 and pad["mpry"] == (0, 0, 0) and pad["bat"] == 87
    # a > 0 right (-y), b forward (+x), c up, d clockwise (-omega_z); 100 -> 1 m/s, 100 deg/s
    np.testing.assert_allclose(rc_to_velocity(50, 100, -20, 100), [1.0, -0.5, -0.2, -math.radians(100)])
    assert velocity_to_rc(1.0, -0.5, -0.2, -math.radians(100)) == (50, 100, -20, 100)
    assert velocity_to_rc(3.0, 0, 0, 0) == (0, 100, 0, 0)
    # a frame ends with a short datagram, even when its length is a multiple of 1460
    assert [len(c) for c in packetize(b"x" * 3000)] == [1460, 1460, 80]
    assert [len(c) for c in packetize(b"x" * 2920)] == [1460, 1460, 1]


def test_refuses_non_loopback():
    with pytest.raises(ValueError, match="loopback"):
        TelloEmulator(1, hosts=["192.168.10.1"])


def test_client_clamps_rc_and_binds_ephemeral():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fake:
        fake.bind((DRONES[0], 0))
        fake.settimeout(1.0)
        with TelloClient(DRONES[0], cmd_port=fake.getsockname()[1], bind_ip=CLIENTS[0], state_port=None,
                         video_port=None) as c:
            assert c.local_address[0] == CLIENTS[0] and c.local_address[1] != 0
            c.rc(150, -200.4, 0, 5.4)
            data, addr = fake.recvfrom(100)
            assert data == b"rc 100 -100 0 5" and addr == c.local_address


# ------------------------------------------------------------------------------- commands
@pytest.mark.slow
def test_command_and_read_replies(emu):
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind((CLIENTS[0], 0))
    raw.settimeout(0.3)
    try:
        raw.sendto(b"battery?", (DRONES[0], PORTS["cmd"]))  # before `command`: ignored
        with pytest.raises(socket.timeout):
            raw.recvfrom(100)
    finally:
        raw.close()
    with _client(0) as c:
        assert c.connect() == "ok"
        assert c.battery() == 100
        assert c.query("sdk") == "20" and c.query("speed?") == "100" and c.query("height?") == "0dm"
        assert c.query("time?") == "0" and int(c.query("wifi?")) > 0 and c.query("sn?").startswith("0TQZ")
        assert parse_state(c.query("attitude?")) == {"pitch": 0, "roll": 0, "yaw": 0}
        with pytest.raises(TelloError, match="unknown command"):
            c.send("foo 1")
        with pytest.raises(TelloError, match="Not flying"):
            c.send("forward 50")
        assert emu.status(0)["client_ip"] == CLIENTS[0]


@pytest.mark.slow
def test_rc_no_reply_moves_and_lands(emu):
    with _client(0) as c:
        c.connect()
        assert c.takeoff() == "ok"
        assert emu.mode(0) == "flying"
        s, _ = c.wait_state(1.0, newer_than=time.monotonic())
        assert 90 <= s["h"] <= 110 and 90 <= s["tof"] <= 110 and 90 <= c.height() <= 110
        yaw = emu.status(0)["yaw"]
        fwd, left = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
        # rc never answers: a later read gets its own reply, and the raw socket sees nothing
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.bind((CLIENTS[0], 0))
            raw.settimeout(0.3)
            raw.sendto(b"rc 0 0 0 0", (DRONES[0], PORTS["cmd"]))
            with pytest.raises(socket.timeout):
                raw.recvfrom(100)
        p0 = _pos(emu, 0)
        c.rc(0, 50, 0, 0)  # forward at 0.5 m/s for 1 s
        time.sleep(1.0)
        c.rc(0, 0, 0, 0)
        assert c.battery() <= 100
        time.sleep(0.8)
        d = _pos(emu, 0) - p0
        assert d[:2] @ fwd == pytest.approx(0.5, abs=0.12) and abs(d[:2] @ left) < 0.05 and abs(d[2]) < 0.05
        p1 = _pos(emu, 0)
        c.rc(50, 0, 0, 0)  # right = -y
        time.sleep(1.0)
        c.rc(0, 0, 0, 0)
        time.sleep(0.8)
        d = _pos(emu, 0) - p1
        assert d[:2] @ left == pytest.approx(-0.5, abs=0.12) and abs(d[:2] @ fwd) < 0.05
        # distance moves answer when done; cw is clockwise seen from above (yaw decreases)
        assert c.send("cw 90", timeout=6.0) == "ok"
        assert math.degrees(emu.status(0)["yaw"] - yaw) == pytest.approx(-90, abs=2)
        s, _ = c.wait_state(1.0, newer_than=time.monotonic())
        assert s["yaw"] == pytest.approx(90, abs=2)
        assert c.land() == "ok"
        assert emu.mode(0) == "landed"
        s, _ = c.wait_state(1.0, newer_than=time.monotonic())
        assert s["h"] == 0


@pytest.mark.slow
def test_state_packets(emu):
    with _client(0) as c:
        c.connect()
        s, t = c.wait_state(1.0)
        assert s is not None and list(s) == [k for k, _ in STATE_FIELDS]
        assert s["h"] == 0 and s["bat"] == 100 and s["tof"] >= 10 and s["agz"] == pytest.approx(-1000, abs=20)
        assert all(isinstance(v, (int, float)) for v in s.values())
        n0 = c._state.count
        time.sleep(1.0)
        assert 6 <= c._state.count - n0 <= 14  # ~10 Hz
        assert c.send("mon") == "ok"
        # a packet built just before "mon" can still arrive after its "ok" (a loaded machine):
        # the next ones, within a second, carry the pad fields
        deadline = time.monotonic() + 1.0
        s, _ = c.wait_state(1.0, newer_than=time.monotonic())
        while s is not None and "mid" not in s and time.monotonic() < deadline:
            s, _ = c.wait_state(1.0, newer_than=time.monotonic())
        assert s["mid"] == -1 and s["mpry"] == (0, 0, 0)
        emu.set_faults(0, drop_state=True)
        time.sleep(0.2)
        n0 = c._state.count
        time.sleep(0.5)
        assert c._state.count == n0


@pytest.mark.slow
def test_video_stream(emu):
    with _client(0) as c:
        c.connect()
        t0 = time.monotonic()
        assert c.streamon() == "ok"
        f, t = c.video.wait_frame(5.0)
        assert f is not None and f.shape == (720, 960, 3) and f.dtype == np.uint8 and f.std() > 5
        assert t - t0 < 3.0
        time.sleep(2.6)
        keys = np.asarray(c.video.keyframe_times)
        assert len(keys) >= 3 and np.diff(keys).max() < 1.15  # a key frame at least once a second
        assert c.video.stats["errors"] == 0 and c.video.frames >= 15
        frame = c.frame()[0]
        # the full Tello FOV: the centre 720x720 crop is the sim's square camera image
        import cv2

        from acemsl.config import SimConfig
        from acemsl.sim.world import World

        w = World(SimConfig(n_drones=2, image_size=96), seed=0)
        try:
            w.reset(seed=0)
            w.light[0] = emu.world.light[0]
            w.set_target(0, emu.target_pos, float(emu.world.target_yaw[0]), float(emu.world.target_edge[0]))
            w.place_drones(np.array(emu.world.drone_pos)[None, 0], np.array(emu.world.drone_yaw)[None, 0])
            sim = w.render()["rgb"][0, 0].astype(float)
        finally:
            w.close()

        def crop(x0):
            return cv2.resize(frame[:, x0:x0 + 720], (96, 96), interpolation=cv2.INTER_AREA).astype(float)

        err = np.abs(crop(120) - sim).mean()
        assert err < 8 and err < 0.5 * np.abs(crop(60) - sim).mean()
        emu.set_faults(0, drop_video=True)
        time.sleep(0.3)
        n0 = c.video.datagrams
        time.sleep(0.5)
        assert c.video.datagrams == n0
        emu.set_faults(0)
        assert c.streamoff() == "ok"


@pytest.mark.slow
def test_two_drones_from_one_process(emu):
    # same state/video port numbers on two local addresses, as with one Wi-Fi adapter per drone
    with _client(0, filter_source=False) as a, _client(1, filter_source=False) as b:
        a.connect()
        b.connect()
        b.start_video()  # listening, but drone 1 does not stream
        a.streamon()
        assert a.takeoff() == "ok"
        fa, _ = a.video.wait_frame(3.0)
        assert fa is not None and fa.shape == (720, 960, 3)
        sa, _ = a.wait_state(1.0, newer_than=time.monotonic())
        sb, _ = b.wait_state(1.0, newer_than=time.monotonic())
        assert sa["h"] >= 90 and sb["h"] == 0 and emu.mode(1) == "landed"
        assert b.video.datagrams == 0  # drone 0's video never reaches client 1
        p1 = _pos(emu, 1)
        a.rc(0, 0, 40, 0)
        b.rc(0, 0, 40, 0)  # ignored: drone 1 is landed
        time.sleep(0.5)
        a.rc(0, 0, 0, 0)
        np.testing.assert_allclose(_pos(emu, 1), p1)
        assert b.streamon() == "ok"
        fb, _ = b.video.wait_frame(3.0)
        assert fb is not None and fb.shape == (720, 960, 3)
        assert not np.array_equal(fa, fb)
        n_a = a.video.frames
        time.sleep(0.5)
        assert a.video.frames > n_a  # both streams at once
        assert a.video.dropped_source == 0 and b.video.dropped_source == 0
        assert emu.status(0)["client_ip"] == CLIENTS[0] and emu.status(1)["client_ip"] == CLIENTS[1]


@pytest.mark.slow
def test_autoland(emu):
    emu.autoland_timeout = 1.0
    with _client(0) as c:
        c.connect()
        c.takeoff()
        assert emu.mode(0) == "flying"
        assert _wait(lambda: emu.mode(0) == "landing", 1.6)
        assert _wait(lambda: emu.mode(0) == "landed", 4.0)
        s, _ = c.wait_state(1.0, newer_than=time.monotonic())
        assert s["h"] == 0


@pytest.mark.slow
def test_packet_loss_and_latency(emu):
    emu.set_faults(0, packet_loss=1.0)
    with _client(0, timeout=0.2, retries=2) as c:
        n0 = emu.status(0)["commands"]
        with pytest.raises(TelloError) as err:
            c.battery()
        assert DRONES[0] in str(err.value) and "battery?" in str(err.value) and "2 tries" in str(err.value)
        assert emu.status(0)["commands"] - n0 == 2  # the command was resent
        emu.set_faults(0, latency=0.3)  # faults add up until cleared
        assert emu.faults(0).packet_loss == 1.0 and emu.faults(0).latency == 0.3
        emu.set_faults(0)
        emu.set_faults(0, latency=0.3)
        t = time.monotonic()
        assert c.send("command", timeout=1.0) == "ok"
        assert 0.3 <= time.monotonic() - t < 0.9


@pytest.mark.slow
def test_emergency(emu):
    with _client(0) as c:
        c.connect()
        c.takeoff()
        c.emergency()
        assert _wait(lambda: emu.mode(0) == "down", 0.5)
        assert not emu.world.active[0, 0] and emu.status(0)["down_reason"] == "emergency"
        assert _pos(emu, 0)[2] == 0.0
        with pytest.raises(TelloError, match="Motor stop"):
            c.send("forward 50")
        with pytest.raises(TelloError, match="Motor stop"):
            c.takeoff()
        s, _ = c.wait_state(1.0, newer_than=time.monotonic())
        assert s["h"] == 0
    emu.reset([0])
    assert emu.world.active[0, 0] and emu.mode(0) == "landed"


@pytest.mark.slow
def test_crash_makes_drone_inactive(emu):
    with _client(0) as c:
        c.connect()
        c.takeoff()
        c.rc(0, -100, 0, 0)  # backwards into the start wall, ~0.45 m behind
        assert _wait(lambda: emu.mode(0) == "down", 3.0)
        assert not emu.world.active[0, 0] and "wall" in emu.status(0)["down_reason"]
        with pytest.raises(TelloError, match="Motor stop"):
            c.send("forward 50")
        assert emu.world.active[0, 1] and emu.mode(1) == "landed"


@pytest.mark.slow
def test_close_joins_threads():
    import threading

    before = set(threading.enumerate())
    ports = {"cmd": _free_port([f"{_NET}.21"]), "state": _free_port([f"{_NET}.121"])}
    with TelloEmulator(1, first_host=f"{_NET}.21", cmd_port=ports["cmd"], state_port=ports["state"],
                       video_port=PORTS["video"]) as e:
        with TelloClient(f"{_NET}.21", cmd_port=ports["cmd"], bind_ip=f"{_NET}.121", state_port=ports["state"],
                         video_port=PORTS["video"]) as c:
            c.connect()
            c.start_video()
            assert c.wait_state(1.0)[0] is not None
        assert e.status(0)["sdk"]
    left = [t for t in threading.enumerate() if t not in before and t.is_alive()]
    assert not left, left
