"""What a real camera does to the frames: exposure, white balance, tone, noise, blur, codec, resize.

:class:`CameraEffects` turns the renderer's frames ``[k, N, 3, H, W]`` uint8 (numpy, or torch
tensors on any device) into what a Tello-like camera would deliver, with parameters drawn per
episode and per camera (:meth:`CameraEffects.draw`) and fresh randomness per frame
(:meth:`CameraEffects.apply`), all from one ``numpy.random.Generator``. The ranges are
:class:`acemsl.config.CameraRandomiseConfig` (every effect off by default). Whole batches go
through torch tensor operations; nothing loops over pixels in Python.

The stages, in the order a camera applies them:

1. **Blur** (optics and the exposure): the Gaussian of the lens's defocus (``defocus_sigma``,
   per episode) and the motion blur, whose length is the drone's own image-plane velocity times the
   exposure time (``exposure_time``, per episode). The velocity comes from the drone's pose before
   and after the decision step (:func:`image_motion`): the rotation of the camera gives
   ``focal * angle`` pixels, a sideways or vertical translation ``focal * metres / blur_depth``
   (a scene assumed ``blur_depth`` m away). Approximations: one blur for the whole frame (a
   translation's blur varies with depth, a rotation's does not); motion along the optical axis
   (the radial blur of flying forward) is left out; the velocity is the step's mean, not the one at
   the instant of the frame; the blur is separable, a box along the rows as long as the motion's
   horizontal extent, then one along the columns as long as its vertical extent, each convolved
   with the defocus Gaussian: exact for motion along an image axis (the yaw and sideways flight
   that dominate), a rectangle instead of a line for diagonal motion.
2. **Tone** (per camera and channel, one lookup table of 256 entries per image and channel):
   ``out = 255 * clip(g * in / 255, 0, 1) ** gamma + brightness`` with the gain
   ``g = exposure * white_balance[channel] * flicker``, where the flicker is drawn per frame
   (``exposure_jitter_stops``).
3. **Sensor noise**: Gaussian, std ``noise_sigma`` 8-bit levels (per episode), fresh per frame:
   each frame takes a window at a random offset of one fixed table of standard normal samples
   (a per-frame draw of every sample would cost more than all the other stages together), then
   rounding and clipping to 8 bits.
4. **Codec**: a JPEG round trip at the camera's quality (``jpeg_quality``, per episode),
   computed as the codec does it: YCbCr (JFIF), 4:2:0 chroma subsampling, 8x8 DCT, the IJG
   quantisation tables scaled by the quality, dequantisation and the inverse (entropy coding is
   lossless and left out; chroma is upsampled by repetition). It differs from libjpeg's output by
   about one 8-bit level per pixel (libjpeg's integer DCT and rounding).
5. **Deployment pipeline** (``render_scale`` > 1): the frame was rendered at ``render_scale``
   times the policy's size (the square centre crop of the 4:3 sensor: the renderer's field of view
   is the crop's, :data:`acemsl.sim.camera.TELLO_FOVY_DEG`), the stages above act at that
   resolution, and a bilinear resize without antialiasing brings it to the policy's size, as
   ``acemsl.deploy.fly.square_crop_resize`` does (OpenCV ``INTER_LINEAR``). Rendering the
   Tello's full 720 x 720 crop costs (720 / 64)^2 = 127 times the pixels of a 64 px render;
   bilinear decimation by a large factor samples the two source pixels nearest each output pixel's
   centre, which is what the renderer samples at the policy's size, so ``render_scale = 1`` differs
   from the deployment's resize by a sub-pixel offset only; the larger scales let the codec and the
   noise act at a resolution above the policy's, as on the drone.

Frames of drones that are not active stay black.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from acemsl.config import TRAINING_CAMERA, CameraRandomiseConfig
from acemsl.sim.dynamics import quat_to_rotmat

__all__ = ["CameraEffects", "image_motion", "focal_px", "jpeg_round_trip", "jpeg_tables", "TRAINING_CAMERA"]


_LUMA = np.array([
    16, 11, 10, 16, 24, 40, 51, 61, 12, 12, 14, 19, 26, 58, 60, 55, 14, 13, 16, 24, 40, 57, 69, 56,
    14, 17, 22, 29, 51, 87, 80, 62, 18, 22, 37, 56, 68, 109, 103, 77, 24, 35, 55, 64, 81, 104, 113, 92,
    49, 64, 78, 87, 103, 121, 120, 101, 72, 92, 95, 98, 112, 100, 103, 99], np.float64)
_CHROMA = np.full(64, 99.0)
_CHROMA[[0, 1, 2, 3, 8, 9, 10, 11, 16, 17, 18, 24, 25]] = [17, 18, 24, 47, 18, 21, 26, 66, 24, 26, 56, 47, 66]

_NOISE_TABLE: dict[int, np.ndarray] = {}


def jpeg_tables(quality: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The IJG (libjpeg) luma and chroma quantisation tables ``[k, 64]`` for qualities ``[k]`` in [1, 100]."""
    q = np.clip(np.asarray(quality, np.float64), 1, 100)
    s = np.where(q < 50, 5000.0 / q, 200.0 - 2.0 * q)[:, None]
    luma = np.clip(np.floor((_LUMA * s + 50) / 100), 1, 255)
    chroma = np.clip(np.floor((_CHROMA * s + 50) / 100), 1, 255)
    return luma, chroma


