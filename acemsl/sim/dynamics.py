"""Drone dynamics: a fast velocity-tracking model and the 6-DoF quadrotor of paper eq. (1).

Conventions: world frame x forward, y left, z up; metres, seconds, radians; quaternions
(w, x, y, z). Every array is batched over an arbitrary leading ``shape`` (e.g. ``(E, N)``) with
the component axis last; nothing loops over drones (only over integration substeps).

Command (both models): ``cmd[..., 0:3]`` = desired velocity (v_x, v_y, v_z) in m/s in the
drone's *yaw frame* (body x rotated by yaw only, z up, so v_z is vertical), ``cmd[..., 3]`` =
desired yaw rate in rad/s (positive = counter-clockwise seen from above). Commands are clipped
inside: each velocity axis to +-v_max, the yaw rate to +-yaw_rate_max. The defaults approximate
a DJI Tello EDU driven by its SDK ``rc`` velocity commands (about 1 m/s usable speed in the
paper's indoor setting, yaw rate up to 100 deg/s); neither model identifies its motors.

* :class:`VelocityDynamics` (default, fast): first-order velocity and yaw-rate tracking with
  acceleration limits; the drone stays level, so ``quat`` and ``camera_quat`` are yaw-only.
* :class:`QuadrotorDynamics`: paper eq. (1) driven through a cascade velocity -> attitude ->
  body-rate controller; the body (and the camera rigidly fixed to it) tilts while accelerating.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, Mapping

import numpy as np

from acemsl.config import QuadrotorConfig, VelocityConfig

__all__ = [
    "Dynamics",
    "VelocityDynamics",
    "QuadrotorDynamics",
    "make_dynamics",
    "quat_multiply",
    "quat_to_rotmat",
    "quat_to_yaw",
    "yaw_to_quat",
    "wrap_angle",
]


# --------------------------------------------------------------------------- quaternion helpers
def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def yaw_to_quat(yaw: np.ndarray) -> np.ndarray:
    """Yaw-only (level) quaternion (w, x, y, z) for a yaw angle about world z; shape (..., 4)."""
    half = 0.5 * np.asarray(yaw, dtype=np.float64)
    z = np.zeros_like(half)
    return np.stack([np.cos(half), z, z, np.sin(half)], axis=-1)


def quat_to_yaw(q: np.ndarray) -> np.ndarray:
    """Heading (ZYX yaw, rad) of quaternions (w, x, y, z)."""
    w, x, y, z = (q[..., i] for i in range(4))
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a (x) b of quaternions (w, x, y, z), broadcast over leading axes."""
    aw, ax, ay, az = (a[..., i] for i in range(4))
    bw, bx, by, bz = (b[..., i] for i in range(4))
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix R (body -> world, columns = body axes in world) of unit quaternions."""
    w, x, y, z = (q[..., i] for i in range(4))
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


def _yaw_frame_to_world(cmd_v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate yaw-frame vectors (..., 3) to the world frame by yaw (...)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * cmd_v[..., 0] - s * cmd_v[..., 1],
                     s * cmd_v[..., 0] + c * cmd_v[..., 1],
                     cmd_v[..., 2]], axis=-1)


def _n_substeps(dt: float, h_max: float) -> int:
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0, got {dt}")
    return max(1, int(math.ceil(dt / h_max - 1e-9)))


# --------------------------------------------------------------------------- base class
class Dynamics(ABC):
    """Batched drone dynamics. State arrays are float64 with shape ``(*shape, k)``.

    ``pos`` (3, world, m), ``vel`` (3, world, m/s), ``quat`` (4, body attitude, w x y z),
    ``omega`` (3, body-frame angular velocity, rad/s), ``yaw`` (heading, rad, shape ``shape``),
    ``camera_quat`` (4, orientation of the forward camera). The properties return read-only views
    of the live state (copy them to keep a snapshot); :meth:`get_state` returns copies.
    """

    def __init__(self, params: Any, shape: tuple[int, ...]):
        self.params = params
        self.shape = tuple(int(s) for s in shape)
        self._pos = np.zeros(self.shape + (3,))
        self._vel = np.zeros(self.shape + (3,))
        self._omega = np.zeros(self.shape + (3,))
        self.reset(np.zeros(self.shape + (3,)), np.zeros(self.shape))

    # -- state views
    @property
    def pos(self) -> np.ndarray:
        return _readonly(self._pos)

    @property
    def vel(self) -> np.ndarray:
        return _readonly(self._vel)

    @property
    def omega(self) -> np.ndarray:
        return _readonly(self._omega)

    @property
    @abstractmethod
    def quat(self) -> np.ndarray: ...

    @property
    @abstractmethod
    def yaw(self) -> np.ndarray: ...

    @property
    @abstractmethod
    def camera_quat(self) -> np.ndarray: ...

    @abstractmethod
    def travel_bound(self, speed, t: float):
        """An upper bound on how far (m) a drone now at ``speed`` (m/s) can move in ``t`` seconds
        under any command, as this integrator computes it (used by the world's collision broad phase)."""

    # -- helpers
    def _mask(self, mask: np.ndarray | None) -> np.ndarray:
        if mask is None:
            return np.ones(self.shape, dtype=bool)
        return np.broadcast_to(np.asarray(mask, dtype=bool), self.shape)

    def _clip_cmd(self, cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cmd = np.broadcast_to(np.asarray(cmd, dtype=np.float64), self.shape + (4,))
        p = self.params
        return np.clip(cmd[..., :3], -p.v_max, p.v_max), np.clip(cmd[..., 3], -p.yaw_rate_max, p.yaw_rate_max)

    # -- interface
    @abstractmethod
    def reset(self, pos: np.ndarray, yaw: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Place drones at ``pos`` with heading ``yaw``, at rest and level, where ``mask`` is True."""

    @abstractmethod
    def step(self, cmd: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` seconds under the yaw-frame velocity command ``cmd`` (..., 4)."""

    @abstractmethod
    def set_state(self, pos: np.ndarray, vel: np.ndarray, quat: np.ndarray, omega: np.ndarray,
                  **extra: np.ndarray) -> None:
        """Restore a state; ``set_state(**get_state())`` round-trips exactly (extras included)."""

    @abstractmethod
    def get_state(self) -> dict[str, np.ndarray]:
        """Copies of the full state (pos, vel, quat, omega and model-specific extras)."""


# --------------------------------------------------------------------------- velocity model
class VelocityDynamics(Dynamics):
    """Level drone that tracks the commanded yaw-frame velocity (fast default model).

    Per substep h (at most 0.02 s): the world-frame velocity moves toward the commanded one
    (yaw-frame command rotated by the current yaw) by the exact first-order factor
    ``1 - exp(-h / tau)``, plus the feed-forward ``h * yaw_rate * e_z x v_des`` so that a
    yaw-frame command is also tracked while turning (the centripetal part counts toward the
    limit), with the change limited to ``a_max * h`` in 3-D norm; the yaw rate
    likewise with ``tau_yaw`` and ``yaw_acc_max``. Position and yaw integrate with the trapezoid
    rule. Roll and pitch are always zero, so ``quat == camera_quat`` is yaw-only and
    ``omega = (0, 0, yaw_rate)``. Approximates a Tello EDU under SDK velocity (``rc``) control.
    """

    max_substep = 0.02

    def __init__(self, params: VelocityConfig | None = None, shape: tuple[int, ...] = ()):
        self._yaw = np.zeros(tuple(shape))
        super().__init__(params if params is not None else VelocityConfig(), shape)

    @property
    def yaw(self) -> np.ndarray:
        return _readonly(self._yaw)

    @property
    def quat(self) -> np.ndarray:
        return _readonly(yaw_to_quat(self._yaw))

    @property
    def camera_quat(self) -> np.ndarray:
        return self.quat

    def travel_bound(self, speed, t: float):
        # |dv| <= a_max h per substep and the trapezoid rule: at most |v| t + a_max t^2 / 2
        return np.asarray(speed) * t + 0.5 * self.params.a_max * t * t

    def reset(self, pos, yaw, mask=None) -> None:
        m = self._mask(mask)
        m3 = m[..., None]
        self._pos = np.where(m3, np.broadcast_to(np.asarray(pos, np.float64), self._pos.shape), self._pos)
        self._vel = np.where(m3, 0.0, self._vel)
        self._omega = np.where(m3, 0.0, self._omega)
        self._yaw = np.where(m, wrap_angle(np.broadcast_to(yaw, self.shape)), self._yaw)

    def step(self, cmd, dt: float) -> None:
        p = self.params
        v_cmd, r_cmd = self._clip_cmd(cmd)
        n = _n_substeps(dt, self.max_substep)
        h = dt / n
        k_v = -math.expm1(-h / p.tau)
        k_r = -math.expm1(-h / p.tau_yaw)
        dv_max, dr_max = p.a_max * h, p.yaw_acc_max * h
        for _ in range(n):
            v_des = _yaw_frame_to_world(v_cmd, self._yaw)
            r = self._omega[..., 2]
            dv = (v_des - self._vel) * k_v  # exact first-order step ...
            dv[..., 0] -= h * r * v_des[..., 1]  # ... plus feed-forward r e_z x v_des of the
            dv[..., 1] += h * r * v_des[..., 0]  # setpoint turning with the heading
            norm = np.linalg.norm(dv, axis=-1, keepdims=True)
            dv *= np.minimum(1.0, dv_max / np.maximum(norm, 1e-12))
            dr = np.clip((r_cmd - r) * k_r, -dr_max, dr_max)
            v_new, r_new = self._vel + dv, r + dr
            self._pos = self._pos + 0.5 * h * (self._vel + v_new)
            self._yaw = wrap_angle(self._yaw + 0.5 * h * (r + r_new))
            self._vel = v_new
            self._omega = np.zeros_like(self._omega)
            self._omega[..., 2] = r_new

    def set_state(self, pos, vel, quat, omega, yaw=None, **extra) -> None:
        """``quat`` must be level (only its yaw is used); ``yaw`` (exact, from get_state) wins."""
        self._pos = np.array(np.broadcast_to(pos, self._pos.shape), dtype=np.float64)
        self._vel = np.array(np.broadcast_to(vel, self._vel.shape), dtype=np.float64)
        om = np.array(np.broadcast_to(omega, self._omega.shape), dtype=np.float64)
        om[..., :2] = 0.0
        self._omega = om
        y = quat_to_yaw(np.asarray(quat, np.float64)) if yaw is None else yaw
        self._yaw = np.array(np.broadcast_to(y, self.shape), dtype=np.float64)

    def get_state(self) -> dict[str, np.ndarray]:
        return {"pos": self._pos.copy(), "vel": self._vel.copy(), "quat": yaw_to_quat(self._yaw),
                "omega": self._omega.copy(), "yaw": self._yaw.copy()}


# --------------------------------------------------------------------------- quadrotor model
class QuadrotorDynamics(Dynamics):
    """6-DoF quadrotor, paper eq. (1), with mass-normalised collective thrust f and body rates:

        p_dot = v,   v_dot = R(q) [0, 0, f] + [0, 0, -g],   q_dot = 0.5 * Omega(omega_B) q,
        Omega(w) = [[0, -wx, -wy, -wz], [wx, 0, wz, -wy], [wy, -wz, 0, wx], [wz, wy, -wx, 0]].

    With q = (w, x, y, z) the paper's Omega(w) q equals q (x) (0, w) (Hamilton product), i.e.
    omega_B is the body-frame angular velocity as written: no correction was needed. It is
    integrated exactly for rates constant over a substep, q <- q (x) exp(0.5 * omega_B * h), then
    renormalised.

    Inputs u = (f, wx, wy, wz) come from a cascade controller evaluated every substep:
    1. velocity loop: a_des = k_vel * (v_d - v) + yaw_dot e_z x v_d + [0, 0, g], v_d = R_yaw v_cmd
       (feed-forward of the setpoint turning with the heading, gravity compensation);
    2. thrust: a_des tilt clipped to tilt_max (horizontal part shrunk), f = a_des . b3 (current
       body z) clipped to [0, thrust_max];
    3. attitude: desired R_d from b3_d = a_des / |a_des| and the desired heading yaw_d, which
       integrates the yaw-rate command (kept within 0.5 rad of the actual yaw: no wind-up);
    4. rates: omega_c = -k_att * vee(R_d^T R - R^T R_d) / 2 + R^T [0, 0, yaw_rate_cmd]
       (yaw-rate feed-forward), clipped per axis to body_rate_max; the actual body rates follow
       with a first-order lag tau_rate (the paper's "high-bandwidth controller").
    Velocity and position use semi-implicit Euler. The camera is rigidly mounted looking along
    body x, so ``camera_quat == quat`` (it pitches down when accelerating forward). Approximates
    a Tello EDU (about 1 m/s, 100 deg/s yaw) without identified motor or drag terms.
    """

    _YAW_LEAD_MAX = 0.5  # rad, |yaw_d - yaw| bound

    def __init__(self, params: QuadrotorConfig | None = None, shape: tuple[int, ...] = ()):
        self._quat = np.zeros(tuple(shape) + (4,))
        self._yaw_des = np.zeros(tuple(shape))
        super().__init__(params if params is not None else QuadrotorConfig(), shape)

    @property
    def quat(self) -> np.ndarray:
        return _readonly(self._quat)

    @property
    def yaw(self) -> np.ndarray:
        return quat_to_yaw(self._quat)

    @property
    def camera_quat(self) -> np.ndarray:
        return self.quat

    def travel_bound(self, speed, t: float):
        # |R f e_z - g e_z| <= f_max + g = a; semi-implicit Euler with substeps h <= p.substep moves
        # at most |v| t + a t (t + h) / 2
        p = self.params
        return np.asarray(speed) * t + 0.5 * (p.thrust_max + p.g) * t * (t + p.substep)

    def reset(self, pos, yaw, mask=None) -> None:
        m = self._mask(mask)
        m3 = m[..., None]
        yaw = wrap_angle(np.broadcast_to(yaw, self.shape))
        self._pos = np.where(m3, np.broadcast_to(np.asarray(pos, np.float64), self._pos.shape), self._pos)
        self._vel = np.where(m3, 0.0, self._vel)
        self._omega = np.where(m3, 0.0, self._omega)
        self._quat = np.where(m3, yaw_to_quat(yaw), self._quat)
        self._yaw_des = np.where(m, yaw, self._yaw_des)

    def _control(self, v_cmd: np.ndarray, r_cmd: np.ndarray, h: float) -> tuple[np.ndarray, ...]:
        """Cascade controller: returns (f, omega_c, b3 = current body z in world)."""
        p = self.params
        R = quat_to_rotmat(self._quat)
        yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
        v_des = _yaw_frame_to_world(v_cmd, yaw)
        a = p.k_vel * (v_des - self._vel)
        yaw_dot = np.einsum("...j,...j->...", R[..., 2, :], self._omega)  # world-z rate
        a[..., 0] -= yaw_dot * v_des[..., 1]  # feed-forward of the turning setpoint
        a[..., 1] += yaw_dot * v_des[..., 0]
        a[..., 2] = np.maximum(a[..., 2] + p.g, 0.1 * p.g)
        a_h = np.linalg.norm(a[..., :2], axis=-1)
        scale = np.minimum(1.0, a[..., 2] * math.tan(p.tilt_max) / np.maximum(a_h, 1e-12))
        a[..., :2] *= scale[..., None]
        b3 = R[..., :, 2]
        f = np.clip(np.sum(a * b3, axis=-1), 0.0, p.thrust_max)
        # desired attitude
        lead = np.clip(wrap_angle(self._yaw_des + r_cmd * h - yaw), -self._YAW_LEAD_MAX, self._YAW_LEAD_MAX)
        self._yaw_des = wrap_angle(yaw + lead)
        b3d = a / np.linalg.norm(a, axis=-1, keepdims=True)
        b1c = np.stack([np.cos(self._yaw_des), np.sin(self._yaw_des), np.zeros_like(yaw)], axis=-1)
        b2d = np.cross(b3d, b1c)
        b2d /= np.linalg.norm(b2d, axis=-1, keepdims=True)
        b1d = np.cross(b2d, b3d)
        Rd = np.stack([b1d, b2d, b3d], axis=-1)  # columns
        E = np.einsum("...ji,...jk->...ik", Rd, R)  # R_d^T R
        e = 0.5 * np.stack([E[..., 2, 1] - E[..., 1, 2], E[..., 0, 2] - E[..., 2, 0],
                            E[..., 1, 0] - E[..., 0, 1]], axis=-1)  # vee(E - E^T) / 2
        ff = R[..., 2, :] * r_cmd[..., None]  # R^T [0, 0, r]
        w_c = np.clip(-p.k_att * e + ff, -p.body_rate_max, p.body_rate_max)
        return f, w_c, b3

    def step(self, cmd, dt: float) -> None:
        p = self.params
        v_cmd, r_cmd = self._clip_cmd(cmd)
        n = _n_substeps(dt, p.substep)
        h = dt / n
        k_w = -math.expm1(-h / p.tau_rate)
        for _ in range(n):
            f, w_c, b3 = self._control(v_cmd, r_cmd, h)
            acc = b3 * f[..., None]  # v_dot = R [0, 0, f] - g e_z
            acc[..., 2] -= p.g
            self._vel = self._vel + h * acc
            self._pos = self._pos + h * self._vel
            # body rates (first-order) then attitude: q <- q (x) exp(0.5 w h)
            self._omega = self._omega + (w_c - self._omega) * k_w
            wn = np.linalg.norm(self._omega, axis=-1)
            half = 0.5 * h * wn
            sinc = np.where(wn > 1e-12, np.sin(half) / np.maximum(wn, 1e-300), 0.5 * h)
            dq = np.concatenate([np.cos(half)[..., None], self._omega * sinc[..., None]], axis=-1)
            q = quat_multiply(self._quat, dq)
            q /= np.linalg.norm(q, axis=-1, keepdims=True)
            self._quat = np.where(q[..., :1] < 0.0, -q, q)  # keep w >= 0 (same rotation)

    def set_state(self, pos, vel, quat, omega, yaw_des=None, **extra) -> None:
        """Restore a state; ``yaw_des`` (controller heading, from get_state) defaults to the yaw."""
        self._pos = np.array(np.broadcast_to(pos, self._pos.shape), dtype=np.float64)
        self._vel = np.array(np.broadcast_to(vel, self._vel.shape), dtype=np.float64)
        self._omega = np.array(np.broadcast_to(omega, self._omega.shape), dtype=np.float64)
        q = np.array(np.broadcast_to(quat, self._quat.shape), dtype=np.float64)
        self._quat = q / np.linalg.norm(q, axis=-1, keepdims=True)
        yd = quat_to_yaw(self._quat) if yaw_des is None else yaw_des
        self._yaw_des = np.array(np.broadcast_to(yd, self.shape), dtype=np.float64)

    def get_state(self) -> dict[str, np.ndarray]:
        return {"pos": self._pos.copy(), "vel": self._vel.copy(), "quat": self._quat.copy(),
                "omega": self._omega.copy(), "yaw_des": self._yaw_des.copy()}


def make_dynamics(kind: str, params: Any = None, shape: tuple[int, ...] = ()) -> Dynamics:
    """Build ``"velocity"`` or ``"quadrotor"`` dynamics; ``params`` may be its config
    (``SimConfig.velocity`` / ``SimConfig.quadrotor``), a mapping of its fields (validated) or None
    for defaults."""
    table = {"velocity": (VelocityDynamics, VelocityConfig), "quadrotor": (QuadrotorDynamics, QuadrotorConfig)}
    if kind not in table:
        raise ValueError(f"dynamics kind must be one of {sorted(table)}, got {kind!r}")
    cls, pcls = table[kind]
    if isinstance(params, Mapping):
        params = pcls.model_validate(params)
    return cls(params, shape)
