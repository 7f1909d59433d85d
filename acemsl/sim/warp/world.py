"""``WarpWorld``: the interface of :class:`~acemsl.sim.world.World` on one batched MuJoCo Warp model.

One ``MjModel`` from ``sim/model.py`` (with ``target_faces=True``: the target's tags as six
2-D-textured thin boxes, which MuJoCo Warp's ray caster maps like MuJoCo's cube map; and
``draw_boxes=True``: the furniture, walls, floor and ceiling drawn as their boxes, which it
intersects twice as fast as the merged meshes, with the same geom ids) is put on the device once, batched over the E environments (``nworld = E``). Per-world model arrays hold what
differs between environments: ``geom_size`` and ``geom_pos`` (the target's size and its tag
faces), ``light_diffuse`` and ``light_ambient`` (the light intensity I_v of Table domainR); the
drone and target poses are per-world ``qpos``.

Per decision step (``step``), on the device:

1. the dynamics of all E x N drones, ``decision_period`` physics steps in one launch
   (:func:`~acemsl.sim.warp.kernels.velocity_step` or ``quadrotor_step``: the equations and
   integrators of ``sim/dynamics.py`` in float64);
2. the collision test after every physics step (:func:`~acemsl.sim.warp.kernels.collide`): each
   active drone's sphere against the static boxes, its target and its active teammates, with
   MuJoCo's contact geometry; a drone that touches something crashes and stops colliding (of
   several contacts in one physics step the report names the one with the lowest geom id, which is
   MuJoCo's first among the room's boxes; where a drone touches a box and a teammate or the target
   in the same physics step, the CPU backend may name the other);
3. poses into ``qpos`` (crashed drones parked outside the room, as on the CPU backend).

Then only the drones' state (position, velocity, attitude: a few floats per drone), the active
flags and the report come back to the host, where resets, target draws and curricula stay.
``render`` runs MuJoCo Warp's kinematics, BVH refit and batched ray-cast renderer for every camera
of every environment, and unpacks the images into fresh torch tensors on the same device
(``wp.from_torch``: Warp writes into torch's memory, nothing goes through the host).

Images: ``"rgb"`` uint8 ``[E, N, H, W, 3]`` (``[E, N, 3, H, W]`` with ``channels_first``),
``"depth"`` float32 ``[E, N, H, W]`` metres (planar, as the CPU backend's), ``"segmentation"``
int32 ``[E, N, H, W]`` geom ids of the CPU backend's model (the tag faces report the target's
geom), -1 for the background; black / 0 / -1 for inactive drones, as on the CPU backend.
"""

from __future__ import annotations

import contextlib
import math

import mujoco
import numpy as np

from acemsl.config import SimConfig
from acemsl.sim.dynamics import QuadrotorDynamics
from acemsl.sim.model import CATEGORY, TARGET_FACE_AXES, TARGET_FACE_THICKNESS, build_model
from acemsl.sim.scene import Layout
from acemsl.sim.warp import default_device, require_warp
from acemsl.sim.world import StepReport, World, _static_collision_geoms

__all__ = ["WarpWorld"]


