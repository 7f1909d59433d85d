"""The flight loop end to end: emulated Tello (UDP, H.264), decode, ONNX, rc, mocap poses."""

import contextlib
import time

import numpy as np
import pytest

from acemsl.deploy.fly import DroneLink, Flight, Safety, build_vector, square_crop_resize, y_up_to_z_up


class MockPoses:
    """Fixed poses (for tests and dry runs); ``set(name, pos, quat)`` moves them."""

    def __init__(self, poses: dict[str, tuple]):
        self._p = {k: (np.asarray(p, float), np.asarray(q, float), time.monotonic()) for k, (p, q) in poses.items()}

    def set(self, name, pos, quat=(1, 0, 0, 0)):
        self._p[name] = (np.asarray(pos, float), np.asarray(quat, float), time.monotonic())

    def poses(self):
        return dict(self._p)


class EmulatorPoses:
    """Poses of a :class:`~acemsl.deploy.emulator.TelloEmulator`'s drones (its mock mocap stream)."""

    def __init__(self, emulator):
        self.emu = emulator

    def poses(self):
        now = time.monotonic()
        return {k: (np.asarray(p, float), np.asarray(q, float), now) for k, (p, q) in self.emu.poses().items()}


def test_square_crop_and_vector_layout():
    frame = np.zeros((720, 960, 3), np.uint8)
    frame[:, 120:840] = 255  # the centre 720x720 square is white, the margins black
    x = square_crop_resize(frame, 64)
    assert x.shape == (3, 64, 64) and x.min() == 1.0
    pos = np.array([[0.0, 0, 1], [1.0, 0, 1], [0.0, 2, 1]])
    quat = np.tile([1.0, 0, 0, 0], (3, 1))
    v = build_vector(pos, quat, np.zeros((3, 4)), np.array([True, True, False]), 17)
    np.testing.assert_allclose(v[0, 14:], [1, 0, 0])  # drone 2 is inactive: drone 1 is the nearest
    np.testing.assert_allclose(v[0, 7:10], [1, 0, 0])  # forward direction of the identity pose
    assert (v[2] == 0).all() and build_vector(pos, quat, np.zeros((3, 4)), np.ones(3, bool), 14).shape == (3, 14)


def test_y_up_poses_convert_to_z_up():
    p, q = y_up_to_z_up([1.0, 2.0, 3.0], [1, 0, 0, 0])  # 2 m up, 3 m towards +z_motive
    np.testing.assert_allclose(p, [1.0, -3.0, 2.0])
    # a body whose forward (x) axis is level keeps it level
    w, x, y, z = q
    up = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])  # body z in world
    np.testing.assert_allclose(up, [0, -1, 0], atol=1e-9)  # Motive's body z (horizontal) -> our -y


def test_safety_rules():
    s = Safety(bounds=(5, 5, 3))
    ok = dict(frame_age=0.0, pose_age=0.0, battery=80, action=np.zeros(4))
    assert s.check((0, 0, 1), **ok) == "ok"
    assert s.check((2.4, 0, 1), **ok) == "hover"  # outside the geofence margin
    assert s.check((0, 0, 1), **{**ok, "pose_age": 1.0}) == "hover"
    assert s.check((0, 0, 1), **{**ok, "frame_age": 3.0}) == "land"
    assert s.check((0, 0, 1), **{**ok, "battery": 10}) == "land"
    assert s.check((0, 0, 1), **{**ok, "action": np.array([np.nan, 0, 0, 0])}) == "hover"


def test_wrong_model_is_refused_before_takeoff(tmp_path):
    class Policy:
        vector_size, image_size = 9, 64

        def initial_memory(self, n):
            return np.zeros((n, 1, 8), np.float32)

    with pytest.raises(ValueError, match="obs_1 has 9 floats"):
        Flight(Policy(), [], MockPoses({}), target=(0, 0, 1))


@contextlib.contextmanager
def _airborne(host: str, bind: str, seed: int):
    """One emulated Tello on ``host`` (the client bound to ``bind``), connected, streaming and
    hovering after its takeoff, its first video frame decoded: yields ``(emulator, client)``."""
    from acemsl.deploy.emulator import TelloEmulator
    from acemsl.deploy.tello import TelloClient

    emu = TelloEmulator(1, first_host=host, fps=15, seed=seed)
    emu.start()
    client = TelloClient(host, bind_ip=bind, timeout=2.0)
    try:
        client.connect()
        client.streamon()
        client.takeoff()
        deadline = time.monotonic() + 10
        while client.frame()[0] is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert client.frame()[0] is not None, "no video decoded"
        yield emu, client
    finally:
        client.close()
        emu.close()


