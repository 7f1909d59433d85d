"""``acemsl bench deploy``: the paper's Table devices for this machine.

Per decision step of one drone: image processing (a decoded 960x720 RGB frame -> centre crop
720x720 -> resize to the model's input -> float CHW), the ONNX model (onnxruntime, ``threads`` intra-op threads),
the control command (velocity -> ``rc`` string -> one UDP datagram to a loopback socket), and all
of it together; mean +- std in ms over ``repeats`` runs and the resulting frame rate.
"""

from __future__ import annotations

import socket
import statistics
import time

import numpy as np

from acemsl.deploy.fly import build_vector, square_crop_resize
from acemsl.deploy.tello import velocity_to_rc

__all__ = ["bench_deploy", "PAPER_LAPTOP"]

PAPER_LAPTOP = {"image": (16.1, 0.6), "model": (4.47, 0.49), "control": (0.35, 0.03), "all": (19.8, 0.6)}


def _stats(xs):
    return statistics.fmean(xs) * 1e3, statistics.pstdev(xs) * 1e3


def bench_deploy(model_path, repeats: int = 300, seed: int = 0, threads: int = 2) -> dict:
    from acemsl.export import OnnxPolicy

    pol = OnnxPolicy(model_path, seed=seed, threads=threads)
    rng = np.random.default_rng(seed)
    frame = rng.integers(0, 256, (720, 960, 3), dtype=np.uint8)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mem = pol.initial_memory(1)
    pos, quat = np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0, 0, 0]])
    t_img, t_model, t_ctl, t_all = [], [], [], []
    for i in range(repeats + 10):
        a0 = time.perf_counter()
        img = square_crop_resize(frame, pol.image_size)[None]
        a1 = time.perf_counter()
        vec = build_vector(pos, quat, np.zeros((1, 4)), np.ones(1, bool), pol.vector_size) if pol.vector_size else None
        act, mem = pol(img, vec, mem)
        a2 = time.perf_counter()
        a = np.clip(act[0], -1, 1)
        rc = velocity_to_rc(a[0], a[1], a[2], a[3] * np.radians(100))
        out.sendto(f"rc {rc[0]} {rc[1]} {rc[2]} {rc[3]}".encode(), sink.getsockname())
        a3 = time.perf_counter()
        if i >= 10:
            t_img.append(a1 - a0)
            t_model.append(a2 - a1)
            t_ctl.append(a3 - a2)
            t_all.append(a3 - a0)
    sink.close()
    out.close()
    res = {"image": _stats(t_img), "model": _stats(t_model), "control": _stats(t_ctl), "all": _stats(t_all)}
    res["fps"] = (1e3 / res["all"][0], 1e3 * res["all"][1] / res["all"][0] ** 2)
    res["image_size"] = pol.image_size
    return res
