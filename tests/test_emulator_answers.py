"""The Tello emulator answers as a Tello does: read answers with their units, SDK 3.0 commands
unknown, tilt in the state packets with the quadrotor model, events printed by ``acemsl emulate``.

Everything binds loopback addresses in a 127.x.y.0/24 chosen from the process id (other than the
one of ``test_deploy_tello.py``), with ports probed free.
"""

from __future__ import annotations

import logging
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from acemsl.config import SimConfig
from acemsl.deploy.emulator import TelloEmulator
from acemsl.deploy.tello import TelloClient, TelloError, parse_distance, parse_state

_NET = f"127.{200 + os.getpid() % 50}.{os.getpid() // 50 % 250}"
DRONE, CLIENT = f"{_NET}.21", f"{_NET}.121"
REPO = Path(__file__).resolve().parents[1]


def _free_port(ip: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((ip, 0))
        return s.getsockname()[1]


def _ports() -> dict[str, int]:
    return {"cmd": _free_port(DRONE), "state": _free_port(CLIENT), "video": _free_port(CLIENT)}


def _client(ports: dict[str, int], **kw) -> TelloClient:
    kw.setdefault("timeout", 0.5)
    return TelloClient(DRONE, cmd_port=ports["cmd"], bind_ip=CLIENT, state_port=ports["state"], video_port=None, **kw)


@pytest.fixture(scope="module")
def ports() -> dict[str, int]:
    return _ports()


@pytest.fixture(scope="module")
def emu(ports):
    e = TelloEmulator(1, hosts=[DRONE], cmd_port=ports["cmd"], state_port=ports["state"], video_port=ports["video"],
                      seed=0)
    e.start()
    yield e
    e.close()


@pytest.fixture(autouse=True)
def _fresh(request):
    if "emu" in request.fixturenames:
        request.getfixturevalue("emu").reset()
    yield


def test_parse_distance():
    assert parse_distance("801mm") == pytest.approx(80.1)
    assert parse_distance("10dm") == 100.0 and parse_distance("0dm") == 0.0
    assert parse_distance(" 35cm\r\n") == 35.0 and parse_distance("2m") == 200.0 and parse_distance("42") == 42.0
    with pytest.raises(ValueError):
        parse_distance("ok")


@pytest.mark.slow
def test_read_answers_in_the_drones_formats(emu, ports):
    with _client(ports) as c:
        c.connect()
        # landed: height 0 dm, the time-of-flight sensor sees the floor a few cm below
        assert c.query("height?") == "0dm" and c.height() == 0.0
        tof = c.query("tof?")
        assert re.fullmatch(r"\d+mm", tof) and int(tof[:-2]) >= 100 and c.tof() == int(tof[:-2]) / 10
        assert re.fullmatch(r"-?\d+\.\d\d", c.query("baro?"))
        assert re.fullmatch(r"\d+~\d+C", c.query("temp?"))
        # the SDK 2.0 reads answer bare integers (djitellopy parses them with int())
        for cmd in ("battery?", "speed?", "time?", "wifi?", "sdk?"):
            assert re.fullmatch(r"\d+", c.query(cmd)), cmd
        assert re.fullmatch(r"[0-9A-Z]+", c.query("sn?"))
        assert re.fullmatch(r"pitch:-?\d+;roll:-?\d+;yaw:-?\d+;", c.query("attitude?"))
        acc = c.query("acceleration?")
        assert re.fullmatch(r"agx:-?\d+\.\d\d;agy:-?\d+\.\d\d;agz:-?\d+\.\d\d;", acc)
        assert parse_state(acc)["agz"] == pytest.approx(-1000, abs=20)
        # in the air, at the 1 m hover: about 10 dm and 1000 mm, as the state packet's h and tof (cm)
        assert c.takeoff() == "ok"
        assert re.fullmatch(r"(9|10|11)dm", c.query("height?"))
        assert 90 <= c.tof() <= 110 and 90 <= c.height() <= 110
        s, _ = c.wait_state(1.0, newer_than=time.monotonic())
        assert abs(s["tof"] - c.tof()) <= 5 and abs(float(c.query("baro?")) - s["baro"]) < 0.05
        assert c.land() == "ok"


SDK3_ONLY = ["port 8890 11111", "keepalive", "setfps high", "setbitrate 5", "setresolution high", "downvision 1",
             "motoron", "motoroff", "throwfly", "reboot", "wifisetchannel 6", "multiwifi ssid pass",
             "EXT led 0 0 255", "hardware?", "wifiversion?", "ap?", "ssid?"]


@pytest.mark.slow
def test_sdk3_commands_are_unknown(emu, ports):
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind((CLIENT, 0))
    raw.settimeout(1.0)
    try:
        raw.sendto(b"command", (DRONE, ports["cmd"]))
        assert raw.recvfrom(100)[0] == b"ok"
        for cmd in SDK3_ONLY:
            raw.sendto(cmd.encode(), (DRONE, ports["cmd"]))
            assert raw.recvfrom(200)[0].decode() == f"unknown command: {cmd}"
        # the SDK 2.0 settings still answer ok
        for cmd in ("mon", "moff", "mdirection 2", "speed 50"):
            raw.sendto(cmd.encode(), (DRONE, ports["cmd"]))
            assert raw.recvfrom(100)[0] == b"ok", cmd
    finally:
        raw.close()
    with _client(ports) as c:
        c.connect()
        with pytest.raises(TelloError, match="unknown command: keepalive"):
            c.send("keepalive")


@pytest.mark.slow
def test_events_are_logged(emu, ports, caplog):
    caplog.set_level(logging.INFO, logger="acemsl.deploy.emulator")
    emu.set_faults(0, latency=0.01)
    emu.set_faults(0)
    with _client(ports) as c:
        c.connect()
        assert c.takeoff() == "ok"
        c.emergency()
        assert _wait(lambda: emu.mode(0) == "down", 2.0)
    text = caplog.text
    for event in ("faults latency=0.01", "faults none", "SDK mode", "took off", "emergency, motors off"):
        assert event in text, event


def _wait(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return bool(pred())


@pytest.mark.slow
def test_quadrotor_state_packets_tilt_while_accelerating():
    p = _ports()
    sim = SimConfig(dynamics="quadrotor", decision_period=2, image_size=64)
    with TelloEmulator(1, hosts=[DRONE], cmd_port=p["cmd"], state_port=p["state"], video_port=p["video"],
                       sim=sim) as emu, _client(p) as c:
        c.connect()
        assert c.takeoff() == "ok"
        s, _ = c.wait_state(1.0, newer_than=time.monotonic())
        assert abs(s["pitch"]) <= 1 and abs(s["roll"]) <= 1  # hovering: level
        c.rc(0, 100, 0, 0)  # full forward: nose down (pitch < 0, nose up is positive)
        pitch = [c.wait_state(1.0, newer_than=time.monotonic())[0]["pitch"] for _ in range(5)]
        assert min(pitch) <= -5, pitch
        c.rc(100, 0, 0, 0)  # full right: right side down (roll > 0) while it speeds up to the right
        states = [c.wait_state(1.0, newer_than=time.monotonic())[0] for _ in range(5)]
        assert max(s["roll"] for s in states) >= 3, states
        c.rc(0, 0, 0, 0)
        att = parse_state(c.query("attitude?"))
        assert set(att) == {"pitch", "roll", "yaw"}
        assert c.land() == "ok"
        assert emu.mode(0) == "landed"


_EMULATE = """
import signal, sys
from acemsl.deploy import emulator

# Ctrl-C as in a terminal, even when the tests run as a background job (which starts with SIGINT ignored)
signal.signal(signal.SIGINT, signal.default_int_handler)

class Emulator(emulator.TelloEmulator):
    def __init__(self, n, **kw):
        super().__init__(n, hosts=[{drone!r}], cmd_port={cmd}, state_port={state}, video_port={video},
                         autoland_timeout=2.5, **kw)
        print("physics", kw["sim"].dynamics, kw["sim"].decision_period, flush=True)

emulator.TelloEmulator = Emulator
from acemsl.cli import main
sys.exit(main(["emulate", "--drop-video", "--dynamics", "quadrotor", "--pose-port", "{pose}"]))
"""


@pytest.mark.slow
def test_emulate_prints_its_events():
    p = _ports()
    script = textwrap.dedent(_EMULATE).format(drone=DRONE, pose=_free_port("127.0.0.1"), **p)
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        with _client(p, retries=1) as c:
            deadline = time.monotonic() + 90.0
            while True:  # until the emulator serves
                try:
                    c.connect()
                    break
                except TelloError:
                    assert proc.poll() is None and time.monotonic() < deadline, "acemsl emulate did not start"
            assert c.takeoff() == "ok"
            # no command for 2.5 s: the drone lands by itself
            assert _wait(lambda: c.state()[0] is not None and c.state()[0]["h"] == 0, 20.0)
            time.sleep(0.5)
            assert c.takeoff() == "ok"
            with pytest.raises(TelloError, match="Motor stop"):  # into the floor
                c.send("down 200", timeout=10.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120.0)  # a loaded machine takes its time to shut the servers down
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "Ctrl-C stops" in out
    assert "physics quadrotor 2" in out  # --dynamics reaches the simulator; 25 Hz as TelloEmulator's default
    lines = err.splitlines()
    for event in ("faults drop_video=True", "SDK mode", "took off", "no command for", "landed at", "crashed"):
        assert sum(event in line for line in lines) >= 1, (event, err)
    assert all(re.match(r"\d\d:\d\d:\d\d\.\d{3} ", line) for line in lines if "TelloEmulator" in line), err
