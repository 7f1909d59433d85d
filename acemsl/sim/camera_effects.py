"""What a real camera does to the frames: exposure, white balance, tone, noise, blur, codec, resize.

:class:`CameraEffects` turns the renderer's frames ``[k, N, 3, H, W]`` uint8 (numpy, or torch
tensors on any device) into what a Tello-like camera would deliver, with parameters drawn per
episode and per camera (:meth:`CameraEffects.draw`) and fresh randomness per frame
(:meth:`CameraEffects.apply`), all from one ``numpy.random.Generator``. The ranges are
:class:`acemsl.config.CameraRandomiseConfig` (every effect off by default). Whole batches go
through torch tensor operations, nothing loops over pixels or images in Python: the blur is a few
multiply-adds of whole shifted batches, then the frames are laid out channel, row, image, column,
so that the lookup tables, the noise and the codec act on all images' rows at once (the codec's
8x8 DCTs are matrix products over every image; on the CPU, OpenCV rounds its last sum to 8 bits);
the frames of drones that are not active are skipped.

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
   each frame takes windows at random offsets of one fixed table of 2^21 standard normal samples,
   each window whole rows of the frames (every image's row of a channel; at 64 px one window holds
   the frames of up to 85 cameras), so every pixel of a frame has its own sample (a per-frame draw
   of every sample would cost more than all the other stages together); then rounding and clipping
   to 8 bits.
4. **Codec**: a JPEG round trip at the camera's quality (``jpeg_quality``, per episode),
   computed as the codec does it: YCbCr (JFIF), 4:2:0 chroma subsampling, 8x8 DCT, the IJG
   quantisation tables scaled by the quality, dequantisation and the inverse (entropy coding is
   lossless and left out; chroma is upsampled by repetition). It differs from libjpeg's output by
   one to two 8-bit levels per pixel on average (libjpeg's integer DCT and rounding, its
   interpolated chroma upsampling).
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

import cv2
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

_NOISE_TABLE: dict[tuple[int, torch.device], torch.Tensor] = {}
_NOISE_N = 1 << 21  # the noise table's length
_CONSTS: dict[torch.device, dict[str, torch.Tensor]] = {}
_SAMPLES: dict[int, np.ndarray] = {}  # n -> the n positions in [-0.5, 0.5] at which the blur samples its box


def jpeg_tables(quality: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The IJG (libjpeg) luma and chroma quantisation tables ``[k, 64]`` for qualities ``[k]`` in [1, 100]."""
    q = np.clip(np.asarray(quality, np.float64), 1, 100)
    s = np.where(q < 50, 5000.0 / q, 200.0 - 2.0 * q)[:, None]
    luma = np.clip(np.floor((_LUMA * s + 50) / 100), 1, 255)
    chroma = np.clip(np.floor((_CHROMA * s + 50) / 100), 1, 255)
    return luma, chroma


_RGB2YCC = np.array([[0.299, 0.587, 0.114], [-0.168736, -0.331264, 0.5], [0.5, -0.418688, -0.081312]])


def _dct8() -> np.ndarray:
    """The orthonormal 8-point DCT-II matrix ``[frequency, sample]``."""
    n = np.arange(8)
    d = np.cos((2 * n[None] + 1) * n[:, None] * np.pi / 16) * np.sqrt(2 / 8)
    d[0] /= np.sqrt(2)
    return d