def _dct_kron() -> np.ndarray:
    """The orthonormal 2-D 8x8 DCT-II as a 64 x 64 matrix on row-major blocks."""
    n = np.arange(8)
    d = np.cos((2 * n[None] + 1) * n[:, None] * np.pi / 16) * np.sqrt(2 / 8)
    d[0] /= np.sqrt(2)
    return np.kron(d, d)


_K = _dct_kron()
_RGB2YCC = np.array([[0.299, 0.587, 0.114], [-0.168736, -0.331264, 0.5], [0.5, -0.418688, -0.081312]])
_YCC2RGB = np.linalg.inv(_RGB2YCC)


def _blocks(t: torch.Tensor) -> torch.Tensor:
    b, c, h, w = t.shape
    return t.view(b, c, h // 8, 8, w // 8, 8).permute(0, 1, 2, 4, 3, 5).reshape(b, c, h // 8, w // 8, 64)


def _unblocks(t: torch.Tensor, h: int, w: int) -> torch.Tensor:
    b, c = t.shape[:2]
    return t.view(b, c, h // 8, w // 8, 8, 8).permute(0, 1, 2, 4, 3, 5).reshape(b, c, h, w)


def jpeg_round_trip(images: torch.Tensor, quality) -> torch.Tensor:
    """JPEG compression and decompression of uint8 images ``[B, 3, H, W]`` at IJG qualities ``[B]``
    (see the module docstring, stage 4); returns uint8 ``[B, 3, H, W]``."""
    B, _, H, W = images.shape
    dev = images.device
    f32 = lambda a: torch.as_tensor(np.asarray(a, np.float32), device=dev)  # noqa: E731
    ph, pw = -H % 16, -W % 16
    x = images.float()
    if ph or pw:
        x = F.pad(x, (0, pw, 0, ph), mode="replicate")
    h, w = x.shape[-2:]
    r, g, b = x[:, 0:1], x[:, 1:2], x[:, 2:3]
    y = r * 0.299 + g * 0.587 + b * 0.114 - 128.0
    cb = r * -0.168736 + g * -0.331264 + b * 0.5
    cr = r * 0.5 + g * -0.418688 + b * -0.081312
    cc = torch.cat([cb, cr], 1)
    chroma = (cc[..., 0::2, 0::2] + cc[..., 1::2, 0::2] + cc[..., 0::2, 1::2] + cc[..., 1::2, 1::2]).mul_(0.25)
    luma_q, chroma_q = jpeg_tables(np.asarray(quality))
    K = f32(_K)
    planes = []
    for t, table in ((y, luma_q), (chroma, chroma_q)):
        Q = f32(table)[:, None, None, None, :]
        coef = (_blocks(t) @ K.T).div_(Q).round_().mul_(Q)
        planes.append(_unblocks(coef @ K, *t.shape[-2:]))
    y, cb, cr = planes[0].add_(128.0), planes[1][:, 0:1], planes[1][:, 1:2]
    # the chroma's part of R, G, B at half resolution, repeated 2 x 2 onto the luma
    ch = torch.cat([cr * 1.402, cb * -0.344136 + cr * -0.714136, cb * 1.772], 1)
    rgb = ch.repeat_interleave(2, -1).repeat_interleave(2, -2).add_(y)
    return rgb[..., :H, :W].round_().clamp_(0, 255).to(torch.uint8)


def focal_px(size: int, fovy_deg: float) -> float:
    """Focal length in pixels of a square image of ``size`` px spanning ``fovy_deg``."""
    return size / 2 / math.tan(math.radians(fovy_deg) / 2)


def image_motion(pos0, quat0, pos1, quat1, dt: float, focal: float, depth: float) -> np.ndarray:
    """Image-plane velocity ``[..., 2]`` (px/s: columns, rows) of the scene seen by cameras that moved
    from poses ``(pos0, quat0)`` to ``(pos1, quat1)`` (``[..., 3]``, ``[..., 4]`` w x y z; the camera
    looks along the body's x axis, y left, z up) in ``dt`` seconds: the small-angle rotation about
    the camera's z (yaw) and y (pitch) axes gives ``focal * angle`` px, the translation along its y
    and z axes ``focal * metres / depth`` px. Motion along the optical axis is left out."""
    R0, R1 = quat_to_rotmat(np.asarray(quat0)), quat_to_rotmat(np.asarray(quat1))
    rel = np.einsum("...ji,...jk->...ik", R0, R1)  # R0^T R1: the rotation in the first camera's frame
    pitch = 0.5 * (rel[..., 0, 2] - rel[..., 2, 0])
    yaw = 0.5 * (rel[..., 1, 0] - rel[..., 0, 1])
    t = np.einsum("...ji,...j->...i", R0, np.asarray(pos1) - np.asarray(pos0))
    du = focal * (yaw + t[..., 1] / depth)
    dv = focal * (-pitch + t[..., 2] / depth)
    return np.stack([du, dv], -1) / dt


def _kernel_1d(extent: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Per image ``[b, K]`` weights (sum 1, K = 2 r + 1 odd) of a box of length ``extent [b]`` px
    (sampled every <= 0.5 px and interpolated linearly) convolved with a Gaussian of ``sigma [b]`` px."""
    r = max(int(np.ceil((extent / 2 + (extent > 0) + 2 * sigma).max() - 1e-9)), 1)
    r = min(r, 24)
    g = np.arange(-r, r + 1, dtype=np.float64)
    # the box [-extent/2, extent/2] sampled every <= 0.5 px, each sample spread over its two
    # nearest pixels (linear interpolation): a delta when the extent is 0
    n = int(np.ceil(2 * extent.max())) + 1
    t = np.linspace(-0.5, 0.5, n)[None, :] * extent[:, None]  # [b, n]
    box = np.maximum(0.0, 1.0 - np.abs(g[None, None, :] - t[..., None])).mean(1)  # [b, K]
    sg = np.maximum(sigma, 1e-3)[:, None]
    d = g[None, :, None] - g[None, None, :]
    gauss = np.exp(-d**2 / (2 * sg[..., None] ** 2))  # [b, K, K]: Gaussian taps from each box tap
    gauss /= gauss.sum(1, keepdims=True)
    w = np.einsum("bij,bj->bi", gauss, box)
    return w / w.sum(1, keepdims=True)


def _noise_table(n: int) -> np.ndarray:
    """A fixed table of ``n`` standard normal float32 samples (one per size and process)."""
    if n not in _NOISE_TABLE:
        _NOISE_TABLE[n] = np.random.default_rng(0x6E6F697365).standard_normal(n, dtype=np.float32)
    return _NOISE_TABLE[n]


class CameraEffects:
    """Per-episode camera parameters and the per-frame pipeline (see the module docstring).

    ``params`` holds the current episode's draws per environment and drone: ``exposure`` and
    ``gamma`` factors ``[E, N]``, ``white_balance`` ``[E, N, 3]``, ``brightness`` and
    ``noise_sigma`` (8-bit levels), ``exposure_time`` (s), ``defocus_sigma`` (px of the policy's
    image), ``jpeg_quality`` (0 where there is no codec)."""

    def __init__(self, cfg: CameraRandomiseConfig, n_envs: int, n_drones: int, image_size: int,
                 fovy_deg: float | None = None, rng: np.random.Generator | None = None):
        if fovy_deg is None:
            from acemsl.sim.camera import TELLO_FOVY_DEG

            fovy_deg = TELLO_FOVY_DEG
        self.cfg, self.E, self.N = cfg, n_envs, n_drones
        self.size = image_size
        self.scale = cfg.render_scale
        self.render_size = image_size * self.scale
        self.focal = focal_px(self.render_size, fovy_deg)  # at the rendered resolution
        self.rng = rng if rng is not None else np.random.default_rng()
        E, N = n_envs, n_drones
        self.params: dict[str, np.ndarray] = {
            "exposure": np.ones((E, N)), "white_balance": np.ones((E, N, 3)), "gamma": np.ones((E, N)),
            "brightness": np.zeros((E, N)), "noise_sigma": np.zeros((E, N)), "exposure_time": np.zeros((E, N)),
            "defocus_sigma": np.zeros((E, N)), "jpeg_quality": np.zeros((E, N), np.int64),
        }
        self._table_n = max(1 << 20, 8 * 3 * self.render_size**2)

    @property
    def needs_motion(self) -> bool:
        """True when the frames need the drones' motion (motion blur is on)."""
        return max(self.cfg.exposure_time) > 0

    # ------------------------------------------------------------------ per episode
    def _band(self, lohi, shape, stops: bool) -> np.ndarray:
        lo, hi = lohi
        m = self.rng.uniform(lo, hi, shape)
        s = np.where(self.rng.random(shape) < 0.5, -1.0, 1.0)
        return 2.0 ** (s * m) if stops else s * m

    def draw(self, env_ids) -> None:
        """Draw the parameters of new episodes in ``env_ids``, every field in a fixed order whatever
        is enabled (so that switching one effect on leaves the others' draws unchanged)."""
        ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        k, c, p = (len(ids), self.N), self.cfg, self.params
        p["exposure"][ids] = self._band(c.exposure_stops, k, True)
        p["white_balance"][ids] = self._band(c.white_balance_stops, (*k, 3), True)
        p["gamma"][ids] = self._band(c.gamma_stops, k, True)
        p["brightness"][ids] = self._band(c.brightness, k, False)
        p["noise_sigma"][ids] = self.rng.uniform(*c.noise_sigma, k)
        p["exposure_time"][ids] = self.rng.uniform(*c.exposure_time, k)
        p["defocus_sigma"][ids] = self.rng.uniform(*c.defocus_sigma, k)
        u = self.rng.random(k)
        if c.jpeg_quality is None:
            p["jpeg_quality"][ids] = 0
        else:
            lo, hi = c.jpeg_quality
            p["jpeg_quality"][ids] = np.minimum(lo + np.floor(u * (hi - lo + 1)), hi).astype(np.int64)

    # ------------------------------------------------------------------ per frame
    def apply(self, images, env_ids=None, motion: np.ndarray | None = None, active: np.ndarray | None = None):
        """The frames ``[k, N, 3, R, R]`` uint8 (``R = render_size``) of environments ``env_ids``
        (all by default) as the camera delivers them, ``[k, N, 3, S, S]`` (``S = image_size``), numpy
        or torch as given. ``motion [k, N, 2]``: the image-plane velocity of each camera in px/s at
        ``R`` (:func:`image_motion`), None for still cameras; ``active [k, N]``: frames of drones
        that are not active stay black."""
        ids = np.arange(self.E) if env_ids is None else np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        is_np = isinstance(images, np.ndarray)
        x = torch.from_numpy(np.ascontiguousarray(images)) if is_np else images
        k, N, _, R = x.shape[:4]
        if R != self.render_size or k != len(ids):
            raise ValueError(f"apply: frames of shape {tuple(x.shape)} for {len(ids)} environments; expected "
                             f"[{len(ids)}, {self.N}, 3, {self.render_size}, {self.render_size}]")
        B, dev = k * N, x.device
        x = x.reshape(B, 3, R, R)
        p = {key: v[ids].reshape(B, *v.shape[2:]) for key, v in self.params.items()}
        t32 = lambda a: torch.as_tensor(np.asarray(a, np.float32), device=dev)  # noqa: E731
        c = self.cfg

        # 1. blur: defocus and motion, one kernel per image
        sigma = p["defocus_sigma"] * self.scale
        line = np.zeros((B, 2)) if motion is None else np.asarray(motion, np.float64).reshape(B, 2) * p["exposure_time"][:, None]
        length = np.linalg.norm(line, axis=-1)
        blur = (sigma > 0.05) | (length > 0.25)
        xf = None
        if blur.any():
            sel = np.flatnonzero(blur)
            xf = x.float()
            at = torch.as_tensor(sel, device=dev)
            xf[at] = self._blur(xf[at], line[sel], sigma[sel])
        # 2. tone: gain, gamma, brightness through one lookup table per image and channel
        gain = p["exposure"][:, None] * p["white_balance"]
        if c.exposure_jitter_stops > 0:
            gain = gain * 2.0 ** (self.rng.normal(0.0, c.exposure_jitter_stops, B))[:, None]
        tone = not (np.all(gain == 1.0) and np.all(p["gamma"] == 1.0) and np.all(p["brightness"] == 0.0))
        noisy = bool(np.any(p["noise_sigma"] > 0))
        if tone:
            v = np.arange(256.0) / 255.0
            lut = 255.0 * np.clip(gain[..., None] * v, 0.0, 1.0) ** p["gamma"][:, None, None] + p["brightness"][:, None, None]
            idx = (x if xf is None else xf.round_().clamp_(0, 255)).reshape(B * 3, R * R).long()
            y = torch.gather(t32(lut.reshape(B * 3, 256)), 1, idx).view(B, 3, R, R)
        else:
            y = xf if xf is not None else (x.float() if noisy else x)
        # 3. sensor noise: windows of a fixed table of normal samples at random offsets
        if noisy:
            n = 3 * R * R
            table = _noise_table(self._table_n)
            offsets = self.rng.integers(0, len(table) - n, B)
            noise = np.stack([table[o:o + n] for o in offsets]).reshape(B, 3, R, R)
            noise *= p["noise_sigma"].astype(np.float32)[:, None, None, None]
            y = y.add_(t32(noise))
        u = y.round().clamp_(0, 255).to(torch.uint8) if y.dtype != torch.uint8 else y
        # 4. codec
        q = p["jpeg_quality"]
        if np.any(q > 0):
            sel = np.flatnonzero(q > 0)
            if len(sel) == B:
                u = jpeg_round_trip(u, q)
            else:
                at = torch.as_tensor(sel, device=dev)
                u = u.clone()
                u[at] = jpeg_round_trip(u[at], q[sel])
        # 5. the deployment's resize
        if self.scale > 1:
            u = F.interpolate(u.float(), size=(self.size, self.size), mode="bilinear", align_corners=False,
                              antialias=False).round_().clamp_(0, 255).to(torch.uint8)
        if active is not None:
            off = ~np.asarray(active, bool).reshape(B)
            if off.any():
                u = u.clone() if u.data_ptr() == x.data_ptr() else u
                u[torch.as_tensor(np.flatnonzero(off), device=dev)] = 0
        u = u.reshape(k, N, 3, self.size, self.size)
        if is_np:
            out = u.numpy()
            return out.copy() if np.shares_memory(out, images) else out
        return u

    def _blur(self, x: torch.Tensor, line: np.ndarray, sigma: np.ndarray) -> torch.Tensor:
        """Images ``x [b, 3, R, R]`` float blurred by the motion ``line [b, 2]`` px (columns, rows) and
        a Gaussian of ``sigma [b]`` px, separably: along the rows by the line's horizontal extent
        convolved with the Gaussian, then along the columns by its vertical extent (exact for motion
        along an image axis, a box instead of a line for diagonal motion). Each pass is a sum of
        shifted copies with per-image weights (edges replicated)."""
        for axis, extent in ((-1, np.abs(line[:, 0])), (-2, np.abs(line[:, 1]))):
            if not (np.any(extent > 0.25) or np.any(sigma > 0.05)):
                continue
            w = _kernel_1d(extent, sigma)  # [b, K]
            r = (w.shape[1] - 1) // 2
            R = x.shape[axis]
            edge = [-1] * 4
            edge[axis] = r
            xp = torch.cat([x.narrow(axis, 0, 1).expand(*edge), x, x.narrow(axis, R - 1, 1).expand(*edge)], axis)
            wt = torch.as_tensor(w.astype(np.float32), device=x.device)[:, :, None, None, None]
            out = xp.narrow(axis, 0, R) * wt[:, 0]
            for k in range(1, 2 * r + 1):
                out.addcmul_(xp.narrow(axis, k, R), wt[:, k])
            x = out
        return x

    # ------------------------------------------------------------------ snapshots
    def get_state(self) -> dict:
        return {"rng": self.rng.bit_generator.state, "params": {k: v.copy() for k, v in self.params.items()}}

    def set_state(self, state: dict) -> None:
        self.rng.bit_generator.state = state["rng"]
        for k, v in state["params"].items():
            self.params[k] = np.array(v)
