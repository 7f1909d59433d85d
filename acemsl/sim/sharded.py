"""``ShardedWorld``: the same interface as :class:`~acemsl.sim.world.World`, split over processes.

Software rendering (Mesa llvmpipe) spends most of its time in single-threaded driver work per
draw call, so one process cannot use two cores well; two processes with one render thread each
scale almost linearly (``shared/notes/measurements.md``). ``ShardedWorld`` splits the E
environments into ``cfg.render_workers`` contiguous shards, each a ``World`` in its own process
(``LP_NUM_THREADS=0``: each renders in its own thread, the fastest at 64x64 and as fast as one
render thread at 224x224).

Data path: every batched array (commands, drone and target state, step reports, images) lives
in one shared-memory block owned by the parent; each worker reads and writes only its slice of
environments, so a step is two tiny messages per worker and no copies or pickling of arrays.
The properties (``active``, ``drone_pos``, ...) are views of that block, valid until the next
call. Control messages travel through ``multiprocessing.connection`` over a Unix socket with a
random authentication key. Workers are plain subprocesses (``python -m acemsl.sim.sharded``),
not ``multiprocessing.Process``: they never re-import the caller's ``__main__`` (no
``if __name__ == "__main__"`` guard needed) and no GL state is ever forked.

Determinism: worker k draws from ``SeedSequence(seed).spawn(P)[k]``, so a run is reproducible
for a given seed *and* worker count (a different worker count gives different draws).
"""

from __future__ import annotations

import os
import secrets
import subprocess
import sys
import tempfile
import traceback
from multiprocessing import shared_memory
from multiprocessing.connection import Client, Listener

import numpy as np

from acemsl.config import SimConfig
from acemsl.sim.scene import make_layout

__all__ = ["ShardedWorld", "make_world", "array_specs"]

_STATE = ("active", "drone_pos", "drone_quat", "drone_vel", "drone_yaw", "camera_forward", "start_pos", "start_yaw",
          "target_pos", "target_yaw", "target_edge", "target_spot", "start_near", "start_low", "light",
          "time")
_REPORT = ("collided", "contact_pos", "contact_category", "contact_geom", "substep")


def array_specs(E: int, N: int, size: int) -> dict[str, tuple[tuple[int, ...], str]]:
    """Name -> (shape, dtype) of every shared array; the leading axis is always the environment."""
    f, i, b = "float64", "int64", "bool"
    return {
        "cmd": ((E, N, 4), f),
        "active": ((E, N), b), "drone_pos": ((E, N, 3), f), "drone_quat": ((E, N, 4), f), "drone_vel": ((E, N, 3), f),
        "drone_yaw": ((E, N), f), "camera_forward": ((E, N, 3), f), "start_pos": ((E, N, 3), f), "start_yaw": ((E, N), f),
        "target_pos": ((E, 3), f), "target_yaw": ((E,), f), "target_edge": ((E,), f), "target_spot": ((E,), i),
        "start_near": ((E,), b), "start_low": ((E,), b), "light": ((E,), f), "time": ((E,), f),
        "collided": ((E, N), b), "contact_pos": ((E, N, 3), f), "contact_category": ((E, N), i),
        "contact_geom": ((E, N), i), "substep": ((E, N), i),
        "rgb": ((E, N, size, size, 3), "uint8"),
    }


def _layout(specs) -> tuple[dict[str, int], int]:
    offsets, off = {}, 0
    for name, (shape, dtype) in specs.items():
        offsets[name] = off
        off += int(np.prod(shape)) * np.dtype(dtype).itemsize
        off = (off + 63) // 64 * 64
    return offsets, max(off, 64)


def _views(buf, specs, offsets) -> dict[str, np.ndarray]:
    return {n: np.ndarray(shape, dtype=dtype, buffer=buf, offset=offsets[n]) for n, (shape, dtype) in specs.items()}