def _settled_mode(emu, i: int = 0, timeout: float = 10.0) -> str:
    """Drone ``i``'s mode once it has landed or gone down (or the timeout has passed)."""
    deadline = time.monotonic() + timeout
    while emu.mode(i) not in ("landed", "down") and time.monotonic() < deadline:
        time.sleep(0.1)
    return emu.mode(i)


@pytest.mark.slow
def test_shipped_model_flies_an_emulated_tello_to_a_visible_target_and_lands():
    from acemsl.demo import shipped_models
    from acemsl.export import OnnxPolicy

    policy = OnnxPolicy(shipped_models()[1], seed=0)
    with _airborne("127.0.0.61", "127.0.0.161", seed=3) as (emu, client):
        emu.set_target((0.3, 0.0, 1.1), yaw=0.4, edge=0.25)
        flight = Flight(policy, [DroneLink(client, emu.names[0])], EmulatorPoses(emu), target=(0.3, 0.0, 1.1),
                        safety=Safety(bounds=(5, 5, 3)), log=lambda *_: None)
        res = flight.run(timeout=45)
        assert res["reached"], res
        assert min(res["rest_distance"]) <= 0.6, res  # came to rest near the reach distance (0.5 m)
        assert _settled_mode(emu) == "landed", emu.status(0)