def _consts(device: torch.device) -> dict[str, torch.Tensor]:
    """The pipeline's constant tensors on ``device``, made once per device."""
    c = _CONSTS.get(device)
    if c is None:
        f32 = lambda a: torch.as_tensor(np.asarray(a, np.float32), device=device)  # noqa: E731
        d = _dct8()
        luma, chroma = jpeg_tables(np.arange(101))  # row q: the tables of quality q (row 0 unused)
        # along a row, on runs of g blocks: the DCT of each block (luma); the DCT of each chroma block
        # from the 2 x 16 full-resolution pixels it covers (their means in pairs; the rows' sum before
        # makes the 2 x 2 mean); the inverse of a chroma block's row at full width (each column twice)
        rows = {}
        for g in (1, 2):
            eye = np.eye(g)
            rows[f"luma{g}"] = np.kron(eye, d.T)
            rows[f"chroma{g}"] = np.kron(eye, 0.25 * np.repeat(d.T, 2, axis=0))
            rows[f"up{g}"] = np.kron(eye, np.repeat(d, 2, axis=1))
        with np.errstate(divide="ignore"):
            log_v = np.log(np.arange(256) / 255.0)  # -inf at 0
        c = {k: f32(v) for k, v in rows.items()}
        c.update(dct=f32(d), idct=f32(d.T), luma_q=f32(luma), chroma_q=f32(chroma), log_v=f32(log_v),
                 to_y=f32(_RGB2YCC[:1]), to_cbcr=f32(_RGB2YCC[1:]),
                 from_cbcr=f32([[0.0, 1.402], [-0.344136, -0.714136], [1.772, 0.0]]))
        _CONSTS[device] = c
    return c


class _Workspace:
    """Work buffers by name, kept from call to call (a frame's temporaries reuse the last frame's
    memory), and views of them built once per shape."""

    def __init__(self):
        self._bufs: dict[str, torch.Tensor] = {}
        self._views: dict = {}

    def buf(self, name: str, shape: tuple, device: torch.device, dtype=torch.float32) -> torch.Tensor:
        n = math.prod(shape)
        t = self._bufs.get(name)
        if t is None or t.numel() < n or t.device != device or t.dtype != dtype:
            t = self._bufs[name] = torch.empty(n, dtype=dtype, device=device)
            self._views.clear()  # views of the old buffers
        return t[:n].view(shape)

    def views(self, key: tuple, build):
        v = self._views.get(key)
        if v is None:
            v = self._views[key] = build()
        return v


