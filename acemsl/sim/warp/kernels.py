"""Warp kernels of the MuJoCo Warp backend: drone dynamics, collision tests, state and image transfer.

Every kernel is batched over all environments at once; drone ``i = e * N + n``. State is float64
(the same precision as ``sim/dynamics.py``, so the trajectories agree to rounding).

* :func:`velocity_step`: the velocity-tracking model of :class:`~acemsl.sim.dynamics.VelocityDynamics`
  (exact first-order velocity and yaw-rate tracking with feed-forward of the turning setpoint,
  acceleration limits, trapezoid rule), ``decision_period`` physics steps per launch.
* :func:`quadrotor_step`: paper eq. (1) under the cascade controller of
  :class:`~acemsl.sim.dynamics.QuadrotorDynamics` (semi-implicit Euler, first-order body rates,
  exact attitude update q <- q (x) exp(0.5 omega h)).
* :func:`collide`: every active drone's collision sphere against the static boxes (furniture,
  walls, floor, ceiling), its environment's target box and its active teammates, after every
  physics step, with MuJoCo's sphere-box and sphere-sphere contact geometry; the first physics
  step with a contact crashes the drone (its deepest contact of that step is reported).
* :func:`write_qpos`, :func:`write_target`, :func:`write_light`: what the step and the resets
  change in the batched ``Model``/``Data`` (drone and target poses, target size, light intensity I_v).
* :func:`unpack_rgb`, :func:`unpack_depth`, :func:`unpack_segmentation`: the render context's
  buffers -> images ``[E * N, ...]`` written straight into torch-owned memory.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

f64 = wp.float64
PI = wp.constant(wp.float64(3.141592653589793))
TWO_PI = wp.constant(wp.float64(6.283185307179586))


@wp.func
def wrap_angle(a: wp.float64) -> wp.float64:
    """[-pi, pi), as ``dynamics.wrap_angle`` (floor modulo)."""
    x = a + PI
    return x - TWO_PI * wp.floor(x / TWO_PI) - PI


@wp.func
def clip(x: wp.float64, lo: wp.float64, hi: wp.float64) -> wp.float64:
    return wp.min(wp.max(x, lo), hi)


@wp.func
def yaw_frame_to_world(v: wp.vec3d, yaw: wp.float64) -> wp.vec3d:
    c = wp.cos(yaw)
    s = wp.sin(yaw)
    return wp.vec3d(c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


@wp.func
def quat_to_rotmat(q: wp.vec4d) -> wp.mat33d:
    """Body -> world rotation of a unit quaternion (w, x, y, z)."""
    w = q[0]
    x = q[1]
    y = q[2]
    z = q[3]
    one = f64(1.0)
    two = f64(2.0)
    return wp.mat33d(
        one - two * (y * y + z * z), two * (x * y - w * z), two * (x * z + w * y),
        two * (x * y + w * z), one - two * (x * x + z * z), two * (y * z - w * x),
        two * (x * z - w * y), two * (y * z + w * x), one - two * (x * x + y * y),
    )


@wp.func
def quat_multiply(a: wp.vec4d, b: wp.vec4d) -> wp.vec4d:
    return wp.vec4d(
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    )


@wp.func
def clip_cmd(c: wp.vec4d, v_max: wp.float64) -> wp.vec3d:
    return wp.vec3d(clip(c[0], -v_max, v_max), clip(c[1], -v_max, v_max), clip(c[2], -v_max, v_max))


@wp.kernel
def velocity_step(
    cmd: wp.array(dtype=wp.vec4d),
    active: wp.array(dtype=wp.int32),
    n_phys: int,
    n_sub: int,
    h: wp.float64,
    v_max: wp.float64,
    yaw_rate_max: wp.float64,
    k_v: wp.float64,
    k_r: wp.float64,
    dv_max: wp.float64,
    dr_max: wp.float64,
    pos: wp.array(dtype=wp.vec3d),
    vel: wp.array(dtype=wp.vec3d),
    omega: wp.array(dtype=wp.vec3d),
    yaw: wp.array(dtype=wp.float64),
    traj: wp.array2d(dtype=wp.vec3d),
):
    """``n_phys`` physics steps of ``n_sub`` substeps h of VelocityDynamics.step; the position after
    each physics step goes to ``traj[k, i]``. Inactive drones get a zero command."""
    i = wp.tid()
    zero = f64(0.0)
    c = cmd[i]
    if active[i] == 0:
        c = wp.vec4d(zero, zero, zero, zero)
    v_cmd = clip_cmd(c, v_max)
    r_cmd = clip(c[3], -yaw_rate_max, yaw_rate_max)
    p = pos[i]
    v = vel[i]
    r = omega[i][2]
    y = yaw[i]
    half = f64(0.5)
    for k in range(n_phys):
        for j in range(n_sub):
            v_des = yaw_frame_to_world(v_cmd, y)
            dv = (v_des - v) * k_v
            dv = wp.vec3d(dv[0] - h * r * v_des[1], dv[1] + h * r * v_des[0], dv[2])
            norm = wp.length(dv)
            dv = dv * wp.min(f64(1.0), dv_max / wp.max(norm, f64(1e-12)))
            dr = clip((r_cmd - r) * k_r, -dr_max, dr_max)
            v_new = v + dv
            r_new = r + dr
            p = p + half * h * (v + v_new)
            y = wrap_angle(y + half * h * (r + r_new))
            v = v_new
            r = r_new
        traj[k, i] = p
    pos[i] = p
    vel[i] = v
    omega[i] = wp.vec3d(zero, zero, r)
    yaw[i] = y


@wp.kernel
def quadrotor_step(
    cmd: wp.array(dtype=wp.vec4d),
    active: wp.array(dtype=wp.int32),
    n_phys: int,
    n_sub: int,
    h: wp.float64,
    v_max: wp.float64,
    yaw_rate_max: wp.float64,
    g: wp.float64,
    thrust_max: wp.float64,
    tan_tilt_max: wp.float64,
    body_rate_max: wp.float64,
    k_vel: wp.float64,
    k_att: wp.float64,
    k_w: wp.float64,
    yaw_lead_max: wp.float64,
    pos: wp.array(dtype=wp.vec3d),
    vel: wp.array(dtype=wp.vec3d),
    omega: wp.array(dtype=wp.vec3d),
    quat: wp.array(dtype=wp.vec4d),
    yaw_des: wp.array(dtype=wp.float64),
    traj: wp.array2d(dtype=wp.vec3d),
):
    """``n_phys`` physics steps of ``n_sub`` substeps h of QuadrotorDynamics.step (paper eq. (1))."""
    i = wp.tid()
    zero = f64(0.0)
    one = f64(1.0)
    half = f64(0.5)
    c = cmd[i]
    if active[i] == 0:
        c = wp.vec4d(zero, zero, zero, zero)
    v_cmd = clip_cmd(c, v_max)
    r_cmd = clip(c[3], -yaw_rate_max, yaw_rate_max)
    p = pos[i]
    v = vel[i]
    w = omega[i]
    q = quat[i]
    yd = yaw_des[i]
    for k in range(n_phys):
        for j in range(n_sub):
            # cascade controller (QuadrotorDynamics._control)
            R = quat_to_rotmat(q)
            yaw = wp.atan2(R[1, 0], R[0, 0])
            v_des = yaw_frame_to_world(v_cmd, yaw)
            a = k_vel * (v_des - v)
            yaw_dot = R[2, 0] * w[0] + R[2, 1] * w[1] + R[2, 2] * w[2]
            a = wp.vec3d(a[0] - yaw_dot * v_des[1], a[1] + yaw_dot * v_des[0], wp.max(a[2] + g, f64(0.1) * g))
            a_h = wp.sqrt(a[0] * a[0] + a[1] * a[1])
            scale = wp.min(one, a[2] * tan_tilt_max / wp.max(a_h, f64(1e-12)))
            a = wp.vec3d(a[0] * scale, a[1] * scale, a[2])
            b3 = wp.vec3d(R[0, 2], R[1, 2], R[2, 2])
            f = clip(wp.dot(a, b3), zero, thrust_max)
            lead = clip(wrap_angle(yd + r_cmd * h - yaw), -yaw_lead_max, yaw_lead_max)
            yd = wrap_angle(yaw + lead)
            b3d = a / wp.length(a)
            b1c = wp.vec3d(wp.cos(yd), wp.sin(yd), zero)
            b2d = wp.cross(b3d, b1c)
            b2d = b2d / wp.length(b2d)
            b1d = wp.cross(b2d, b3d)
            Rd = wp.mat33d(b1d[0], b2d[0], b3d[0], b1d[1], b2d[1], b3d[1], b1d[2], b2d[2], b3d[2])
            Em = wp.transpose(Rd) @ R
            e = half * wp.vec3d(Em[2, 1] - Em[1, 2], Em[0, 2] - Em[2, 0], Em[1, 0] - Em[0, 1])
            ff = wp.vec3d(R[2, 0], R[2, 1], R[2, 2]) * r_cmd
            wc = -k_att * e + ff
            wc = wp.vec3d(clip(wc[0], -body_rate_max, body_rate_max), clip(wc[1], -body_rate_max, body_rate_max),
                          clip(wc[2], -body_rate_max, body_rate_max))
            # integration
            acc = b3 * f
            acc = wp.vec3d(acc[0], acc[1], acc[2] - g)
            v = v + h * acc
            p = p + h * v
            w = w + (wc - w) * k_w
            wn = wp.length(w)
            hh = half * h * wn
            sinc = half * h
            if wn > f64(1e-12):
                sinc = wp.sin(hh) / wn
            dq = wp.vec4d(wp.cos(hh), w[0] * sinc, w[1] * sinc, w[2] * sinc)
            q = quat_multiply(q, dq)
            q = q / wp.length(q)
            if q[0] < zero:
                q = -q
        traj[k, i] = p
    pos[i] = p
    vel[i] = v
    omega[i] = w
    quat[i] = q
    yaw_des[i] = yd


@wp.func
def sphere_box(c: wp.vec3d, r: wp.float64, box_pos: wp.vec3d, box_rot: wp.mat33d, size: wp.vec3d):
    """MuJoCo's sphere-box contact: (distance, position)."""
    center = wp.transpose(box_rot) @ (c - box_pos)
    clamped = wp.vec3d(clip(center[0], -size[0], size[0]), clip(center[1], -size[1], size[1]),
                       clip(center[2], -size[2], size[2]))
    diff = clamped - center
    dist = wp.length(diff)
    pos = wp.vec3d(f64(0.0), f64(0.0), f64(0.0))
    d = f64(0.0)
    if dist <= f64(1e-15):  # centre inside the box: push out through the nearest face
        closest = f64(2.0) * (size[0] + size[1] + size[2])
        k = int(0)
        for m in range(6):
            sgn = f64(-1.0)
            if m % 2 == 1:
                sgn = f64(1.0)
            fd = wp.abs(sgn * size[m // 2] - center[m // 2])
            if closest > fd:
                closest = fd
                k = m
        nearest = wp.vec3d(f64(0.0), f64(0.0), f64(0.0))
        sk = f64(1.0)
        if k % 2 == 1:
            sk = f64(-1.0)
        nearest[k // 2] = sk
        pos = center + nearest * (r - closest) / f64(2.0)
        d = -closest - r
    else:
        deepest = center + diff / dist * r
        pos = f64(0.5) * (clamped + deepest)
        d = dist - r
    return d, box_pos + box_rot @ pos


@wp.kernel
def collide(
    traj: wp.array2d(dtype=wp.vec3d),
    n_drones: int,
    n_phys: int,
    radius: wp.float64,
    s_pos: wp.array(dtype=wp.vec3d),
    s_rot: wp.array(dtype=wp.mat33d),
    s_size: wp.array(dtype=wp.vec3d),
    s_geom: wp.array(dtype=wp.int32),
    s_cat: wp.array(dtype=wp.int32),
    t_pos: wp.array(dtype=wp.vec3d),
    t_yaw: wp.array(dtype=wp.float64),
    t_half: wp.array(dtype=wp.float64),
    t_geom: int,
    t_cat: int,
    d_geom: wp.array(dtype=wp.int32),
    d_cat: int,
    active: wp.array(dtype=wp.int32),
    collided: wp.array(dtype=wp.int32),
    contact_pos: wp.array(dtype=wp.vec3d),
    contact_cat: wp.array(dtype=wp.int32),
    contact_geom: wp.array(dtype=wp.int32),
    contact_sub: wp.array(dtype=wp.int32),
):
    """One thread per environment: after each physics step k, every drone active at its start is
    tested against everything it can touch; drones with a contact (distance <= 0) crash: the report
    gets the contact with the lowest geom id (MuJoCo's first where a drone touches several boxes of
    the room), and they stop colliding from step k + 1 on."""
    e = wp.tid()
    zero = f64(0.0)
    base = e * n_drones
    ty = t_yaw[e]
    cy = wp.cos(ty)
    sy = wp.sin(ty)
    t_rot = wp.mat33d(cy, -sy, zero, sy, cy, zero, zero, zero, f64(1.0))
    th = t_half[e]
    t_size = wp.vec3d(th, th, th)
    tp = t_pos[e]
    for n in range(n_drones):
        collided[base + n] = 0
        contact_sub[base + n] = -1
        contact_geom[base + n] = -1
        contact_cat[base + n] = 0
    for k in range(n_phys):
        for n in range(n_drones):
            i = base + n
            if active[i] == 0:
                continue
            c = traj[k, i]
            best_pos = wp.vec3d(zero, zero, zero)
            best_geom = int(-1)
            best_cat = int(0)
            for s in range(s_pos.shape[0]):
                d, p = sphere_box(c, radius, s_pos[s], s_rot[s], s_size[s])
                G = s_geom[s]
                if d <= zero and (best_geom < 0 or G < best_geom):
                    best_pos = p
                    best_geom = s_geom[s]
                    best_cat = s_cat[s]
            d, p = sphere_box(c, radius, tp, t_rot, t_size)
            G = t_geom
            if d <= zero and (best_geom < 0 or G < best_geom):
                best_pos = p
                best_geom = t_geom
                best_cat = t_cat
            for m in range(n_drones):
                if m == n or active[base + m] == 0:
                    continue
                o = traj[k, base + m]
                dif = o - c
                dd = wp.length(dif)
                d = dd - f64(2.0) * radius
                G = d_geom[m]
                if d <= zero and (best_geom < 0 or G < best_geom):
                    nrm = wp.vec3d(f64(1.0), zero, zero)
                    if dd > f64(1e-15):
                        nrm = dif / dd
                    best_pos = c + nrm * (radius + f64(0.5) * d)
                    best_geom = d_geom[m]
                    best_cat = d_cat
            if best_geom >= 0:
                collided[i] = 1
                contact_pos[i] = best_pos
                contact_geom[i] = best_geom
                contact_cat[i] = best_cat
                contact_sub[i] = k
        for n in range(n_drones):
            if contact_sub[base + n] == k:
                active[base + n] = 0


@wp.kernel
def write_qpos(
    n_drones: int,
    velocity_model: int,
    q_adr: wp.array(dtype=wp.int32),
    park: wp.array(dtype=wp.vec3d),
    active: wp.array(dtype=wp.int32),
    pos: wp.array(dtype=wp.vec3d),
    yaw: wp.array(dtype=wp.float64),
    quat: wp.array(dtype=wp.vec4d),
    qpos: wp.array2d(dtype=wp.float32),
):
    """Drone poses into ``qpos``: the dynamics state of active drones, the parking spot of the others."""
    i = wp.tid()
    e = i // n_drones
    n = i % n_drones
    a = q_adr[n]
    p = park[n]
    q = wp.vec4d(f64(1.0), f64(0.0), f64(0.0), f64(0.0))
    if active[i] != 0:
        p = pos[i]
        if velocity_model != 0:
            hy = f64(0.5) * yaw[i]
            q = wp.vec4d(wp.cos(hy), f64(0.0), f64(0.0), wp.sin(hy))
        else:
            q = quat[i]
    for j in range(3):
        qpos[e, a + j] = wp.float32(p[j])
    for j in range(4):
        qpos[e, a + 3 + j] = wp.float32(q[j])


@wp.kernel
def write_target(
    q_adr: int,
    geom: int,
    face_geom: wp.array(dtype=wp.int32),
    face_axis: wp.array(dtype=wp.int32),
    face_sign: wp.array(dtype=wp.float32),
    face_thickness: float,
    t_pos: wp.array(dtype=wp.vec3d),
    t_yaw: wp.array(dtype=wp.float64),
    t_half: wp.array(dtype=wp.float64),
    qpos: wp.array2d(dtype=wp.float32),
    geom_size: wp.array2d(dtype=wp.vec3),
    geom_pos: wp.array2d(dtype=wp.vec3),
):
    """Environment e's target: pose into ``qpos``, its size and its tag faces' sizes and offsets
    (``model.target_face_layout``) into the per-world geom arrays."""
    e = wp.tid()
    p = t_pos[e]
    hy = f64(0.5) * t_yaw[e]
    for j in range(3):
        qpos[e, q_adr + j] = wp.float32(p[j])
    qpos[e, q_adr + 3] = wp.float32(wp.cos(hy))
    qpos[e, q_adr + 4] = 0.0
    qpos[e, q_adr + 5] = 0.0
    qpos[e, q_adr + 6] = wp.float32(wp.sin(hy))
    h = wp.float32(t_half[e])
    geom_size[e, geom] = wp.vec3(h, h, h)
    t = 0.5 * face_thickness
    for f in range(face_geom.shape[0]):
        g = face_geom[f]
        ax = face_axis[f]
        size = wp.vec3(h, h, h)
        size[ax] = t
        off = wp.vec3(0.0, 0.0, 0.0)
        off[ax] = face_sign[f] * (h - t)
        geom_size[e, g] = size
        geom_pos[e, g] = off


@wp.kernel
def write_light(
    light: wp.array(dtype=wp.float64),
    base_diffuse: wp.array(dtype=wp.vec3),
    base_ambient: wp.array(dtype=wp.vec3),
    diffuse: wp.array2d(dtype=wp.vec3),
    ambient: wp.array2d(dtype=wp.vec3),
):
    """Light intensity I_v of environment e scales every light's diffuse and ambient colour."""
    e, l = wp.tid()
    s = wp.float32(light[e])
    diffuse[e, l] = base_diffuse[l] * s
    ambient[e, l] = base_ambient[l] * s


@wp.kernel
def unpack_rgb(
    packed: wp.array2d(dtype=wp.uint32),
    active: wp.array(dtype=wp.int32),
    n_drones: int,
    size: int,
    channels_first: int,
    out: wp.array4d(dtype=wp.uint8),
):
    """Packed 0xAARRGGBB pixels -> ``out[i]`` = [3, H, W] (or [H, W, 3]) uint8; black where inactive."""
    i, pix = wp.tid()
    e = i // n_drones
    n = i % n_drones
    y = pix // size
    x = pix % size
    v = packed[e, n * size * size + pix]
    r = wp.uint8(0)
    g = wp.uint8(0)
    b = wp.uint8(0)
    if active[i] != 0:
        r = wp.uint8((v >> wp.uint32(16)) & wp.uint32(0xFF))
        g = wp.uint8((v >> wp.uint32(8)) & wp.uint32(0xFF))
        b = wp.uint8(v & wp.uint32(0xFF))
    if channels_first != 0:
        out[i, 0, y, x] = r
        out[i, 1, y, x] = g
        out[i, 2, y, x] = b
    else:
        out[i, y, x, 0] = r
        out[i, y, x, 1] = g
        out[i, y, x, 2] = b


@wp.kernel
def unpack_depth(
    depth: wp.array2d(dtype=wp.float32),
    active: wp.array(dtype=wp.int32),
    n_drones: int,
    size: int,
    zfar: float,
    out: wp.array3d(dtype=wp.float32),
):
    """Planar depth (m) -> ``out[i]`` [H, W]; the far plane where a ray hits nothing, 0 where inactive."""
    i, pix = wp.tid()
    e = i // n_drones
    n = i % n_drones
    v = depth[e, n * size * size + pix]
    if v <= 0.0:
        v = zfar
    if active[i] == 0:
        v = 0.0
    out[i, pix // size, pix % size] = v


@wp.kernel
def unpack_segmentation(
    seg: wp.array2d(dtype=wp.vec2i),
    active: wp.array(dtype=wp.int32),
    lut: wp.array(dtype=wp.int32),
    n_drones: int,
    size: int,
    geom_type: int,
    out: wp.array3d(dtype=wp.int32),
):
    """(object id, type) -> ``out[i]`` [H, W] geom id through ``lut`` (tag faces -> the target), -1 for
    the background and where inactive."""
    i, pix = wp.tid()
    e = i // n_drones
    n = i % n_drones
    v = seg[e, n * size * size + pix]
    g = int(-1)
    if active[i] != 0 and v[1] == geom_type and v[0] >= 0:
        g = lut[v[0]]
    out[i, pix // size, pix % size] = g