def _worker(conn) -> None:
    cfg_json, seed_seq, shm_name, E, N, size, sl = conn.recv()
    sl = slice(*sl)
    try:
        from acemsl.sim.world import World

        cfg = SimConfig.model_validate_json(cfg_json)
        world = World(cfg, seed=np.random.default_rng(seed_seq))
        shm = shared_memory.SharedMemory(name=shm_name)
        # Python < 3.13 registers attached segments with this process's resource tracker, which
        # would unlink the parent's segment when the worker exits; the parent owns it.
        from multiprocessing import resource_tracker

        resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
        specs = array_specs(E, N, size)
        full = _views(shm.buf, specs, _layout(specs)[0])
        mine = {k: v[sl] for k, v in full.items()}

        def publish_state():
            for k in _STATE:
                mine[k][...] = getattr(world, k)

        def publish_report(rep):
            for k in _REPORT:
                mine[k][...] = getattr(rep, k)

        publish_state()
        conn.send(("ok", None))
        while True:
            cmd, args = conn.recv()
            if cmd == "close":
                break
            try:
                if cmd == "step":
                    publish_report(world.step(mine["cmd"]))
                    publish_state()
                    reply = None
                elif cmd == "step_render":
                    rep, out = world.step_render(mine["cmd"])
                    publish_report(rep)
                    mine["rgb"][...] = out["rgb"]
                    publish_state()
                    reply = None
                elif cmd == "render":
                    depth, seg, ids = args
                    if ids is not None and len(ids) == 0:
                        conn.send(("ok", {}))
                        continue
                    out = world.render(depth=depth, segmentation=seg, env_ids=ids)
                    mine["rgb"][...] = out.pop("rgb")
                    reply = out
                elif cmd == "call":
                    name, a, kw = args
                    reply = getattr(world, name)(*a, **kw)
                    publish_state()
                else:
                    raise ValueError(f"unknown command {cmd!r}")
                conn.send(("ok", reply))
            except Exception:  # report and keep serving
                conn.send(("error", traceback.format_exc()))
        world.close()
        del full, mine, publish_state, publish_report
        try:
            shm.close()
        except BufferError:
            pass
    except Exception:
        conn.send(("error", traceback.format_exc()))
    finally:
        conn.close()