@pytest.mark.slow
def test_shipped_swarm_model_flies_two_emulated_tellos_from_one_computer():
    """Two drones, each with its own local bind address (one Wi-Fi adapter each on real hardware).
    Both land: the second one must not keep flying its last rc while the first is landing."""
    from acemsl.demo import shipped_models
    from acemsl.deploy.emulator import TelloEmulator
    from acemsl.deploy.tello import TelloClient
    from acemsl.export import OnnxPolicy

    model = shipped_models()[2]
    emu = TelloEmulator(2, first_host="127.0.0.91", fps=15, seed=4)
    emu.start()
    clients = [TelloClient(f"127.0.0.{91 + i}", bind_ip=f"127.0.1.{91 + i}", timeout=2.0) for i in range(2)]
    try:
        for c in clients:
            c.connect()
            c.streamon()
            c.takeoff()
        start = EmulatorPoses(emu).poses()
        p0 = start[emu.names[0]][0]
        target = (p0[0] + 0.8, p0[1], 1.1)  # in plain view in front of drone 0
        emu.set_target(target, yaw=0.3, edge=0.25)
        deadline = time.monotonic() + 10
        while any(c.frame()[0] is None for c in clients) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert all(c.frame()[0] is not None for c in clients), "no video decoded"
        flight = Flight(OnnxPolicy(model, seed=0), [DroneLink(c, n) for c, n in zip(clients, emu.names)],
                        EmulatorPoses(emu), target=target, safety=Safety(bounds=(5, 5, 3)), log=lambda *_: None)
        res = flight.run(timeout=60)
        assert res["reached"], res
        assert min(res["rest_distance"]) <= 0.6, res
        deadline = time.monotonic() + 10
        while any(emu.mode(i) != "landed" for i in range(2)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert [emu.mode(i) for i in range(2)] == ["landed", "landed"]
    finally:
        for c in clients:
            c.close()
        emu.close()


@pytest.mark.slow
def test_fly_command_against_an_emulator_with_its_pose_stream(capsys):
    from acemsl.cli import main
    from acemsl.demo import shipped_models
    from acemsl.deploy.emulator import TelloEmulator
    from acemsl.deploy.mocap import UdpPoseServer, UdpPoses

    emu = TelloEmulator(1, first_host="127.0.0.71", fps=15, seed=5)
    emu.start()
    server = UdpPoseServer(emu, "127.0.0.1", 0)
    try:
        emu.set_target((0.3, 0.1, 1.1), yaw=0.2, edge=0.25)
        port = server.address[1]
        got = UdpPoses("127.0.0.1", port).poses()
        assert set(got) == {emu.names[0], "target"}
        np.testing.assert_allclose(got["target"][0], (0.3, 0.1, 1.1), atol=1e-6)
        rc = main(["fly", "--model", str(shipped_models()[1]), "--drone", f"tello://127.0.0.71?bind=127.0.0.171&name={emu.names[0]}",
                   "--mocap", f"emulator://127.0.0.1:{port}", "--timeout", "45"])
        assert rc == 0 and "reached the target" in capsys.readouterr().out
    finally:
        server.close()
        emu.close()


def test_unreachable_motion_capture_fails_fast():
    from acemsl.deploy.mocap import open_pose_source

    t0 = time.monotonic()
    with pytest.raises((ConnectionError, TimeoutError, ValueError)):
        open_pose_source("ftp://nowhere")
    assert time.monotonic() - t0 < 1


@pytest.mark.slow
def test_motion_capture_that_never_answers_cannot_hang_the_flight():
    """optitrack/vicon constructors block forever without a server: the child process is abandoned."""
    from acemsl.deploy.mocap import MotionCapturePoses

    t0 = time.monotonic()
    with pytest.raises((TimeoutError, ConnectionError), match="optitrack://127.0.0.1"):
        MotionCapturePoses("optitrack", "127.0.0.1", connect_timeout=3.0)
    assert time.monotonic() - t0 < 8


@pytest.mark.slow
def test_mock_motion_capture_stream_through_the_motioncapture_package():
    from acemsl.deploy.mocap import MotionCapturePoses

    src = MotionCapturePoses("mock", "unused", connect_timeout=10.0, y_up=True,
                             options={"rigid_bodies": "cf1(1,2,3,1,0,0,0)", "frequency": "100"})
    try:
        deadline = time.monotonic() + 5
        poses = {}
        while not poses and time.monotonic() < deadline:
            poses = src.poses()
            time.sleep(0.05)
        assert poses, "no poses from the mock system"
        np.testing.assert_allclose(poses["cf1"][0], [1, -3, 2], atol=1e-6)  # y-up (1, 2, 3) -> z-up
    finally:
        src.close()


class _Freezable:
    """A pose source whose stream can die (``frozen = True``: the last poses, ageing)."""

    def __init__(self, inner):
        self.inner, self.frozen, self.last = inner, False, None

    def poses(self):
        if self.last is None or not self.frozen:
            self.last = self.inner.poses()
        return self.last


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["video", "poses", "loss"])
def test_faults_end_in_a_hover_then_a_safe_landing(fault):
    from acemsl.demo import shipped_models
    from acemsl.deploy.emulator import TelloEmulator
    from acemsl.deploy.tello import TelloClient
    from acemsl.export import OnnxPolicy

    host = {"video": "127.0.0.81", "poses": "127.0.0.82", "loss": "127.0.0.83"}[fault]
    emu = TelloEmulator(1, first_host=host, fps=15, seed=1)
    emu.start()
    client = TelloClient(host, bind_ip=host.replace(".0.", ".1."), timeout=1.0, retries=5)
    try:
        client.connect()
        client.streamon()
        client.takeoff()
        emu.set_target((2.0, -2.0, 2.5), yaw=0.0, edge=0.2)  # far away: the flight cannot end by success
        deadline = time.monotonic() + 10
        while client.frame()[0] is None and time.monotonic() < deadline:
            time.sleep(0.05)
        poses = _Freezable(EmulatorPoses(emu))

        def inject():
            if fault == "video":
                emu.set_faults(drop_video=True)
            elif fault == "poses":
                poses.frozen = True
            else:
                emu.set_faults(packet_loss=0.3)

        seen = []
        flight = Flight(OnnxPolicy(shipped_models()[1], seed=0), [DroneLink(client, emu.names[0])], poses,
                        target=(2.0, -2.0, 2.5), safety=Safety(bounds=(5, 5, 3), stale_hover=0.5, stale_land=2.0))
        orig = flight.step

        def step():
            res = orig()
            seen.append(flight.drones[0].status)
            if len(seen) == 5:  # the fault strikes in flight
                inject()
            return res

        flight.step = step
        # under packet loss the drone flies on (no hover), so the flight is kept short: the shipped
        # policy (1 m/s) crosses B in about 2-3 s and meets the furniture beyond it soon after, a
        # crash that is not the fault under test
        res = flight.run(timeout=12 if fault != "loss" else 2)
        assert not res["reached"]
        if fault in ("video", "poses"):
            assert seen[:5] == ["ok"] * 5 and "hover" in seen and seen[-1] == "land", seen
        deadline = time.monotonic() + 15
        while emu.mode(0) not in ("landed", "down") and time.monotonic() < deadline:
            time.sleep(0.1)
        assert emu.mode(0) == "landed", emu.status(0)  # landed, not crashed
    finally:
        client.close()
        emu.close()


