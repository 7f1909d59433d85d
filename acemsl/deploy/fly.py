"""Real-time flight of an ONNX policy on Tello EDUs (paper "Physical Experiments", pipeline figure).

Per decision (default 10 Hz) and per drone: take the newest decoded camera frame, centre-crop it
to a square (720x720 on a Tello) and resize it to the model's input size; build ``obs_1`` from the
motion-capture pose (position, quaternion, forward direction), the last action and the nearest
teammate's relative position (the same layout as in training); run the model; map the four
actions (v_x, v_y, v_z, omega_z in [-1, 1] x v_max / yaw-rate limit) to ``rc a b c d`` with
:func:`~acemsl.deploy.tello.velocity_to_rc` (100 = 1 m/s, 100 deg/s; a = right, b = forward,
c = up, d = clockwise). Success when any drone is within ``reach_distance`` of the target, or
will be once it has stopped: the loop estimates each drone's velocity from its last two poses and
stops when the point ``brake_time`` seconds ahead (default 0.3 s: a Tello's velocity lag, about
0.25 s, and half a loop period) is within reach, so that the drone comes to rest there instead of coasting into
the target. Every drone then stops and lands. ``run()`` reports the distance at the stop and, once
landed, where the drone came to rest (``rest_distance``).

Frames: poses are used in the world frame of the simulator (x forward, y left, z up). A y-up
source (OptiTrack Motive's default) is converted at the edge by :func:`y_up_to_z_up`.

Safety (:class:`Safety`), checked before every command, per drone: a position outside the
room bounds minus ``geofence_margin`` -> hover; a video frame or pose older than ``stale_hover``
-> hover, older than ``stale_land`` -> land; battery below ``battery_floor`` -> land; a NaN action
-> hover; commands are rate-limited to ``max_rate`` Hz. Ctrl-C (KeyboardInterrupt) lands every
drone before re-raising.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import cv2
import numpy as np

from acemsl.deploy.tello import velocity_to_rc
from acemsl.env.observation import observation_vector

__all__ = ["PoseSource", "y_up_to_z_up", "square_crop_resize", "build_vector",
           "Safety", "Flight", "DroneLink"]


class PoseSource(Protocol):
    def poses(self) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
        """``name -> (position xyz m, quaternion wxyz, monotonic time)`` in the world frame (z up)."""


def y_up_to_z_up(pos, quat) -> tuple[np.ndarray, np.ndarray]:
    """Pose from a y-up right-handed frame (Motive: x, y up, z) to ours (x, y = -z, z = y): a +90 deg
    rotation about x, applied to the position and composed with the orientation."""
    x, y, z = np.asarray(pos, float)
    r = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])  # +90 deg about x
    w1, x1, y1, z1 = r
    w2, x2, y2, z2 = np.asarray(quat, float)
    q = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                  w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    return np.array([x, -z, y]), q / np.linalg.norm(q)


def square_crop_resize(frame: np.ndarray, size: int) -> np.ndarray:
    """Centre crop to a square of the frame's height (960x720 -> 720x720), resize to ``size``:
    -> float32 ``[3, size, size]`` in [0, 1].

    Bilinear, not area averaging: the simulator renders each pixel as a point sample (no
    multisampling), which bilinear decimation resembles more closely; it is also 14x faster
    (0.26 ms vs 3.6 ms for 720 -> 224 here)."""
    h, w = frame.shape[:2]
    s = min(h, w)
    y0, x0 = (h - s) // 2, (w - s) // 2
    sq = cv2.resize(frame[y0:y0 + s, x0:x0 + s], (size, size), interpolation=cv2.INTER_LINEAR)
    out = np.empty((3, size, size), np.float32)
    np.multiply(sq.transpose(2, 0, 1), np.float32(1.0 / 255.0), out=out)
    return out


def build_vector(pos: np.ndarray, quat: np.ndarray, last_action: np.ndarray, active: np.ndarray, size: int) -> np.ndarray:
    """obs_1 for N drones ``[N, size]`` (size 17, or 14 without the nearest teammate): the
    environment's own function (:func:`acemsl.env.observation.observation_vector`) on one team."""
    return observation_vector(np.asarray(pos)[None], np.asarray(quat)[None], np.asarray(last_action)[None],
                              np.asarray(active, dtype=bool)[None], teammate=size == 17)[0]