class WarpWorld(World):
    """``E`` environments x ``N`` drones on one Warp device; see the module docstring.

    ``device``: a Warp device name (default :func:`~acemsl.sim.warp.default_device`).
    """

    def __init__(self, cfg: SimConfig | None = None, seed: int | None = None, layout: Layout | None = None,
                 device: str | None = None):
        self.wp, self.mjw = require_warp()
        self.device = default_device(device)
        super().__init__(cfg, seed, layout)
        with self._scope():
            self._init_device()
        self._dirty = True  # host state (dynamics, active, target, light) newer than the device's
        self._kin_dirty = True  # qpos newer than the kinematics and the BVH

    # ------------------------------------------------------------------ construction
    def _build_models(self) -> None:
        from acemsl.sim.camera import TELLO_FOVY_DEG

        cfg = self.cfg
        self.model, self.index = build_model(
            self.layout, self.N, collision_radius=cfg.collision_radius, physics_dt=cfg.physics_dt,
            fovy_deg=TELLO_FOVY_DEG, target_faces=True, draw_boxes=True,
        )
        self.models = self.datas = None  # one batched model on the device instead

    @property
    def torch_device(self):
        import torch

        return torch.device(self.wp.device_to_torch(self.device))

    def _scope(self):
        """Warp's device, and on CUDA torch's current stream, so that Warp and torch work is ordered."""
        wp = self.wp
        stack = contextlib.ExitStack()
        stack.enter_context(wp.ScopedDevice(self.device))
        if wp.get_device(self.device).is_cuda:
            stack.enter_context(wp.ScopedStream(wp.stream_from_torch(self.torch_device)))
        return stack

    def _init_device(self) -> None:
        wp, mjw = self.wp, self.mjw
        mjm, ix, E, N = self.model, self.index, self.E, self.N
        self._m = mjw.put_model(mjm, batch_sizes={"geom_size": E, "geom_pos": E, "light_diffuse": E, "light_ambient": E})
        self._d = mjw.make_data(mjm, nworld=E, nconmax=1, njmax=1)
        host = mujoco.MjData(mjm)
        self._d.qpos.assign(np.tile(host.qpos.astype(np.float32), (E, 1)))
        f64 = np.float64
        M = E * N
        self._pos = wp.zeros(M, dtype=wp.vec3d)
        self._vel = wp.zeros(M, dtype=wp.vec3d)
        self._omega = wp.zeros(M, dtype=wp.vec3d)
        self._quat = wp.zeros(M, dtype=wp.vec4d)
        self._yaw = wp.zeros(M, dtype=wp.float64)
        self._yaw_des = wp.zeros(M, dtype=wp.float64)
        self._cmd = wp.zeros(M, dtype=wp.vec4d)
        self._active = wp.zeros(M, dtype=wp.int32)
        self._traj = wp.zeros((self.cfg.decision_period, M), dtype=wp.vec3d)
        self._collided = wp.zeros(M, dtype=wp.int32)
        self._cpos = wp.zeros(M, dtype=wp.vec3d)
        self._ccat = wp.zeros(M, dtype=wp.int32)
        self._cgeom = wp.zeros(M, dtype=wp.int32)
        self._csub = wp.zeros(M, dtype=wp.int32)
        # static collision boxes (world body: their model pose is their world pose)
        static = _static_collision_geoms(mjm)
        if not np.all(mjm.geom_type[static] == mujoco.mjtGeom.mjGEOM_BOX):
            raise ValueError("the warp backend collides drones with static boxes only")
        rot = np.zeros((len(static), 9))
        for j, g in enumerate(static):
            mujoco.mju_quat2Mat(rot[j], mjm.geom_quat[g])
        self._s_pos = wp.array(mjm.geom_pos[static].astype(f64), dtype=wp.vec3d)
        self._s_rot = wp.array(rot.reshape(-1, 3, 3), dtype=wp.mat33d)
        self._s_size = wp.array(mjm.geom_size[static].astype(f64), dtype=wp.vec3d)
        self._s_geom = wp.array(static.astype(np.int32), dtype=wp.int32)
        self._s_cat = wp.array(ix.geom_category[static].astype(np.int32), dtype=wp.int32)
        self._d_geom = wp.array(ix.drone_geom.astype(np.int32), dtype=wp.int32)
        self._q_adr = wp.array(ix.drone_qpos.astype(np.int32), dtype=wp.int32)
        self._park_dev = wp.array(self._park.astype(f64), dtype=wp.vec3d)
        # target and light, per world
        self._t_pos = wp.zeros(E, dtype=wp.vec3d)
        self._t_yaw = wp.zeros(E, dtype=wp.float64)
        self._t_half = wp.zeros(E, dtype=wp.float64)
        self._light = wp.zeros(E, dtype=wp.float64)
        self._face_geom = wp.array(ix.target_face_geom.astype(np.int32), dtype=wp.int32)
        self._face_axis = wp.array(np.array([a for a, _ in TARGET_FACE_AXES], np.int32), dtype=wp.int32)
        self._face_sign = wp.array(np.array([s for _, s in TARGET_FACE_AXES], np.float32), dtype=wp.float32)
        self._base_diffuse = wp.array(mjm.light_diffuse.astype(np.float32), dtype=wp.vec3)
        self._base_ambient = wp.array(mjm.light_ambient.astype(np.float32), dtype=wp.vec3)
        # segmentation in the CPU backend's terms: a drawn box -> the merged mesh of its colour, a tag face -> the target
        lut = np.arange(mjm.ngeom, dtype=np.int32)
        meshes = np.arange(ix.n_static_collision, ix.n_static_collision + ix.n_visual_meshes)
        for g in range(ix.n_static_collision):
            same = np.flatnonzero(np.all(np.abs(mjm.geom_rgba[meshes] - mjm.geom_rgba[g]) < 1e-4, axis=1))
            if same.size:
                lut[g] = meshes[same[0]]
        lut[ix.target_face_geom] = ix.target_geom
        self._seg_lut = wp.array(lut, dtype=wp.int32)
        self._rc = None
        self._rc_outputs = (False, False)
        self._zfar = float(mjm.vis.map.zfar * mjm.stat.extent)

    def _render_context(self, depth: bool, segmentation: bool):
        """MuJoCo Warp's render context, rebuilt with more outputs when asked for them."""
        want = (depth or self._rc_outputs[0], segmentation or self._rc_outputs[1])
        if self._rc is None or want != self._rc_outputs:
            self._rc = self.mjw.create_render_context(
                self.model, nworld=self.E, cam_res=(self.cfg.image_size, self.cfg.image_size), render_rgb=True,
                render_depth=want[0], render_seg=want[1], use_textures=True, use_shadows=False,
                cam_active=[int(c) for c in self.index.drone_cam], enabled_geom_groups=[0, 1, 2],
                enable_specular=False, enable_emission=False,
            )
            self._rc_outputs = want
            self._kin_dirty = True
        return self._rc

    # ------------------------------------------------------------------ host <-> device
    def _sync(self, env_ids) -> None:
        """The host changed drone states (reset, placement, snapshot): upload before the next device work."""
        self._dirty = True

    def set_target(self, e: int, pos, yaw: float, edge: float, spot: int = 0) -> None:
        self.target_pos[e] = pos
        self.target_yaw[e] = yaw
        self.target_edge[e] = edge
        self.target_spot[e] = spot
        self._dirty = True

    def _flush(self) -> None:
        """Upload what the host changed: drone states, active flags, targets, light; write qpos."""
        if not self._dirty:
            return
        wp, E, N = self.wp, self.E, self.N
        M = E * N
        st = self.dynamics.get_state()
        self._pos.assign(st["pos"].reshape(M, 3))
        self._vel.assign(st["vel"].reshape(M, 3))
        self._omega.assign(st["omega"].reshape(M, 3))
        self._quat.assign(st["quat"].reshape(M, 4))
        self._yaw.assign(st["yaw"].reshape(M) if "yaw" in st else np.zeros(M))
        self._yaw_des.assign(st["yaw_des"].reshape(M) if "yaw_des" in st else np.zeros(M))
        self._active.assign(self.active.reshape(M).astype(np.int32))
        self._t_pos.assign(self.target_pos.astype(np.float64))
        self._t_yaw.assign(self.target_yaw.astype(np.float64))
        self._t_half.assign((0.5 * self.target_edge).astype(np.float64))
        self._light.assign(self.light.astype(np.float64))
        from acemsl.sim.warp import kernels as K

        m, d = self._m, self._d
        wp.launch(K.write_target, dim=E, inputs=[
            int(self.index.target_qpos), int(self.index.target_geom), self._face_geom, self._face_axis, self._face_sign,
            float(TARGET_FACE_THICKNESS), self._t_pos, self._t_yaw, self._t_half, d.qpos, m.geom_size, m.geom_pos])
        wp.launch(K.write_light, dim=(E, self.model.nlight), inputs=[
            self._light, self._base_diffuse, self._base_ambient, m.light_diffuse, m.light_ambient])
        self._write_qpos()
        self._dirty = False

    def _write_qpos(self) -> None:
        from acemsl.sim.warp import kernels as K

        self.wp.launch(K.write_qpos, dim=self.E * self.N, inputs=[
            self.N, int(self.cfg.dynamics == "velocity"), self._q_adr, self._park_dev, self._active, self._pos,
            self._yaw, self._quat, self._d.qpos])
        self._kin_dirty = True

    def _download(self) -> None:
        """The drones' state and active flags back into the host mirror."""
        E, N = self.E, self.N
        sh = (E, N)
        state = {"pos": self._pos.numpy().reshape(*sh, 3), "vel": self._vel.numpy().reshape(*sh, 3),
                 "omega": self._omega.numpy().reshape(*sh, 3)}
        if isinstance(self.dynamics, QuadrotorDynamics):
            state.update(quat=self._quat.numpy().reshape(*sh, 4), yaw_des=self._yaw_des.numpy().reshape(sh))
        else:
            yaw = self._yaw.numpy().reshape(sh)
            state.update(quat=np.zeros(sh + (4,)), yaw=yaw.copy())
        self.dynamics.set_state(**state)
        self.active[...] = self._active.numpy().reshape(sh) != 0

    # ------------------------------------------------------------------ stepping
    def step(self, cmd: np.ndarray) -> StepReport:
        """One decision step on the device (see the module docstring); same contract as ``World.step``."""
        cmd = np.asarray(cmd, dtype=np.float64)
        if cmd.shape != (self.E, self.N, 4):
            raise ValueError(f"cmd must have shape ({self.E}, {self.N}, 4), got {cmd.shape}")
        from acemsl.sim.warp import kernels as K

        wp, cfg, E, N = self.wp, self.cfg, self.E, self.N
        M = E * N
        with self._scope():
            self._flush()
            self._cmd.assign(cmd.reshape(M, 4))
            dt, K_phys = cfg.physics_dt, cfg.decision_period
            p = self.dynamics.params
            if isinstance(self.dynamics, QuadrotorDynamics):
                n = max(1, int(math.ceil(dt / p.substep - 1e-9)))
                h = dt / n
                wp.launch(K.quadrotor_step, dim=M, inputs=[
                    self._cmd, self._active, K_phys, n, h, p.v_max, p.yaw_rate_max, p.g, p.thrust_max,
                    math.tan(p.tilt_max), p.body_rate_max, p.k_vel, p.k_att, -math.expm1(-h / p.tau_rate),
                    QuadrotorDynamics._YAW_LEAD_MAX, self._pos, self._vel, self._omega, self._quat, self._yaw_des,
                    self._traj])
            else:
                n = max(1, int(math.ceil(dt / self.dynamics.max_substep - 1e-9)))
                h = dt / n
                wp.launch(K.velocity_step, dim=M, inputs=[
                    self._cmd, self._active, K_phys, n, h, p.v_max, p.yaw_rate_max, -math.expm1(-h / p.tau),
                    -math.expm1(-h / p.tau_yaw), p.a_max * h, p.yaw_acc_max * h, self._pos, self._vel, self._omega,
                    self._yaw, self._traj])
            wp.launch(K.collide, dim=E, inputs=[
                self._traj, N, K_phys, float(cfg.collision_radius), self._s_pos, self._s_rot, self._s_size,
                self._s_geom, self._s_cat, self._t_pos, self._t_yaw, self._t_half, int(self.index.target_geom),
                CATEGORY["target"], self._d_geom, CATEGORY["drone"], self._active, self._collided, self._cpos,
                self._ccat, self._cgeom, self._csub])
            self._write_qpos()
            self._download()
            collided = self._collided.numpy().reshape(E, N) != 0
            rep = StepReport(
                collided=collided,
                contact_pos=np.where(collided[..., None], self._cpos.numpy().reshape(E, N, 3), np.nan),
                contact_category=np.where(collided, self._ccat.numpy().reshape(E, N), 0).astype(np.int64),
                contact_geom=np.where(collided, self._cgeom.numpy().reshape(E, N), -1).astype(np.int64),
                substep=np.where(collided, self._csub.numpy().reshape(E, N), -1).astype(np.int64),
            )
        self.time += cfg.physics_dt * cfg.decision_period
        return rep

    def step_render(self, cmd: np.ndarray, channels_first: bool = False):
        rep = self.step(cmd)
        return rep, self.render(depth=False, segmentation=False, channels_first=channels_first)

    # ------------------------------------------------------------------ rendering
    def render(self, depth: bool | None = None, segmentation: bool | None = None, env_ids=None,
               channels_first: bool = False) -> dict:
        """Every active drone's camera, as torch tensors on the device (see the module docstring);
        ``env_ids`` draws only those environments (the others' images are black)."""
        import torch

        from acemsl.sim.warp import kernels as K

        wp, mjw = self.wp, self.mjw
        depth = self.cfg.render_depth if depth is None else depth
        segmentation = self.cfg.render_segmentation if segmentation is None else segmentation
        E, N, S = self.E, self.N, self.cfg.image_size
        M = E * N
        with self._scope():
            self._flush()
            rc = self._render_context(depth, segmentation)
            m, d = self._m, self._d
            if self._kin_dirty:
                mjw.kinematics(m, d)
                mjw.camlight(m, d)
                mjw.refit_bvh(m, d, rc)
                mjw.render(m, d, rc)
                self._kin_dirty = False
            mask = self._active
            if env_ids is not None:
                sel = np.zeros(E, dtype=bool)
                sel[np.asarray(env_ids, dtype=np.int64)] = True
                mask = wp.array((self.active & sel[:, None]).reshape(M).astype(np.int32), dtype=wp.int32)
            dev = self.torch_device
            shape = (E, N, 3, S, S) if channels_first else (E, N, S, S, 3)
            rgb = torch.empty(shape, dtype=torch.uint8, device=dev)
            wp.launch(K.unpack_rgb, dim=(M, S * S), inputs=[rc.rgb_data, mask, N, S, int(channels_first)],
                      outputs=[wp.from_torch(rgb.view(M, *shape[2:]), dtype=wp.uint8)])
            out = {"rgb": rgb}
            if depth:
                dep = torch.empty((E, N, S, S), dtype=torch.float32, device=dev)
                wp.launch(K.unpack_depth, dim=(M, S * S), inputs=[rc.depth_data, mask, N, S, self._zfar],
                          outputs=[wp.from_torch(dep.view(M, S, S), dtype=wp.float32)])
                out["depth"] = dep
            if segmentation:
                seg = torch.empty((E, N, S, S), dtype=torch.int32, device=dev)
                wp.launch(K.unpack_segmentation, dim=(M, S * S),
                          inputs=[rc.seg_data, mask, self._seg_lut, N, S, int(mujoco.mjtObj.mjOBJ_GEOM)],
                          outputs=[wp.from_torch(seg.view(M, S, S), dtype=wp.int32)])
                out["segmentation"] = seg
        return out

    def image_tensor(self, images):
        """A batch of images (numpy or torch) as a torch tensor on the device (the form ``render`` returns)."""
        import torch

        return torch.as_tensor(np.asarray(images) if not isinstance(images, torch.Tensor) else images,
                               device=self.torch_device).clone()

    def close(self) -> None:
        self._rc = None
