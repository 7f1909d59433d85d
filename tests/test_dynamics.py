"""Tests for acemsl.sim.dynamics: velocity-tracking model and the quadrotor of paper eq. (1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acemsl.config import QuadrotorConfig, VelocityConfig
from acemsl.sim.dynamics import (
    QuadrotorDynamics,
    VelocityDynamics,
    make_dynamics,
    quat_multiply,
    quat_to_rotmat,
    yaw_to_quat,
)

DT = 0.02


def _yaw_frame_vel(d) -> np.ndarray:
    """World velocity expressed in each drone's yaw frame."""
    c, s = np.cos(d.yaw), np.sin(d.yaw)
    v = d.vel
    return np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)


def _tilt(q: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(quat_to_rotmat(q)[..., 2, 2], -1.0, 1.0))


# --------------------------------------------------------------------------- helpers
def test_omega_matrix_of_paper_is_body_frame_rate():
    """Paper eq. (1)'s Omega(w) q equals q (x) (0, w) for q = (w, x, y, z)."""
    rng = np.random.default_rng(0)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    wx, wy, wz = rng.normal(size=3)
    Om = np.array([[0, -wx, -wy, -wz], [wx, 0, wz, -wy], [wy, -wz, 0, wx], [wz, wy, -wx, 0]])
    np.testing.assert_allclose(Om @ q, quat_multiply(q, np.array([0.0, wx, wy, wz])), atol=1e-14)


# --------------------------------------------------------------------------- velocity model
def test_velocity_step_response_time_constant():
    p = VelocityConfig(a_max=50.0)  # the limit never binds here: the largest step asks 4 m/s^2
    d = VelocityDynamics(p, shape=())
    vs = []
    for _ in range(100):
        d.step(np.array([1.0, 0, 0, 0]), DT)
        vs.append(d.vel[0])
    t63 = (np.argmax(np.array(vs) >= 1 - math.exp(-1)) + 1) * DT
    assert abs(t63 - p.tau) <= 0.2 * p.tau
    assert vs[-1] == pytest.approx(1.0, abs=1e-3)


def test_velocity_acceleration_limit():
    p = VelocityConfig()
    d = VelocityDynamics(p, shape=(2,))
    cmd = np.array([[1.0, 0, 0, 0], [-1.0, 1.0, 1.0, 1.0]])
    prev = d.vel.copy()
    acc = []
    for _ in range(100):
        d.step(cmd, DT)
        acc.append(np.linalg.norm(d.vel - prev, axis=-1) / DT)
        prev = d.vel.copy()
    acc = np.array(acc)
    assert acc.max() <= p.a_max + 1e-9
    assert acc.max() >= 0.99 * p.a_max  # the limit actually binds with default params


def test_velocity_speed_and_yaw_rate_clip():
    p = VelocityConfig()
    d = VelocityDynamics(p, shape=(2,))
    cmd = np.array([[5.0, 0, -5.0, 0.0], [5.0, -5.0, 5.0, 10.0]])
    for _ in range(200):
        d.step(cmd, DT)
        assert np.abs(d.vel[0]).max() <= p.v_max + 1e-12  # no yaw: per-axis clip
        # while turning, yaw-frame components mix in transients; the speed stays clipped
        assert np.linalg.norm(d.vel[1]) <= 1.005 * math.sqrt(3) * p.v_max
    np.testing.assert_allclose(_yaw_frame_vel(d)[1], [p.v_max, -p.v_max, p.v_max], atol=0.02)
    np.testing.assert_allclose(d.vel[0], [p.v_max, 0.0, -p.v_max], atol=1e-3)
    assert d.omega[1, 2] == pytest.approx(p.yaw_rate_max, abs=1e-6)
    assert d.omega[0, 2] == 0.0


def test_velocity_forward_after_yaw_90_moves_plus_y():
    d = VelocityDynamics(shape=())
    d.reset(np.zeros(3), np.array(math.pi / 2))
    for _ in range(100):
        d.step(np.array([0.5, 0, 0, 0]), DT)
    assert d.pos[1] > 0.8 and abs(d.pos[0]) < 1e-9
    assert d.vel[1] == pytest.approx(0.5, abs=1e-3)


def test_velocity_stays_level_and_yaw_tracks():
    d = VelocityDynamics(shape=(3,))
    cmd = np.array([[0.5, 0.2, 0.3, 1.0], [0, 0, 0, -1.0], [1, 1, 1, 0.5]])
    for _ in range(150):
        d.step(cmd, DT)
        q = d.quat
        assert np.all(q[..., 1:3] == 0.0)
        np.testing.assert_array_equal(d.camera_quat, q)
        np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)
        assert np.all(d.omega[..., :2] == 0.0)
    np.testing.assert_allclose(d.omega[..., 2], cmd[:, 3], atol=1e-6)
    np.testing.assert_allclose(_yaw_frame_vel(d)[1], 0.0, atol=1e-9)
    np.testing.assert_allclose(_yaw_frame_vel(d), cmd[:, :3], atol=0.02)  # tracked while turning