@pytest.mark.slow
def test_a_slow_loop_stops_short_of_the_target_instead_of_coasting_into_it():
    """The loop stops when the drone's predicted resting point is within reach. Without that, a drone
    flying at 1 m/s into a loop slowed to ~4 Hz (a loaded computer) coasts into the target box after
    its stop (measured: 'down', crash: target)."""

    class Straight:  # full speed ahead, in a slow loop
        vector_size, image_size = 17, 16

        def initial_memory(self, n):
            return np.zeros((n, 1, 8), np.float32)

        def __call__(self, img, vec, mem):
            time.sleep(0.15)
            return np.tile(np.array([1.0, 0, 0, 0], np.float32), (len(img), 1)), mem

    with _airborne("127.0.0.75", "127.0.0.175", seed=3) as (emu, client):
        p = emu.poses()[emu.names[0]][0]
        target = (p[0] + 2.0, p[1], p[2])  # 2 m straight ahead, at the drone's height
        emu.set_target(target, yaw=0.0, edge=0.25)
        flight = Flight(Straight(), [DroneLink(client, emu.names[0])], EmulatorPoses(emu), target=target,
                        safety=Safety(bounds=(5, 5, 3)), log=lambda *_: None)
        res = flight.run(timeout=10)
        assert res["reached"], res
        assert _settled_mode(emu) == "landed", emu.status(0)
        # it came to rest near the reach distance, clear of the box (half edge + collision radius)
        assert 0.125 + 0.1 < res["rest_distance"][0] < 0.7, res


def test_landing_waits_for_a_confirmed_stop_when_packets_are_lost():
    """A lost ``rc 0 0 0 0`` is never resent and a lost ``land`` only after 20 s: the flight halts
    each drone with a confirmed ``stop`` first, so it does not fly on while landing."""

    class Lossy:  # every rc is lost; stop and land are answered
        def __init__(self):
            self.moving, self.calls, self.landed_moving = True, [], None

        def rc(self, *a):
            self.calls.append("rc")

        def stop(self):
            self.calls.append("stop")
            self.moving = False
            return "ok"

        def land(self):
            self.calls.append("land")
            self.landed_moving = self.moving
            return "ok"

    class Policy:
        vector_size, image_size = 17, 16

        def initial_memory(self, n):
            return np.zeros((n, 1, 8), np.float32)

    drones = [DroneLink(Lossy(), "d0"), DroneLink(Lossy(), "d1")]
    flight = Flight(Policy(), drones, poses=None, target=(0.0, 0.0, 1.0), log=lambda *_: None)
    flight.land_all()
    for d in drones:
        assert d.client.landed_moving is False and d.landed, d.client.calls
        assert d.client.calls.index("stop") < d.client.calls.index("land")


@pytest.mark.slow
def test_fly_refuses_a_bad_setting_before_anything_takes_off(capsys):
    """``--brake-time`` outside its range stops the command with one line while the drone is still
    on the pad (the flight is built before take-off)."""
    from acemsl.cli import main
    from acemsl.demo import shipped_models
    from acemsl.deploy.emulator import TelloEmulator
    from acemsl.deploy.mocap import UdpPoseServer

    emu = TelloEmulator(1, first_host="127.0.0.72", fps=15, seed=6)
    emu.start()
    server = UdpPoseServer(emu, "127.0.0.1", 0)
    try:
        rc = main(["fly", "--model", str(shipped_models()[1]), "--drone", f"tello://127.0.0.72?bind=127.0.0.172&name={emu.names[0]}",
                   "--mocap", f"emulator://127.0.0.1:{server.address[1]}", "--brake-time", "5", "--timeout", "5"])
        err = capsys.readouterr().err
        assert rc == 2 and "brake_time: 5.0 s is outside [0, 2]" in err and "Traceback" not in err
        assert emu.mode(0) == "landed"
    finally:
        server.close()
        emu.close()
