"""The flight loop end to end: emulated Tello (UDP, H.264), decode, ONNX, rc, mocap poses."""

import math
import time

import numpy as np
import pytest

from acemsl.deploy.fly import DroneLink, EmulatorPoses, Flight, MockPoses, Safety, build_vector, square_crop_resize, y_up_to_z_up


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


def test_shipped_model_flies_an_emulated_tello_to_a_visible_target_and_lands():
    from acemsl.demo import shipped_models
    from acemsl.deploy.emulator import TelloEmulator
    from acemsl.deploy.tello import TelloClient
    from acemsl.export import OnnxPolicy

    model = shipped_models()[1]
    policy = OnnxPolicy(model, seed=0)
    emu = TelloEmulator(1, first_host="127.0.0.61", fps=15, seed=3)
    emu.start()
    client = TelloClient("127.0.0.61", bind_ip="127.0.0.161", timeout=2.0)
    try:
        client.connect()
        client.streamon()
        client.takeoff()
        emu.set_target((0.3, 0.0, 1.1), yaw=0.4, edge=0.25)
        deadline = time.monotonic() + 10
        while client.frame()[0] is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert client.frame()[0] is not None, "no video decoded"
        flight = Flight(policy, [DroneLink(client, emu.names[0])], EmulatorPoses(emu), target=(0.3, 0.0, 1.1),
                        safety=Safety(bounds=(5, 5, 3)), log=lambda *_: None)
        res = flight.run(timeout=45)
        assert res["reached"], res
        assert min(res["distance"]) <= 0.5
        deadline = time.monotonic() + 10
        while emu.mode(0) != "landed" and time.monotonic() < deadline:
            time.sleep(0.1)
        assert emu.mode(0) == "landed"
    finally:
        client.close()
        emu.close()