def test_velocity_hover_does_not_move():
    d = VelocityDynamics(shape=(2, 2))
    start = np.array([1.0, -2.0, 1.5])
    d.reset(start, np.full((2, 2), 0.3))
    for _ in range(250):
        d.step(np.zeros(4), DT)
    np.testing.assert_array_equal(d.pos, np.broadcast_to(start, (2, 2, 3)))
    np.testing.assert_allclose(d.yaw, 0.3)


# --------------------------------------------------------------------------- quadrotor
@pytest.mark.slow
def test_quadrotor_hover_5s():
    d = QuadrotorDynamics(shape=(2,))
    start = np.array([[0.0, 0.0, 1.0], [1.0, 2.0, 1.5]])
    d.reset(start, np.array([0.0, 2.0]))
    for _ in range(250):
        d.step(np.zeros(4), DT)
    assert np.linalg.norm(d.pos - start, axis=-1).max() < 0.01
    assert np.abs(d.vel).max() < 1e-3


def test_quadrotor_recovers_from_perturbation():
    d = QuadrotorDynamics(shape=())
    q0 = quat_multiply(yaw_to_quat(np.array(0.5)), np.array([math.cos(0.15), math.sin(0.15), 0.0, 0.0]))
    d.set_state(np.array([0, 0, 1.0]), np.array([0.3, -0.2, 0.1]), q0, np.array([0.5, -0.3, 0.2]))
    for _ in range(100):
        d.step(np.zeros(4), DT)
    assert np.linalg.norm(d.vel) < 0.05 and _tilt(d.quat) < 0.02 and abs(d.omega).max() < 0.05


@pytest.fixture(scope="module")
def quad_tracking():
    """One batched run: fwd, lateral, back, up, down, diagonal, yaw rate, fwd + turn, fwd at yaw 90."""
    cmd = np.array([[0.5, 0, 0, 0], [0, 0.5, 0, 0], [-0.5, 0, 0, 0], [0, 0, 0.5, 0],
                    [0, 0, -0.5, 0], [0.35, -0.35, 0.2, 0], [0, 0, 0, 1.0], [0.5, 0, 0, 1.0],
                    [0.5, 0, 0, 0]])
    n = len(cmd)
    yaw0 = np.zeros(n)
    yaw0[-1] = math.pi / 2
    d = QuadrotorDynamics(shape=(n,))
    d.reset(np.array([0, 0, 1.5]), yaw0)
    norms, cam_tilt_early = [], None
    for k in range(100):  # 2 s
        d.step(cmd, DT)
        norms.append(np.linalg.norm(d.quat, axis=-1))
        if k == 4:
            cam_tilt_early = _tilt(d.camera_quat)
    return d, cmd, np.array(norms), cam_tilt_early


def test_quadrotor_tracks_velocity_within_2s(quad_tracking):
    d, cmd, _, _ = quad_tracking
    err = np.abs(_yaw_frame_vel(d) - cmd[:, :3])
    assert err.max() < 0.05, err
    np.testing.assert_allclose(d.vel[-1], [0.0, 0.5, 0.0], atol=0.05)  # forward at yaw 90 -> +y
    assert d.pos[-1, 1] > 0.5 and abs(d.pos[-1, 0]) < 0.02


def test_quadrotor_tracks_yaw_rate(quad_tracking):
    d, cmd, _, _ = quad_tracking
    assert abs(d.omega[6, 2] - 1.0) < 0.05
    assert np.abs(d.omega[:6, 2]).max() < 1e-6
    assert abs(d.yaw[6] - 2.0) < 0.05  # 1 rad/s for 2 s: the heading setpoint integrates the rate


def test_quadrotor_quaternion_unit_and_camera_tilts(quad_tracking):
    d, cmd, norms, cam_tilt_early = quad_tracking
    np.testing.assert_allclose(norms, 1.0, atol=1e-12)
    moving_h = np.linalg.norm(cmd[:, :2], axis=-1) > 0
    assert np.all(cam_tilt_early[moving_h] > 0.05)  # camera pitches/rolls while accelerating
    assert np.all(cam_tilt_early[~moving_h] < 1e-6)  # vertical / yaw-only commands stay level
    np.testing.assert_array_equal(d.camera_quat, d.quat)