@dataclass
class Safety:
    bounds: tuple[float, float, float] = (5.0, 5.0, 3.0)  # room size, centred in x and y, floor at z = 0
    geofence_margin: float = 0.25
    stale_hover: float = 0.5
    stale_land: float = 2.0
    battery_floor: int = 15
    max_rate: float = 20.0

    def check(self, pos, frame_age: float, pose_age: float, battery: int | None, action) -> str:
        """``ok``, ``hover`` or ``land`` for one drone."""
        if battery is not None and battery < self.battery_floor:
            return "land"
        age = max(frame_age, pose_age)
        if age > self.stale_land:
            return "land"
        if age > self.stale_hover:
            return "hover"
        w, l, h = self.bounds
        m = self.geofence_margin
        x, y, z = pos
        if abs(x) > w / 2 - m or abs(y) > l / 2 - m or z < m or z > h - m:
            return "hover"
        if action is None or not np.all(np.isfinite(action)):
            return "hover"
        return "ok"


@dataclass
class DroneLink:
    """One drone: its SDK client and its name in the pose source."""

    client: object
    name: str
    last_action: np.ndarray = field(default_factory=lambda: np.zeros(4, np.float32))
    status: str = "idle"
    landed: bool = False


class Flight:
    """The closed loop for N drones sharing one policy."""

    def __init__(self, policy, drones: list[DroneLink], poses: PoseSource, target: np.ndarray | str,
                 safety: Safety | None = None, reach_distance: float = 0.5, rate: float = 10.0,
                 v_max: float = 1.0, yaw_rate: float = math.radians(100), log=print, brake_time: float = 0.3):
        self.policy, self.drones, self.source = policy, drones, poses
        self.target = target
        self.safety = safety or Safety()
        self.reach, self.period = reach_distance, 1.0 / rate
        self.v_max, self.yaw_rate = v_max, yaw_rate
        if not 0.0 <= brake_time <= 2.0:
            raise ValueError(f"brake_time: {brake_time} s is outside [0, 2]")
        self.brake_time = brake_time
        self._prev = [None] * len(drones)  # per drone: (position, pose time) of the last fresh pose
        self._vel = np.zeros((len(drones), 3))
        self.memory = policy.initial_memory(len(drones))
        self.log = log
        self._last_cmd = 0.0
        if policy.vector_size not in (0, 14, 17):
            raise ValueError(f"model obs_1 has {policy.vector_size} floats; expected 14 or 17 (or none)")

    def _target_pos(self, poses) -> np.ndarray:
        if isinstance(self.target, str):
            if self.target not in poses:
                raise KeyError(f"target {self.target!r} not in the pose stream (names: {sorted(poses)})")
            return poses[self.target][0]
        return np.asarray(self.target, float)

    def _halt(self, d: DroneLink) -> None:
        """Stop ``d`` before it lands: ``rc 0 0 0 0``, then a confirmed ``stop``. A Tello keeps flying
        its last ``rc``; a lost ``rc`` is never resent, and a lost ``land`` only after the motion
        timeout (20 s), so under packet loss the drone would fly on that long."""
        try:
            d.client.rc(0, 0, 0, 0)
            if hasattr(d.client, "stop"):
                d.client.stop()
        except Exception as err:  # land anyway
            self.log(f"{d.name}: stop failed: {err}")

    def land_all(self) -> None:
        """Stop every drone first (``_halt``; ``land`` blocks until that drone is down), then land
        them one by one while the others hover."""
        for d in self.drones:
            if not d.landed:
                self._halt(d)
        for d in self.drones:
            if not d.landed:
                try:
                    d.client.rc(0, 0, 0, 0)
                    d.client.land()
                except Exception as err:  # keep landing the others
                    self.log(f"{d.name}: land failed: {err}")
                d.landed = True
                d.status = "landed"

    def step(self) -> dict:
        """One decision for every drone; returns a status dict (``reached`` when done)."""
        now = time.monotonic()
        poses = self.source.poses()
        N = len(self.drones)
        S = self.policy.image_size
        img = np.zeros((N, 3, S, S), np.float32)
        pos = np.zeros((N, 3))
        quat = np.tile([1.0, 0, 0, 0], (N, 1))
        ages, active = np.zeros(N), np.array([not d.landed for d in self.drones])
        for i, d in enumerate(self.drones):
            frame, ft = d.client.frame()
            p = poses.get(d.name)
            if p is not None:
                pos[i], quat[i] = p[0], p[1]
                prev = self._prev[i]
                if prev is None or p[2] > prev[1]:  # a fresh pose: update the velocity estimate
                    if prev is not None:
                        self._vel[i] = (pos[i] - prev[0]) / (p[2] - prev[1])
                    self._prev[i] = (pos[i].copy(), p[2])
            if frame is not None:
                img[i] = square_crop_resize(frame, S)
            ages[i] = max(now - ft if frame is not None else 1e9, now - p[2] if p is not None else 1e9)
        target = self._target_pos(poses)
        dist = np.linalg.norm(pos - target, axis=-1)
        ahead = np.linalg.norm(pos + self._vel * self.brake_time - target, axis=-1)  # where it comes to rest
        if np.any(active & (np.minimum(dist, ahead) <= self.reach)):
            self.land_all()
            return {"reached": True, "distance": dist.tolist()}
        last = np.stack([d.last_action for d in self.drones])
        vec = build_vector(pos, quat, last, active, self.policy.vector_size) if self.policy.vector_size else None
        act, self.memory = self.policy(img, vec, self.memory)
        wait = self._last_cmd + 1.0 / self.safety.max_rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        for i, d in enumerate(self.drones):
            if d.landed:
                continue
            battery = None
            state, _ = d.client.state() if hasattr(d.client, "state") else (None, 0)
            if state and "bat" in state:
                battery = int(state["bat"])
            verdict = self.safety.check(pos[i], 0.0, ages[i], battery, act[i])
            d.status = verdict
            if verdict == "land":
                self._halt(d)
                d.client.land()
                d.landed = True
                continue
            if verdict == "hover":
                d.client.rc(0, 0, 0, 0)
                continue
            a = np.clip(act[i], -1, 1)
            d.client.rc(*velocity_to_rc(a[0] * self.v_max, a[1] * self.v_max, a[2] * self.v_max, a[3] * self.yaw_rate))
            d.last_action = a.astype(np.float32)
        self._last_cmd = time.monotonic()
        return {"reached": False, "distance": dist.tolist(), "status": [d.status for d in self.drones]}

    def run(self, timeout: float = 120.0) -> dict:
        """Loop at ``rate`` until a drone reaches the target, all landed, or ``timeout``; lands all at the end."""
        t0 = time.monotonic()
        res = {"reached": False}
        last_print = 0.0
        try:
            while time.monotonic() - t0 < timeout:
                tick = time.monotonic()
                res = self.step()
                if tick - last_print >= 1.0:  # live per-drone status, once a second
                    last_print = tick
                    self.log(f"t={tick - t0:5.1f}s " + "  ".join(
                        f"{d.name}: {d.status} {dist:.2f} m" for d, dist in zip(self.drones, res.get("distance", []))))
                if res["reached"] or all(d.landed for d in self.drones):
                    break
                time.sleep(max(0.0, self.period - (time.monotonic() - tick)))
        except KeyboardInterrupt:
            self.land_all()
            raise
        finally:
            self.land_all()
        res["seconds"] = time.monotonic() - t0
        if res["reached"]:  # where the drones came to rest (the loop has landed them)
            poses = self.source.poses()
            target = self._target_pos(poses)
            res["rest_distance"] = [float(np.linalg.norm(poses[d.name][0][:2] - target[:2])) if d.name in poses else None
                                    for d in self.drones]
        return res