class ShardedWorld:
    """E environments in ``cfg.render_workers`` processes; arrays gathered into ``[E, N, ...]``."""

    def __init__(self, cfg: SimConfig, seed: int | None = None):
        from acemsl.sim.world import StepReport

        self._StepReport = StepReport
        self.cfg = cfg
        self.E, self.N = cfg.n_envs, cfg.n_drones
        self.layout = make_layout(cfg.room, cfg.layout_seed, cfg.sphere_radius)
        self.nominal_start = self.layout.start_positions(self.N)
        P = cfg.render_workers
        bounds = np.linspace(0, self.E, P + 1).round().astype(int)
        self.slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        specs = array_specs(self.E, self.N, cfg.image_size)
        offsets, total = _layout(specs)
        self._shm = shared_memory.SharedMemory(create=True, size=total)
        self._arr = _views(self._shm.buf, specs, offsets)
        self._conns, self._procs = [], []
        seqs = np.random.SeedSequence(seed).spawn(P)
        self._tmp = tempfile.TemporaryDirectory(prefix="acemsl-shard-")
        address = os.path.join(self._tmp.name, "sock")
        authkey = secrets.token_bytes(32)
        listener = Listener(address, family="AF_UNIX", authkey=authkey)
        env = dict(os.environ, LP_NUM_THREADS=os.environ.get("LP_NUM_THREADS", "0"), ACEMSL_SHARD_AUTHKEY=authkey.hex())
        try:
            for _ in self.slices:
                self._procs.append(
                    subprocess.Popen([sys.executable, "-m", "acemsl.sim.sharded", address], env=env, stdin=subprocess.DEVNULL)
                )
            for k, sl in enumerate(self.slices):
                conn = listener.accept()  # workers are interchangeable: shard k goes to the k-th caller
                sub = cfg.model_copy(update={"n_envs": sl.stop - sl.start, "render_workers": 1})
                conn.send((sub.model_dump_json(), seqs[k], self._shm.name, self.E, self.N, cfg.image_size, (sl.start, sl.stop)))
                self._conns.append(conn)
        finally:
            listener.close()
        for c in self._conns:
            self._recv(c)

    # ------------------------------------------------------------------ plumbing
    def _recv(self, conn):
        status, payload = conn.recv()
        if status != "ok":
            raise RuntimeError(f"ShardedWorld worker failed:\n{payload}")
        return payload

    def _broadcast(self, cmd, per_worker_args):
        for conn, a in zip(self._conns, per_worker_args):
            conn.send((cmd, a))
        return [self._recv(c) for c in self._conns]

    def _split(self, env_ids):
        ids = np.arange(self.E) if env_ids is None else np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        if ids.size and (ids.min() < 0 or ids.max() >= self.E):
            raise IndexError(f"env_ids must be in [0, {self.E}), got {ids}")
        sels = [(ids >= sl.start) & (ids < sl.stop) for sl in self.slices]
        return ids, sels

    def _call(self, name, per_worker: list[tuple[tuple, dict]]):
        return self._broadcast("call", [(name, a, kw) for a, kw in per_worker])

    def _report(self):
        return self._StepReport(**{k: self._arr[k].copy() for k in _REPORT})

    def _set_cmd(self, cmd):
        cmd = np.asarray(cmd, dtype=np.float64)
        if cmd.shape != (self.E, self.N, 4):
            raise ValueError(f"cmd must have shape ({self.E}, {self.N}, 4), got {cmd.shape}")
        self._arr["cmd"][...] = cmd

    # ------------------------------------------------------------------ World interface
    def reset(self, env_ids=None, hidden=None, seed: int | None = None) -> None:
        ids, sels = self._split(env_ids)
        hid = np.zeros(len(ids), bool) if hidden is None else np.broadcast_to(np.asarray(hidden, bool), ids.shape)
        seeds = [None] * len(self.slices) if seed is None else [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(len(self.slices))]
        self._call("reset", [((ids[m] - sl.start, hid[m]), {"seed": s}) for sl, m, s in zip(self.slices, sels, seeds)])

    def place_drones(self, pos, yaw, env_ids=None) -> None:
        ids, sels = self._split(env_ids)
        pos = np.broadcast_to(np.asarray(pos, float), (len(ids), self.N, 3))
        yaw = np.broadcast_to(np.asarray(yaw, float), (len(ids), self.N))
        self._call("place_drones", [((pos[m], yaw[m], ids[m] - sl.start), {}) for sl, m in zip(self.slices, sels)])

    def set_target(self, e: int, pos, yaw: float, edge: float, spot: int = 0) -> None:
        for k, sl in enumerate(self.slices):
            if sl.start <= e < sl.stop:
                self._conns[k].send(("call", ("set_target", (e - sl.start, pos, yaw, edge, spot), {})))
                self._recv(self._conns[k])
                return
        raise IndexError(f"environment {e} out of range [0, {self.E})")

    def target_overlaps(self, pos, yaw: float, edge: float, e: int | None = None) -> bool:
        """``World.target_overlaps`` (one layout: ``e`` changes nothing)."""
        return self.layout.cube_overlaps(pos, yaw, edge)

    @property
    def room_size(self) -> tuple[float, float, float]:
        return tuple(self.layout.size)

    @property
    def layout_seeds(self) -> np.ndarray:
        """``World.layout_seeds`` (render workers share one layout)."""
        return np.full(self.E, self.cfg.layout_seed, dtype=np.int64)

    def layout_of(self, e: int):
        """``World.layout_of`` (render workers share one layout)."""
        return self.layout

    def get_state(self) -> dict:
        return {"shards": self._call("get_state", [((), {})] * len(self.slices))}

    def set_state(self, state: dict) -> None:
        shards = state["shards"]
        if len(shards) != len(self.slices):
            raise ValueError(f"state has {len(shards)} shards, this world has {len(self.slices)} render workers")
        self._call("set_state", [((sh,), {}) for sh in shards])

    def step(self, cmd: np.ndarray):
        self._set_cmd(cmd)
        self._broadcast("step", [None] * len(self.slices))
        return self._report()

    def _images(self, channels_first: bool) -> np.ndarray:
        rgb = self._arr["rgb"]
        return np.ascontiguousarray(rgb.transpose(0, 1, 4, 2, 3)) if channels_first else rgb.copy()

    def step_render(self, cmd: np.ndarray, channels_first: bool = False):
        """``step`` then ``render`` (RGB only) in one round trip to the workers."""
        self._set_cmd(cmd)
        self._broadcast("step_render", [None] * len(self.slices))
        return self._report(), {"rgb": self._images(channels_first)}

    def render(self, depth: bool | None = None, segmentation: bool | None = None, env_ids=None,
               channels_first: bool = False) -> dict[str, np.ndarray]:
        depth = self.cfg.render_depth if depth is None else depth
        segmentation = self.cfg.render_segmentation if segmentation is None else segmentation
        if env_ids is None:
            local = [None] * len(self.slices)
        else:
            ids, sels = self._split(env_ids)
            local = [ids[m] - sl.start for sl, m in zip(self.slices, sels)]
            for sl, loc in zip(self.slices, local):  # environments not drawn are black, as in World
                keep = np.zeros(sl.stop - sl.start, dtype=bool)
                keep[loc] = True
                self._arr["rgb"][sl][~keep] = 0
        extras = self._broadcast("render", [(depth, segmentation, loc) for loc in local])
        out = {"rgb": self._images(channels_first)}
        for key in ("depth", "segmentation"):
            if any(key in x for x in extras):
                shape = (self.E, self.N, self.cfg.image_size, self.cfg.image_size)
                full = np.zeros(shape, np.float32) if key == "depth" else np.full(shape, -1, np.int32)
                for sl, x in zip(self.slices, extras):
                    if key in x:
                        full[sl] = x[key]
                out[key] = full
        return out

    def category_name(self, code: int) -> str:
        from acemsl.sim.model import CATEGORY_NAMES

        return CATEGORY_NAMES[int(code)]

    def close(self) -> None:
        for conn in self._conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for p in self._procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
        self._conns, self._procs = [], []
        if getattr(self, "_shm", None) is not None:
            self._arr = {}
            self._shm.unlink()
            try:
                self._shm.close()
            except BufferError:  # a caller still holds a view; the mapping goes when it does
                pass
            self._shm = None

    def __del__(self):  # pragma: no cover
        try:
            self.close()
        except Exception:
            pass


def _prop(key):
    return property(lambda self: self._arr[key], doc=f"``World.{key}`` of all environments (shared-memory view)")


for _k in _STATE:
    setattr(ShardedWorld, _k, _prop(_k))


def make_world(cfg: SimConfig, seed: int | None = None):
    """A ``WarpWorld`` for ``cfg.backend == "warp"`` (every environment on one Warp device;
    ``render_workers`` does not apply), else a ``World`` when ``cfg.render_workers == 1``, else a
    ``ShardedWorld``."""
    if cfg.backend == "warp":
        from acemsl.sim.warp.world import WarpWorld

        return WarpWorld(cfg, seed)
    if cfg.render_workers > 1:
        return ShardedWorld(cfg, seed)
    from acemsl.sim.world import World

    return World(cfg, seed)


if __name__ == "__main__":  # worker process: python -m acemsl.sim.sharded ADDRESS
    _conn = Client(sys.argv[1], family="AF_UNIX", authkey=bytes.fromhex(os.environ.pop("ACEMSL_SHARD_AUTHKEY")))
    _worker(_conn)