def test_quadrotor_forward_accel_pitches_nose_down():
    d = QuadrotorDynamics(shape=())
    for _ in range(5):
        d.step(np.array([0.5, 0, 0, 0]), DT)
    R = quat_to_rotmat(d.camera_quat)
    assert R[2, 0] < -0.05  # camera axis (body x) points below the horizon
    assert d.vel[0] > 0


# --------------------------------------------------------------------------- batching / state
@pytest.mark.parametrize("kind", ["velocity", "quadrotor"])
def test_batched_equals_individual(kind):
    rng = np.random.default_rng(1)
    shape = (3, 2)
    cmd = rng.uniform(-1.5, 1.5, size=shape + (4,))
    pos0 = rng.uniform(-1, 1, size=shape + (3,))
    yaw0 = rng.uniform(-3, 3, size=shape)
    batch = make_dynamics(kind, None, shape)
    batch.reset(pos0, yaw0)
    for _ in range(25):
        batch.step(cmd, DT)
    for idx in np.ndindex(*shape):
        one = make_dynamics(kind, None, ())
        one.reset(pos0[idx], yaw0[idx])
        for _ in range(25):
            one.step(cmd[idx], DT)
        for name in ("pos", "vel", "quat", "omega"):
            np.testing.assert_allclose(getattr(batch, name)[idx], getattr(one, name), rtol=0, atol=1e-12)
    assert not np.allclose(batch.pos[0, 0], batch.pos[1, 1])  # elements really differ


@pytest.mark.parametrize("kind", ["velocity", "quadrotor"])
def test_reset_with_mask(kind):
    d = make_dynamics(kind, None, (3, 2))
    d.reset(np.zeros(3), np.zeros((3, 2)))
    for _ in range(20):
        d.step(np.array([0.5, 0.3, 0.2, 0.5]), DT)
    before = d.get_state()
    mask = np.array([[True, False], [False, False], [False, True]])
    d.reset(np.array([9.0, 8.0, 7.0]), np.full((3, 2), 1.0), mask)
    after = d.get_state()
    for key in ("pos", "vel", "quat", "omega"):
        np.testing.assert_array_equal(after[key][~mask], before[key][~mask])
    np.testing.assert_array_equal(after["pos"][mask], np.tile([9.0, 8.0, 7.0], (2, 1)))
    np.testing.assert_array_equal(after["vel"][mask], 0.0)
    np.testing.assert_array_equal(after["omega"][mask], 0.0)
    np.testing.assert_allclose(after["quat"][mask], np.tile(yaw_to_quat(np.array(1.0)), (2, 1)))
    np.testing.assert_allclose(d.yaw[mask], 1.0)


@pytest.mark.parametrize("kind", ["velocity", "quadrotor"])
def test_state_round_trip_is_deterministic(kind):
    rng = np.random.default_rng(2)
    cmds = rng.uniform(-1, 1, size=(30, 4, 4))
    a = make_dynamics(kind, None, (4,))
    a.reset(rng.uniform(-1, 1, size=(4, 3)), rng.uniform(-3, 3, size=4))
    for c in cmds[:10]:
        a.step(c, DT)
    snap = a.get_state()
    snap_copy = {k: v.copy() for k, v in snap.items()}

    def run(d):
        out = []
        for c in cmds[10:]:
            d.step(c, DT)
            out.append(np.concatenate([d.pos, d.vel, d.quat, d.omega], axis=-1))
        return np.array(out)

    ref = run(a)
    for k in snap:  # get_state returned copies
        np.testing.assert_array_equal(snap[k], snap_copy[k])
    b = make_dynamics(kind, None, (4,))
    b.set_state(**snap)
    np.testing.assert_array_equal(run(b), ref)
    a.set_state(**snap)
    np.testing.assert_array_equal(run(a), ref)


def test_state_views_are_read_only():
    d = QuadrotorDynamics(shape=(2,))
    with pytest.raises(ValueError):
        d.pos[0, 0] = 1.0
    v = VelocityDynamics(VelocityConfig(), shape=(2,))
    with pytest.raises(ValueError):
        v.vel[0, 0] = 1.0
    assert isinstance(QuadrotorConfig().thrust_max, float)


def test_make_dynamics_from_mapping():
    d = make_dynamics("quadrotor", {"k_vel": 2.0, "tilt_max": 0.4}, (2, 3))
    assert isinstance(d, QuadrotorDynamics) and d.params == QuadrotorConfig(k_vel=2.0, tilt_max=0.4)
    assert d.pos.shape == (2, 3, 3) and d.quat.shape == (2, 3, 4) and d.yaw.shape == (2, 3)
    v = make_dynamics("velocity", VelocityConfig(tau=0.5), (4,))
    assert v.params.tau == 0.5 and v.camera_quat.shape == (4, 4)
    with pytest.raises(ValueError):
        make_dynamics("helicopter")