def _to_uint8(t: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """Float images ``[..., H, W]`` rounded (half to even) and clipped to [0, 255] as uint8: ``out``
    (contiguous, of ``t``'s shape) or a new tensor."""
    if t.device.type == "cpu" and t.is_contiguous():  # one pass in OpenCV (saturate_cast)
        if out is None:
            out = torch.empty(t.shape, dtype=torch.uint8)
        cv2.add(t.numpy().reshape(-1, t.shape[-1]), 0.0, dst=out.numpy().reshape(-1, t.shape[-1]), dtype=cv2.CV_8U)
        return out
    t = t.round().clamp_(0.0, 255.0)
    if out is None:
        return torch.from_numpy(t.numpy().astype(np.uint8)) if t.device.type == "cpu" else t.to(torch.uint8)
    return out.copy_(t)


def _quant_tables(quality: np.ndarray, w: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """Each image's luma and chroma tables at its DCT coefficients for frames ``w`` pixels wide:
    ``[8, B, w]`` and ``[8, B, w / 2]`` (row u of a strip, column 8 j + v: entry (u, v))."""
    c, qi = _consts(device), torch.from_numpy(np.clip(np.asarray(quality, np.int64), 1, 100)).to(device)

    def tiled(table: torch.Tensor, n: int) -> torch.Tensor:
        return table.index_select(0, qi).view(-1, 8, 1, 8).expand(-1, 8, n // 8, 8).reshape(-1, 8, n).transpose(0, 1)

    return tiled(c["luma_q"], w), tiled(c["chroma_q"], w // 2)


def _put_rows(dst: torch.Tensor, dim: int, at: np.ndarray, src: torch.Tensor) -> torch.Tensor:
    """``dst`` with its entries ``at`` along ``dim`` set to ``src`` (numpy's assignment on the CPU:
    torch's indexed assignment there is an order of magnitude slower)."""
    if dst.device.type == "cpu":
        dst.numpy()[(slice(None),) * dim + (at,)] = src.numpy()
    else:
        dst.index_copy_(dim, torch.as_tensor(at, device=dst.device), src)
    return dst


def _jpeg(x: torch.Tensor, quality: np.ndarray, ws: _Workspace, tables: tuple | None = None,
          into: torch.Tensor | None = None) -> torch.Tensor:
    """The JPEG round trip of integer-valued float images ``x [3, H, B, W]`` in [0, 255] (channel,
    row, image, column) at IJG qualities ``[B]`` (or their ``tables``, :func:`_quant_tables`): float
    ``[3, H, B, W]`` before the final rounding, in ``ws``'s memory, or rounded into the uint8 ``into``
    (contiguous, ``[3, H, B, W]``); the CPU then sums and rounds in one pass (OpenCV). Each 2-D DCT is two matrix
    products: along the rows, on runs of blocks (the chroma's with its 2 x 2 subsampling, its
    inverse with the repetition of its columns), and along the columns, on the 8-row strips of all
    images at once; the repetition of the chroma's rows is a broadcast."""
    _, H, B, W = x.shape
    dev = x.device
    c = _consts(dev)
    if H % 16 or W % 16:
        x = F.pad(x.permute(0, 2, 1, 3), (0, -W % 16, 0, -H % 16), mode="replicate").permute(0, 2, 1, 3).contiguous()
    h, w = x.shape[1], x.shape[3]
    g = 2 if w % 32 == 0 else 1  # blocks per run along the rows

    def build():
        y, z, z2 = (ws.buf(k, (h, B, w), dev) for k in ("jpeg_y", "jpeg_z", "jpeg_z2"))
        rows, ch = ws.buf("jpeg_rows", (3, h // 2, B, w), dev), ws.buf("jpeg_ch", (3, h // 2, B, w), dev)
        cc, up = ws.buf("jpeg_cbcr", (2, h // 2, B, w), dev), ws.buf("jpeg_up", (2, h // 2, B, w), dev)
        c1, c2 = ws.buf("jpeg_c1", (2, h // 2, B, w // 2), dev), ws.buf("jpeg_c2", (2, h // 2, B, w // 2), dev)
        out = ws.buf("jpeg_out", (3, h, B, w), dev)
        return dict(
            y=y.view(1, -1), y_runs=y.view(-1, 8 * g), z_runs=z.view(-1, 8 * g), z_strips=z.view(h // 8, 8, B * w),
            z2_strips=z2.view(h // 8, 8, B * w), z2_coef=z2.view(h // 8, 8, B, w),
            dc=z2.view(h // 8, 8, B, w // 8, 8)[:, 0, :, :, 0], rows=rows, rows_flat=rows.view(3, -1), cc=cc.view(2, -1),
            cc_runs=cc.view(-1, 16 * g), c1_runs=c1.view(-1, 8 * g), y_rows_np=y.view(h // 2, 2, B * w).numpy() if cpu else None,
            ch_rows_np=ch.view(3, h // 2, B * w).numpy() if cpu else None,
            c1_strips=c1.view(h // 8, 8, B * w // 2), c2_strips=c2.view(h // 8, 8, B * w // 2),
            c2_coef=c2.view(h // 8, 8, B, w // 2), up_runs=up.view(-1, 16 * g), up=up.view(2, -1), ch=ch.view(3, -1),
            y_pairs=y.view(1, h // 2, 2, B, w), ch_pairs=ch.view(3, h // 2, 1, B, w), out=out,
            out_pairs=out.view(3, h // 2, 2, B, w))

    cpu = dev.type == "cpu"
    v = ws.views(("jpeg", h, B, w, dev), build)
    q_luma, q_chroma = _quant_tables(quality, w, dev) if tables is None else tables
    # luma: DCT, quantisation of the level-shifted coefficients (the DC basis is 1/8 on every pixel:
    # - 128 on the pixels is - 1024 on the DC), dequantisation, inverse DCT
    torch.matmul(c["to_y"], x.view(3, -1), out=v["y"])
    torch.matmul(v["y_runs"], c[f"luma{g}"], out=v["z_runs"])
    torch.matmul(c["dct"], v["z_strips"], out=v["z2_strips"])
    v["dc"].sub_(1024.0)
    v["z2_coef"].div_(q_luma).round_().mul_(q_luma)
    v["dc"].add_(1024.0)
    torch.matmul(c["idct"], v["z2_strips"], out=v["z_strips"])
    torch.matmul(v["z_runs"], c[f"luma{g}"].T, out=v["y_runs"])
    # chroma of the 2 x 2 means (4:2:0): the rows' sums here, the columns' in the first product
    torch.add(x[:, 0::2], x[:, 1::2], out=v["rows"])
    torch.matmul(c["to_cbcr"], v["rows_flat"], out=v["cc"])
    torch.matmul(v["cc_runs"], c[f"chroma{g}"], out=v["c1_runs"])
    torch.matmul(c["dct"], v["c1_strips"], out=v["c2_strips"])
    v["c2_coef"].div_(q_chroma).round_().mul_(q_chroma)
    torch.matmul(c["idct"], v["c2_strips"], out=v["c1_strips"])
    torch.matmul(v["c1_runs"], c[f"up{g}"], out=v["up_runs"])
    # back to R, G, B: luma plus the chroma's offsets, each chroma row on two pixel rows
    torch.matmul(c["from_cbcr"], v["up"], out=v["ch"])
    if into is not None and cpu and (h, w) == (H, W):
        y_rows, ch_rows = v["y_rows_np"], v["ch_rows_np"]
        u8 = into.view(3, h // 2, 2, B * w).numpy()  # 2-D planes for OpenCV (a third axis would be its channels)
        for i in range(3):
            for d in range(2):
                cv2.add(y_rows[:, d], ch_rows[i], dst=u8[i, :, d], dtype=cv2.CV_8U)
        return into
    torch.add(v["y_pairs"], v["ch_pairs"], out=v["out_pairs"])
    out = v["out"] if (h, w) == (H, W) else v["out"][:, :H, :, :W]
    return out if into is None else _to_uint8(out, into)


def jpeg_round_trip(images: torch.Tensor, quality) -> torch.Tensor:
    """JPEG compression and decompression of uint8 images ``[B, 3, H, W]`` at IJG qualities ``[B]``
    (see the module docstring, stage 4); returns uint8 ``[B, 3, H, W]``."""
    B, _, H, W = images.shape
    out = torch.empty((3, H, B, W), dtype=torch.uint8, device=images.device)
    out = _jpeg(images.permute(1, 2, 0, 3).float().contiguous(), np.asarray(quality), _Workspace(), into=out)
    return out.permute(2, 0, 1, 3).contiguous()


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


def _radius(extent: np.ndarray, sigma: np.ndarray) -> int:
    """The half width of the kernels of :func:`_kernel_1d`: the box's half length, 1 for its
    interpolation and 2 sigma, over all images, between 1 and 24."""
    return min(max(int(np.ceil((extent / 2 + (extent > 0) + 2 * sigma).max() - 1e-9)), 1), 24)


def _kernel_1d(extent: np.ndarray, sigma: np.ndarray, cache: dict | None = None, r: int | None = None) -> np.ndarray:
    """Per image ``[b, K]`` weights (sum 1, K = 2 r + 1 odd) of a box of length ``extent [b]`` px
    (sampled every <= 0.5 px and interpolated linearly) convolved with a Gaussian of ``sigma [b]`` px;
    ``extent`` may be ``[m, b]``: ``m`` kernels per image, ``[m, b, K]`` (``r``: their common
    :func:`_radius`). ``cache``: a dict that keeps the Gaussian's taps from call to call (they
    change with the grid and the sigmas only)."""
    r = _radius(extent, sigma) if r is None else r
    g = np.arange(-r, r + 1, dtype=np.float64)
    # the box [-extent/2, extent/2] sampled every <= 0.5 px, each sample spread over its two
    # nearest pixels (linear interpolation): a delta when the extent is 0
    box = np.empty((*extent.shape, 2 * r + 1))
    for e, out in zip(extent.reshape(-1, extent.shape[-1]), box.reshape(-1, *box.shape[-2:])):
        n = int(np.ceil(2 * e.max())) + 1
        if n not in _SAMPLES:
            _SAMPLES[n] = np.linspace(-0.5, 0.5, n)[:, None]
        t = (_SAMPLES[n] * e)[..., None]  # [n, b, 1]
        np.divide(np.maximum(0.0, 1.0 - np.abs(g - t)).sum(0), n, out=out)  # the mean over the samples
    key = (r, sigma.tobytes())
    gauss = None if cache is None else cache.get(key)
    if gauss is None:
        sg = np.maximum(sigma, 1e-3)[:, None, None]
        gauss = np.exp(-((g[:, None] - g[None, :]) ** 2) / (2 * sg**2))  # [b, K, K]: Gaussian taps from each box tap
        gauss /= gauss.sum(1, keepdims=True)
        if cache is not None:
            if len(cache) > 8:
                cache.clear()
            cache[key] = gauss
    w = np.einsum("bij,...bj->...bi", gauss, box)
    return w / w.sum(-1, keepdims=True)


def _blur(x: torch.Tensor, w_rows: np.ndarray | None, w_cols: np.ndarray | None, ws: _Workspace) -> torch.Tensor:
    """Frames ``x [b, 3, R, R]`` uint8 convolved along the rows with the per-image weights ``w_rows
    [b, K]`` (tap ``k`` weighs the pixel ``k - K // 2`` columns away), then along the columns with
    ``w_cols`` (None: no pass), edges replicated: float ``[b, 3, R, R]`` (possibly a strided view), in
    ``ws``'s memory. Each pass is one product and ``K - 1`` multiply-adds of whole shifted batches:
    along the rows on each image's three planes as one flat run, padded by ``K // 2`` replicated
    columns, along the columns on the rows' result, its taps above the first and below the last row
    added from the edge row."""
    b, R = x.shape[0], x.shape[-1]
    dev = x.device
    cur = None
    if w_rows is not None:
        K = w_rows.shape[1]
        r = K // 2
        Rp = R + 2 * r

        def build():
            pad, L = ws.buf("blur_pad", (b, 3, R, Rp), dev), 3 * R * Rp
            out, w = ws.buf("blur_rows", (b, L), dev), ws.buf("blur_w_rows", (b, K), dev)
            src, wk = pad.view(b, L), [w[:, k:k + 1] for k in range(K)]
            taps = [t for m in range(1, r + 1) for t in ((out[:, m:], src[:, :L - m], wk[r - m]),
                                                          (out[:, :L - m], src[:, m:], wk[r + m]))]
            return (w, pad[..., r:r + R], (pad[..., :r], pad[..., r:r + 1].expand(b, 3, R, r)),
                    (pad[..., r + R:], pad[..., r + R - 1:r + R].expand(b, 3, R, r)), src, out, wk[r], taps,
                    out.view(b, 3, R, Rp)[..., r:r + R])

        w, mid, left, right, src, out, w0, taps, cur = ws.views(("rows", b, R, K, dev), build)
        w.copy_(torch.from_numpy(w_rows.astype(np.float32)))
        mid.copy_(x)
        left[0].copy_(left[1])
        right[0].copy_(right[1])
        torch.mul(src, w0, out=out)
        for o, s, wt in taps:
            o.addcmul_(s, wt)
    if w_cols is not None:
        K = w_cols.shape[1]
        r, n = K // 2, min(K // 2, R)

        def build():
            src = ws.buf("blur_in", (b, 3, R, R), dev) if cur is None else cur
            out, w = ws.buf("blur_cols", (b, 3, R, R), dev), ws.buf("blur_w_cols", (b, K + 2 * n), dev)
            wk = [w[:, k, None, None, None] for k in range(K)]
            taps = [t for m in range(1, min(r, R - 1) + 1) for t in (
                (out[:, :, m:], src[:, :, :R - m], wk[r - m]), (out[:, :, :R - m], src[:, :, m:], wk[r + m]))]
            edges = ((out[:, :, :n], src[:, :, :1], w[:, None, K:K + n, None]),
                     (out[:, :, R - n:], src[:, :, R - 1:], w[:, None, K + n:, None]))
            return w, src, out, wk[r], taps, edges

        w, src, out, w0, taps, edges = ws.views(("cols", b, R, K, None if w_rows is None else w_rows.shape[1], dev), build)
        # output row i < r misses the taps k < r - i (rows above the first): they weigh the first row;
        # row R - 1 - j misses the taps k > r + j, which weigh the last row
        cs = np.cumsum(w_cols, 1)
        w.copy_(torch.from_numpy(np.concatenate([w_cols, cs[:, r - 1 - np.arange(n)],
                                                 cs[:, -1:] - cs[:, r + np.arange(n)[::-1]]], 1).astype(np.float32)))
        if cur is None:
            src.copy_(x)
        torch.mul(src, w0, out=out)
        for o, s, wt in taps:
            o.addcmul_(s, wt)
        for o, s, wt in edges:
            o.addcmul_(s, wt)
        cur = out
    return cur


def _noise_table(n: int, device: torch.device) -> torch.Tensor:
    """A fixed table of ``n`` standard normal float32 samples (one per size, device and process)."""
    key = (n, device)
    if key not in _NOISE_TABLE:
        table = np.random.default_rng(0x6E6F697365).standard_normal(n, dtype=np.float32)
        _NOISE_TABLE[key] = torch.from_numpy(table).to(device)
    return _NOISE_TABLE[key]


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
        self._ws = _Workspace()
        self._gauss: dict = {}  # the blur's Gaussian taps of the last sigmas (see _kernel_1d)
        self._q_tables: tuple = (None, None)  # the codec's tables of every camera, and their key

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
        or torch as given (a new array). ``motion [k, N, 2]``: the image-plane velocity of each camera
        in px/s at ``R`` (:func:`image_motion`), None for still cameras; ``active [k, N]``: frames of
        drones that are not active stay black (and cost nothing)."""
        ids = np.arange(self.E) if env_ids is None else np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        is_np = isinstance(images, np.ndarray)
        x = torch.from_numpy(np.ascontiguousarray(images)) if is_np else images
        k, N, _, R = x.shape[:4]
        if R != self.render_size or k != len(ids):
            raise ValueError(f"apply: frames of shape {tuple(x.shape)} for {len(ids)} environments; expected "
                             f"[{len(ids)}, {self.N}, 3, {self.render_size}, {self.render_size}]")
        B, dev, S, c = k * N, x.device, self.size, self.cfg
        x = x.reshape(B, 3, R, R)
        # per-frame draws, in a fixed order: the flicker of every camera, then the noise's offsets
        flicker = self.rng.normal(0.0, c.exposure_jitter_stops, B) if c.exposure_jitter_stops > 0 else None
        live = np.arange(B) if active is None else np.flatnonzero(np.asarray(active, bool).reshape(B))
        b = len(live)
        if b == 0:
            out = torch.zeros((B, 3, S, S), dtype=torch.uint8, device=dev)
        else:
            at = None if b == B else torch.from_numpy(live).to(dev)
            ws = self._ws
            # the parameters of the live cameras, [b, ...]
            cams = (ids[:, None] * self.N + np.arange(N)).reshape(B)[live]
            every = b == self.E * self.N and np.array_equal(cams, np.arange(b))
            p = {key: v.reshape(-1, *v.shape[2:]) for key, v in self.params.items()}
            if not every:
                p = {key: v[cams] for key, v in p.items()}
            if motion is not None:
                motion = np.asarray(motion, np.float64).reshape(B, 2)[live]
            if at is not None:
                x = torch.index_select(x, 0, at, out=ws.buf("live", (b, 3, R, R), dev, torch.uint8))
            u = self._frames(x, p, motion, None if flicker is None else flicker[live], None if every else cams)
            if at is None:
                out = torch.empty((B, 3, S, S), dtype=torch.uint8, device=dev).copy_(u)
            else:
                out = _put_rows(torch.zeros((B, 3, S, S), dtype=torch.uint8, device=dev), 0, live, u)
        out = out.reshape(k, N, 3, S, S)
        return out.numpy() if is_np else out

    def _frames(self, x: torch.Tensor, p: dict, motion: np.ndarray | None, flicker: np.ndarray | None,
                cams: np.ndarray | None) -> torch.Tensor:
        """The pipeline on frames ``x [b, 3, R, R]`` uint8 of cameras ``cams`` (indices into the flat
        ``[E * N]``, None: all) with their parameters ``p`` (arrays ``[b, ...]``): uint8 ``[b, 3, S, S]``
        (``x`` itself when nothing changes them, else a view of ``self._ws``'s memory). After the blur
        the frames are float ``[3, R, b, R]`` (channel, row, image, column): every later stage then
        acts on all images' rows at once."""
        b, R, dev, ws = x.shape[0], x.shape[-1], x.device, self._ws
        y = None  # the frames as float once a stage has changed them: [b, 3, R, R], then [3, R, b, R]
        # 1. blur: defocus and motion, one kernel per image and pass (a delta for the images that need none)
        sigma = p["defocus_sigma"] * self.scale
        line = None if motion is None else np.abs(motion * p["exposure_time"][:, None])
        blur = sigma > 0.05 if line is None else (sigma > 0.05) | (np.hypot(line[:, 0], line[:, 1]) > 0.25)
        if blur.any():
            if not blur.all():
                sigma = np.where(blur, sigma, 0.0)
                line = None if line is None else np.where(blur[:, None], line, 0.0)
            line = np.zeros((b, 2)) if line is None else line
            on = (line.max(0) > 0.25) | (sigma.max() > 0.05)  # the passes along the rows, the columns
            passes = [None, None]
            radii = np.clip(np.ceil((line / 2 + (line > 0) + 2 * sigma[:, None]).max(0) - 1e-9), 1, 24).astype(int)  # _radius
            if on[0] and on[1] and radii[0] == radii[1]:
                passes = list(_kernel_1d(line.T, sigma, self._gauss, radii[0]))
            else:
                for i in (0, 1):
                    if on[i]:
                        passes[i] = _kernel_1d(line[:, i], sigma, self._gauss, radii[i])
            y = _blur(x, *passes, ws)
        # 2. tone: gain, gamma, brightness through one lookup table per image and channel
        gain = p["exposure"][:, None] * p["white_balance"]
        if flicker is not None:
            gain = gain * np.exp2(flicker)[:, None]
        gamma, bright, noise = p["gamma"], p["brightness"], p["noise_sigma"]
        tone = not ((gain == 1.0).all() and (gamma == 1.0).all() and (bright == 0.0).all())
        noisy, q = bool(noise.max() > 0), p["jpeg_quality"]
        codec = bool(q.max() > 0)
        # per-image floats for the device: log gains [b, 3], gamma, brightness, noise
        log_gain, gam, bri, sig, f = ws.views(("floats", b, dev), lambda: self._floats(b, dev))
        with np.errstate(divide="ignore"):  # a gain of 0: log -inf, a black table
            f.copy_(torch.from_numpy(np.concatenate([np.log(gain).ravel(), gamma, bright, noise]).astype(np.float32)))
        to_rows = lambda t: t.permute(1, 2, 0, 3)  # noqa: E731  [b, 3, R, R] -> [3, R, b, R]
        if tone:
            # 255 * clip(g v, 0, 1) ** gamma + brightness = 255 * exp(min(gamma (log g + log v), 0)) + brightness
            lut, idx, offsets, frames = ws.views(("tone", b, R, dev), lambda: (
                ws.buf("lut", (b, 3, 256), dev), ws.buf("tone_index", (3, R, b, R), dev, torch.int32),
                torch.arange(0, 256 * 3 * b, 256, dtype=torch.int32, device=dev).view(b, 3).T[:, None, :, None],
                ws.buf("frames", (3, R, b, R), dev)))
            torch.add(_consts(dev)["log_v"], log_gain, out=lut)
            lut.mul_(gam).clamp_(max=0.0).exp_().mul_(255.0).add_(bri)
            idx.copy_(to_rows(x if y is None else y.round_()))  # blurred frames: rounded to the table's entries
            idx.add_(offsets)
            y = torch.index_select(lut.view(-1), 0, idx.view(-1), out=frames.view(-1)).view(3, R, b, R)
        elif noisy or codec:
            y = ws.buf("frames", (3, R, b, R), dev).copy_(to_rows(x if y is None else y))
        # 3. sensor noise: windows of a fixed table of normal samples at random offsets, each covering
        # whole rows of the frames (every image's row r of one channel)
        if noisy:
            table, per = _noise_table(_NOISE_N, dev), (_NOISE_N // 2) // (b * R)
            offsets = self.rng.integers(0, _NOISE_N - per * b * R + 1, -(-3 * R // per))
            rows = y.view(3 * R, b, R)
            for i, o in enumerate(offsets):
                r0, r1 = i * per, min(3 * R, (i + 1) * per)
                rows[r0:r1].addcmul_(table[o:o + (r1 - r0) * b * R].view(r1 - r0, b, R), sig)
        # 4. codec, on the frames rounded to 8 bits
        if codec:
            y = y.round_().clamp_(0.0, 255.0)
            sel = np.flatnonzero(q > 0)
            if len(sel) == b and self.scale == 1:  # straight to 8 bits
                u = _jpeg(y, q, ws, self._tables(cams, R + -R % 16, dev), ws.buf("delivered", (3, R, b, R), dev, torch.uint8))
                return u.permute(2, 0, 1, 3)
            if len(sel) == b:
                y = _jpeg(y, q, ws, self._tables(cams, R + -R % 16, dev))
            else:
                y = _put_rows(y, 2, sel, _jpeg(y.index_select(2, torch.from_numpy(sel).to(dev)), q[sel], ws))
        rows_first = tone or noisy or codec
        # 5. the deployment's resize
        if self.scale > 1:
            y = x.float() if y is None else (y.permute(2, 0, 1, 3) if rows_first else y)
            return _to_uint8(F.interpolate(y.round().clamp_(0.0, 255.0), size=(self.size, self.size), mode="bilinear",
                                           align_corners=False, antialias=False))
        if y is None:
            return x
        if not y.is_contiguous():
            return _to_uint8(y)
        u = _to_uint8(y, ws.buf("delivered", tuple(y.shape), dev, torch.uint8))
        return u.permute(2, 0, 1, 3) if rows_first else u  # rounded where it lies: [b, 3, R, R], a view

    def _floats(self, b: int, device: torch.device) -> tuple:
        """A buffer for the per-image floats of a frame on ``device`` (log gains, gamma, brightness,
        noise) and its views as the stages broadcast them: ``[b, 3, 1]``, ``[b, 1, 1]`` twice, ``[b, 1]``."""
        f = self._ws.buf("floats", (6 * b,), device)
        return f[:3 * b].view(b, 3, 1), f[3 * b:4 * b].view(b, 1, 1), f[4 * b:5 * b].view(b, 1, 1), f[5 * b:].view(b, 1), f

    def _tables(self, cams: np.ndarray | None, w: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """The quantisation tables (:func:`_quant_tables`) of cameras ``cams`` (None: all), made once per episode."""
        q = self.params["jpeg_quality"]
        key = (q.tobytes(), w, device)
        if self._q_tables[0] != key:
            self._q_tables = (key, _quant_tables(q.reshape(-1), w, device))
        tables = self._q_tables[1]
        if cams is None:
            return tables
        at = torch.from_numpy(cams).to(device)
        return tuple(t.index_select(1, at) for t in tables)

    # ------------------------------------------------------------------ snapshots
    def get_state(self) -> dict:
        return {"rng": self.rng.bit_generator.state, "params": {k: v.copy() for k, v in self.params.items()}}

    def set_state(self, state: dict) -> None:
        self.rng.bit_generator.state = state["rng"]
        for k, v in state["params"].items():
            self.params[k] = np.array(v)
