"""Success rate and time to reach (paper "Validation" and "Testing", Tables performance and tests).

For every cell (task difficulty level epsilon, swarm size N, room and its furniture layout) a batch of environments runs
exactly ``episodes`` episodes of the policy with a fixed epsilon (no curriculum). Each
environment gets a fixed quota of episodes, so short (successful) episodes are not
over-represented. Reported per cell: success rate (%) with its 95 % Wilson score interval, and
time to reach (mean +- std) over the successful episodes, plus crash counts.

Time base: one decision is ``decision_period`` physics steps of 0.02 s (default 5: 10 Hz). The
paper's T_max = 5000 and its TTR "steps" count Unity's 50 Hz physics steps (ML-Agents' MaxStep
counts simulation steps, with a decision every 5 of them; the paper's plain-view TTRs of ~107
steps are ~21 decisions). So episodes last at most 1000 decisions, and TTR is reported in
decisions, in the paper's unit (``ttr_paper_steps_mean`` = decisions x decision_period) and in
seconds.

Policies: a checkpoint / run directory (PyTorch) or an exported ONNX file (onnxruntime); both go
through ML-Agents' interface (``obs_0``, ``obs_1``, ``recurrent_in``), so they give the same
numbers up to float tolerance. Actions are *stochastic* by default (the authors' deployed ONNX
model samples) or the mean with ``deterministic``; fixed seeds make two runs agree.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import torch

from acemsl.config import EnvConfig, validate

__all__ = ["wilson_interval", "CellResult", "TorchPolicy", "load_eval_policy", "evaluate_cell", "evaluate_grid",
           "paired_targets", "targets_digest", "model_name", "cell_dict", "cell_from_dict", "CellCache",
           "write_tables"]


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (as fractions in [0, 1])."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass
class CellResult:
    tdl: float
    drones: int
    room: str
    episodes: int
    successes: int
    sr: float  # percent
    sr_low: float
    sr_high: float
    ttr_steps_mean: float | None
    ttr_steps_std: float | None
    ttr_seconds_mean: float | None
    ttr_seconds_std: float | None
    crashes_per_episode: float
    mode: str
    # the same split by where the target was spawned: in plain view (set B) or hidden (set C)
    visible_episodes: int = 0
    visible_sr: float | None = None
    visible_ttr_steps_mean: float | None = None
    hidden_episodes: int = 0
    hidden_sr: float | None = None
    hidden_ttr_steps_mean: float | None = None
    # how much of the room the team searched: cubes (RewardConfig.coverage.cell, 0.5 m without the bonus) entered per episode
    coverage_mean: float | None = None
    hidden_coverage_mean: float | None = None
    # physics steps per decision: TTR in the paper's unit (Unity's 50 Hz steps) is decisions x this
    decision_period: int = 5
    # the furniture layout (SimConfig.layout_seed): 0 is the base room at 5x5x3 and Table tests' rooms
    layout_seed: int = 0
    # seconds the cell took, from building its environments to its last episode (not compared:
    # two runs of one cell are equal when their episodes are)
    wall_s: float | None = field(default=None, compare=False)
    # a paired cell's (``paired=True``) episodes in (environment, index) order: "V" / "v" a target in
    # plain view reached / not, "H" / "h" a hidden one; ``targets``: :func:`targets_digest` of them. Two
    # paired cells with equal ``targets`` met the same targets episode by episode.
    outcomes: str | None = None
    targets: str | None = None

    @property
    def ttr_paper_steps_mean(self) -> float | None:
        """Mean TTR in the paper's unit: decision steps x ``decision_period`` physics steps."""
        return None if self.ttr_steps_mean is None else self.ttr_steps_mean * self.decision_period


class TorchPolicy:
    """A checkpoint's policy through the export wrapper (so it matches the ONNX file exactly)."""

    def __init__(self, path, deterministic: bool = False, seed: int = 0):
        from acemsl.export import PolicyExport, load_policy_net

        net = load_policy_net(path)
        self.module = PolicyExport(net, deterministic=deterministic).eval()
        self.image_size = net.cfg.image_size
        self.vector_size = net.cfg.vector_size
        self.memory_size = net.cfg.memory_size
        self.seed = seed
        self.mode = "deterministic" if deterministic else "stochastic"

    def initial_memory(self, batch: int) -> np.ndarray:
        return np.zeros((batch, 1, self.memory_size), np.float32)

    @torch.no_grad()
    def __call__(self, image, vector, memory):
        img = torch.from_numpy(image).float() / 255.0 if image.dtype == np.uint8 else torch.from_numpy(image)
        args = [img] + ([torch.from_numpy(vector)] if self.vector_size else []) + [torch.from_numpy(memory)]
        out = self.module(*args)
        return out[2].numpy(), out[-1].numpy()


class SACPolicy:
    """A SAC-AEC checkpoint's feed-forward tanh-Gaussian actor (no memory: a [B, 1, 0] dummy). It
    samples from torch's global generator, as :class:`TorchPolicy` does, which :func:`evaluate_cell`
    seeds from each cell's seed."""

    def __init__(self, net, deterministic: bool = False, seed: int = 0):
        self.net = net.eval()
        self.deterministic = deterministic
        self.mode = "deterministic" if deterministic else "stochastic"
        self.image_size = net.image_size
        self.vector_size = net.vector_size
        self.memory_size = 0
        self.seed = seed

    def initial_memory(self, batch: int) -> np.ndarray:
        return np.zeros((batch, 1, 0), np.float32)

    @torch.no_grad()
    def __call__(self, image, vector, memory):
        img = torch.from_numpy(np.ascontiguousarray(image))
        vec = torch.from_numpy(vector) if self.vector_size else torch.zeros(len(img), 0)
        mu, log_std = self.net.policy(img, vec)
        if self.deterministic:
            return torch.tanh(mu).numpy(), memory
        return torch.tanh(mu + log_std.exp() * torch.randn(mu.shape)).numpy(), memory


def load_eval_policy(model: str | Path, deterministic: bool = False, seed: int = 0):
    """``.onnx`` -> OnnxPolicy (a sampling model is seeded; ``deterministic`` needs a mean export
    or the extra deterministic output, else ``ValueError``), anything else -> TorchPolicy. Every
    policy's ``mode`` says what its actions are."""
    path = Path(model)
    if path.suffix == ".onnx":
        from acemsl.export import OnnxPolicy

        return OnnxPolicy(path, seed=seed, deterministic=deterministic)
    from acemsl.export import load_policy_net

    net = load_policy_net(path)
    if not hasattr(net, "pi_encoder"):
        return SACPolicy(net, deterministic, seed)
    return TorchPolicy(path, deterministic=deterministic, seed=seed)


def _env_config(policy, drones: int, room: str, tdl: float, n_envs: int, t_max: int, sim: dict | None = None) -> EnvConfig:
    v = policy.vector_size
    return validate(EnvConfig, {
        "sim": {**(sim or {}), "room": room, "n_envs": n_envs, "n_drones": drones, "image_size": policy.image_size},
        "t_max": t_max, "epsilon": tdl, "autoreset": False,
        "observation": "full" if v else "visual", "teammate_obs": v != 14,
    })


#: a tag in the seeds of paired episodes, so that their draws never repeat an environment's own stream
PAIRED_STREAM = 0x70616972


def paired_targets(env, env_ids, episode_index, seed: int, tdl: float) -> dict[str, np.ndarray]:
    """Give each starting episode the target of its own generator, seeded by ``(seed, environment,
    episode_index)`` alone: in plain view or hidden by the paper's rule (r_seed <= tdl), the
    spot or point, the cube's edge and yaw as the world draws them. Two evaluations with the same
    seed, environments and quota then face the same targets episode by episode, whatever the
    policy, its number of drones, or the order in which episodes end (which reorder the world's
    shared stream). Returns the batch's observation."""
    from acemsl.env.spawn import draw_hidden
    from acemsl.sim.randomize import DomainRandomizer
    from acemsl.sim.world import draw_target

    rnd, w = DomainRandomizer(env.cfg.sim), env.world
    ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
    pos, yaws, edges, spots = np.zeros((len(ids), 3)), np.zeros(len(ids)), np.zeros(len(ids)), np.zeros(len(ids), np.int64)
    for j, (e, k) in enumerate(zip(ids, np.broadcast_to(episode_index, ids.shape))):
        rng = np.random.default_rng(np.random.SeedSequence([PAIRED_STREAM, seed, int(e), int(k)]))
        hidden = bool(draw_hidden(rng, tdl)[0])
        edges[j], yaws[j] = rnd.target_edge(rng, 1)[0], rnd.target_yaw(rng, 1)[0]
        overlaps = lambda p, y, a, e=int(e): w.target_overlaps(p, y, a, e)  # noqa: E731
        pos[j], spots[j] = draw_target(w.layout_of(int(e)), rng, hidden, edges[j], yaws[j], overlaps)
    return env.place_target(ids, pos, yaw=yaws, edge=edges, spot=spots)


def evaluate_cell(policy, tdl: float, drones: int = 1, room: str = "5x5x3", episodes: int = 100, seed: int = 0,
                  n_envs: int = 16, t_max: int = 1000, mode: str | None = None, progress=None,
                  start=None, on_step=None, sim: dict | None = None, paired: bool = False,
                  record: list | None = None) -> CellResult:
    """Run exactly ``episodes`` episodes (an equal quota per environment, the remainder to the first ones).

    ``paired``: every episode's target comes from :func:`paired_targets` (common random numbers:
    two models, or one model with different swarm sizes, meet the same targets, so that their
    outcomes can be compared episode by episode; the light and the drones' start noise still come
    from the world's stream). ``record``, when given, receives every episode's summary with its
    ``"episode"`` key ``(environment, index in it)`` and its ``"target"`` centre.

    ``start(env, env_ids) -> obs``, when given, is called whenever episodes begin in ``env_ids``
    and may change them (e.g. ``env.place_target``, for probes); it returns the batch's observation.
    ``on_step(env, info)``, when given, is called after every step, before ended episodes restart
    (for probes that measure something along the way). ``sim`` sets further ``SimConfig`` fields
    (validated; for probes such as ``{"near_spot": {"share": 1.0}}``); tables use the paper's world.
    ``mode`` labels the actions; by default the policy's own ``mode``."""
    import time

    from acemsl.env.cts import CTSVecEnv

    t0 = time.perf_counter()
    mode = mode or getattr(policy, "mode", "stochastic")
    E = max(1, min(n_envs, episodes))
    env = CTSVecEnv(_env_config(policy, drones, room, tdl, E, t_max, sim), seed=seed)
    torch.manual_seed(seed)
    quota = np.full(E, episodes // E)
    quota[: episodes % E] += 1
    done_count = np.zeros(E, dtype=np.int64)
    results, seen = [], []
    obs, _ = env.reset(seed=seed)
    if paired:
        obs = paired_targets(env, np.arange(E), 0, seed, tdl)
    if start is not None:
        obs = start(env, np.arange(E))
    B = E * drones
    memory = policy.initial_memory(B)
    while (done_count < quota).any():
        image = obs["image"].reshape(B, *obs["image"].shape[2:])
        vector = obs["vector"].reshape(B, -1) if "vector" in obs else None
        act, memory = policy(image, vector, memory)
        obs, _, _, _, info = env.step(act.reshape(E, drones, 4))
        if on_step is not None:
            on_step(env, info)
        ended = info["episode_done"]
        if ended.any():
            ids = np.flatnonzero(ended)
            for ep in info["episodes"]:
                e = ep["env"]
                if done_count[e] < quota[e]:
                    results.append(ep)
                    if record is not None or paired:
                        seen.append({**ep, "episode": (int(e), int(done_count[e])),
                                     "target": np.asarray(env.world.target_pos)[e].tolist()})
                    done_count[e] += 1
                    if progress is not None:
                        progress()
            again = ids[done_count[ids] < quota[ids]]
            if len(again):
                obs = env.reset_envs(again)
                if paired:
                    obs = paired_targets(env, again, done_count[again], seed, tdl)
                if start is not None:
                    obs = start(env, again)
                mask = np.zeros((E, drones), bool)
                mask[again] = True
                memory[mask.reshape(B)] = 0.0
    env.close()
    if record is not None:
        record.extend(seen)
    paired_fields = {}
    if paired:
        order = sorted(seen, key=lambda r: tuple(r["episode"]))
        paired_fields = {"outcomes": "".join(("H" if r["hidden"] else "V") if r["success"] else ("h" if r["hidden"] else "v")
                                             for r in order), "targets": targets_digest(seen)}
    succ = [r for r in results if r["success"]]
    lo, hi = wilson_interval(len(succ), len(results))
    steps = np.array([r["ttr_steps"] for r in succ], float)
    secs = np.array([r["ttr_seconds"] for r in succ], float)
    stat = lambda a, f: float(f(a)) if len(a) else None  # noqa: E731
    split = {}
    for key, want in (("visible", False), ("hidden", True)):
        eps = [r for r in results if bool(r["hidden"]) == want]
        won = [r["ttr_steps"] for r in eps if r["success"]]
        split[f"{key}_episodes"] = len(eps)
        split[f"{key}_sr"] = 100.0 * len(won) / len(eps) if eps else None
        split[f"{key}_ttr_steps_mean"] = float(np.mean(won)) if won else None
    cover = lambda rs: float(np.mean([r["coverage"] for r in rs])) if rs else None  # noqa: E731
    split["coverage_mean"] = cover(results)
    split["hidden_coverage_mean"] = cover([r for r in results if r["hidden"]])
    return CellResult(**split, **paired_fields,
        tdl=float(tdl), drones=drones, room=room, layout_seed=int(env.cfg.sim.layout_seed), episodes=len(results), successes=len(succ),
        sr=100.0 * len(succ) / max(len(results), 1), sr_low=100.0 * lo, sr_high=100.0 * hi,
        ttr_steps_mean=stat(steps, np.mean), ttr_steps_std=stat(steps, np.std),
        ttr_seconds_mean=stat(secs, np.mean), ttr_seconds_std=stat(secs, np.std),
        crashes_per_episode=float(np.mean([r["crashes"] for r in results])) if results else 0.0, mode=mode,
        decision_period=int(env.cfg.sim.decision_period), wall_s=time.perf_counter() - t0,
    )


def model_name(model) -> str:
    """A model's name in tables: a file's stem (``acemsl-2drones``), a run directory's name, and for
    a checkpoint inside a run (``RUN/STAGE/final.pt``, ``RUN/STAGE/checkpoints/ckpt_*.pt``) ``RUN/STAGE``,
    so that two runs' ``final.pt`` do not share a name."""
    path = Path(str(model))
    if not path.suffix:
        return path.name
    if path.suffix == ".pt" and (path.stem == "final" or path.parent.name == "checkpoints"):
        stage = path.parent.parent if path.parent.name == "checkpoints" else path.parent
        if stage.parent.name:
            return f"{stage.parent.name}/{stage.name}"
    return path.stem


def targets_digest(record: list[dict]) -> str:
    """A digest of recorded episodes' keys, target centres and kinds (hidden or not): equal for two
    evaluations that met the same targets episode by episode."""
    import hashlib

    rows = sorted((tuple(r["episode"]), tuple(round(v, 9) for v in r["target"]), bool(r["hidden"])) for r in record)
    return hashlib.sha1(repr(rows).encode()).hexdigest()[:16]


@contextlib.contextmanager
def one_torch_thread():
    """Evaluation runs small batches: OpenMP threads only fight Mesa's render threads. Restores the
    process's setting afterwards."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def evaluate_grid(model, tdls=(0.3, 0.5, 0.7, 0.9), drones=(1,), rooms=("5x5x3",), episodes: int = 500, seed: int = 0,
                  deterministic: bool = False, n_envs: int = 16, t_max: int | None = None, quiet: bool = False,
                  layout_seeds=(0,), cache: CellCache | None = None, paired: bool = False) -> list[CellResult]:
    """A cell per room x furniture layout (``layout_seeds``, SimConfig.layout_seed) x swarm size x
    TDL; cell i runs with seed ``seed + i`` in that order.

    ``paired``: every cell meets :func:`paired_targets` (common random numbers) and keeps its
    episodes' outcomes (``CellResult.outcomes``), so that two models' grids of the same settings can
    be compared episode by episode. ``cache``: cells found there (made by this model file with every setting of the cell) are not
    run again, and each cell run is put there, so a grid stopped part-way goes on from the next
    cell. Every cell seeds the torch and environment generators from its own seed, so a
    checkpoint's (``.pt``) grid resumed this way equals one run without a stop (an ONNX policy's
    sampling stream runs on from cell to cell instead)."""
    with one_torch_thread():
        return _grid(model, tdls, drones, rooms, episodes, seed, deterministic, n_envs, t_max, quiet, tuple(layout_seeds),
                     cache, paired)


def _grid(model, tdls, drones, rooms, episodes, seed, deterministic, n_envs, t_max, quiet, layout_seeds=(0,), cache=None,
          paired=False):
    cells = [(t, n, r, k) for r in rooms for k in layout_seeds for n in drones for t in tdls]
    if t_max is None:
        t_max = _training_t_max(model)
    keys = [CellCache.key(model, table="grid", tdl=float(t), drones=int(n), room=r, layout_seed=int(k), episodes=episodes,
                          seed=seed + i, policy_seed=seed, n_envs=n_envs, t_max=t_max, deterministic=deterministic,
                          paired=paired)
            for i, (t, n, r, k) in enumerate(cells)]
    cache = cache if cache is not None else CellCache(None)
    out = [cache.kept(key) for key in keys]
    if all(c is not None for c in out):
        return out
    policy = load_eval_policy(model, deterministic=deterministic, seed=seed)
    bar = None
    if not quiet:
        from rich.progress import Progress

        bar = Progress()
        bar.start()
        task = bar.add_task("eval", total=len(cells) * episodes, completed=sum(c is not None for c in out) * episodes)
    try:
        for i, (t, n, r, k) in enumerate(cells):
            if out[i] is not None:
                continue
            cb = (lambda: bar.advance(task)) if bar else None
            out[i] = evaluate_cell(policy, t, n, r, episodes, seed + i, n_envs, t_max, progress=cb,
                                   sim={"layout_seed": int(k)} if k else None, paired=paired)
            cache.put(keys[i], cell_dict(out[i]))
    finally:
        if bar:
            bar.stop()
    return out


def _training_t_max(model) -> int:
    path = Path(model)
    if path.suffix == ".onnx":
        return 1000
    from acemsl.export import resolve_model_path
    from acemsl.checkpoint import load_checkpoint

    cfg = json.loads(load_checkpoint(resolve_model_path(path))["config"])
    return int(cfg["env"]["t_max"])


def _fmt_ttr(c: CellResult) -> str:
    if c.ttr_steps_mean is None:
        return "-"
    k = c.decision_period
    return (f"{c.ttr_steps_mean:.0f} +- {c.ttr_steps_std:.0f} = {c.ttr_steps_mean * k:.0f} +- {c.ttr_steps_std * k:.0f}"
            f" ({c.ttr_seconds_mean:.1f} s)")


def _fmt_cover(c: CellResult) -> str:
    f = lambda v: "-" if v is None else f"{v:.0f}"  # noqa: E731
    return f"{f(c.coverage_mean)} / {f(c.hidden_coverage_mean)}"


def _fmt_split(c: CellResult, key: str) -> str:
    n, sr, ttr = getattr(c, f"{key}_episodes"), getattr(c, f"{key}_sr"), getattr(c, f"{key}_ttr_steps_mean")
    if not n:
        return "0"
    return f"{n}, {sr:.1f}, " + ("-" if ttr is None else f"{ttr:.0f}")


def markdown_tables(cells: list[CellResult], name: str = "model") -> str:
    """The paper's layouts: SR/TTR by TDL (Table performance), SR/TTR by room and swarm size (Table
    tests). Where a cell has a furniture layout other than 0, every room is named with its layout
    ("5x5x3 layout 3")."""
    lines = [f"Mode: {cells[0].mode if cells else '-'} actions; SR in % with 95 % Wilson interval; "
             "TTR over successful episodes in decisions = the paper's steps (decisions x "
             f"{cells[0].decision_period if cells else 5} physics steps of 0.02 s) (seconds).", ""]
    tdls = sorted({c.tdl for c in cells})
    named = any(c.layout_seed for c in cells)  # rooms are named with their layout where one is not the default
    where = lambda c: (c.room, c.layout_seed)  # noqa: E731
    room_label = lambda r: f"{r[0]} layout {r[1]}" if named else r[0]  # noqa: E731
    for room in sorted({where(c) for c in cells}):
        for n in sorted({c.drones for c in cells}):
            row = {c.tdl: c for c in cells if where(c) == room and c.drones == n}
            lines.append(f"### {name}: {n} drone(s), room {room_label(room)}, by TDL")
            lines.append("| metric | " + " | ".join(f"eps={t:g}" for t in tdls) + " |")
            lines.append("|---|" + "---|" * len(tdls))
            lines.append("| SR (%) | " + " | ".join(
                f"{row[t].sr:.1f} [{row[t].sr_low:.1f}, {row[t].sr_high:.1f}]" if t in row else "-" for t in tdls) + " |")
            lines.append("| TTR | " + " | ".join(_fmt_ttr(row[t]) if t in row else "-" for t in tdls) + " |")
            lines.append("| episodes | " + " | ".join(str(row[t].episodes) if t in row else "-" for t in tdls) + " |")
            for key, label in (("visible", "in plain view (B)"), ("hidden", "hidden (C)")):
                lines.append(f"| target {label}: episodes, SR (%), TTR steps | " + " | ".join(
                    _fmt_split(row[t], key) if t in row else "-" for t in tdls) + " |")
            lines.append("| cubes of the room searched per episode (all / hidden target) | " + " | ".join(
                _fmt_cover(row[t]) if t in row else "-" for t in tdls) + " |")
            lines.append("")
    rooms = sorted({where(c) for c in cells}, key=lambda r: (float(r[0].split("x")[0]), r[1]))
    drones = sorted({c.drones for c in cells})
    if len(rooms) > 1 or len(drones) > 1:
        for t in tdls:
            lines.append(f"### {name}: room size by swarm size, eps={t:g}")
            lines.append("| room | " + " | ".join(f"N={n}: SR (%)" for n in drones) + " | " + " | ".join(f"N={n}: TTR" for n in drones) + " |")
            lines.append("|---|" + "---|" * (2 * len(drones)))
            for r in rooms:
                cs = {c.drones: c for c in cells if where(c) == r and c.tdl == t}
                lines.append(f"| {room_label(r)} | " + " | ".join(f"{cs[n].sr:.1f}" if n in cs else "-" for n in drones) + " | "
                             + " | ".join(_fmt_ttr(cs[n]) if n in cs else "-" for n in drones) + " |")
            lines.append("")
    return "\n".join(lines)


def cell_dict(c: CellResult) -> dict:
    """A cell's fields as a mapping, with its TTR in the paper's unit."""
    return {**asdict(c), "ttr_paper_steps_mean": c.ttr_paper_steps_mean}


def cell_from_dict(d: dict) -> CellResult:
    """The cell a :func:`cell_dict` mapping was made from."""
    names = {f.name for f in fields(CellResult)}
    return CellResult(**{k: v for k, v in d.items() if k in names})


class CellCache:
    """The finished cells of a long table, kept in a JSON file (``path``) so that a table stopped
    part-way goes on from the next cell: ``key -> value``, each key naming all that made its cell
    (:meth:`key`: the model file's path, size and modification time, and every setting of the cell),
    so a cell made by another model file or under other settings is never reused. Written atomically
    after every :meth:`put`; :meth:`remove` once the table is written. An unreadable file is
    started afresh (``discarded`` says so)."""

    def __init__(self, path: str | Path | None):
        self.path = None if path is None else Path(path)  # None: kept in memory only
        self.data: dict[str, object] = {}
        self.discarded = False
        self.hits = 0  # the cells :meth:`kept` found
        if self.path is not None and self.path.exists():
            try:
                data = json.loads(self.path.read_text())
                # every key is a cell's key (a JSON object, :meth:`key`), every value a mapping
                if not isinstance(data, dict) or not all(k.startswith("{") and isinstance(v, dict) for k, v in data.items()):
                    raise ValueError("not a cell cache")
                self.data = data
            except ValueError:
                self.discarded = True

    @staticmethod
    def key(model, **settings) -> str:
        """The key of a cell of ``model`` (a file, a run directory, or a name such as "teacher")."""
        ident = str(model)
        try:
            from acemsl.export import resolve_model_path

            f = resolve_model_path(model)
            st = f.stat()
            ident = f"{f}|{st.st_size}|{st.st_mtime_ns}"
        except (ValueError, OSError):
            pass
        return json.dumps({"model": ident, **settings}, sort_keys=True)

    def kept(self, key: str) -> CellResult | None:
        """The cell kept under ``key``; None when there is none, or when the entry is not a cell of
        this version (a file from an older one: the cell runs again)."""
        value = self.data.get(key)
        if value is None:
            return None
        try:
            cell = cell_from_dict(value)
        except TypeError:
            return None
        self.hits += 1
        return cell

    def cell(self, key: str, make: Callable[[], CellResult]) -> CellResult:
        """The cell kept under ``key``, else ``make()``, then kept under ``key``."""
        cell = self.kept(key)
        if cell is None:
            cell = make()
            self.put(key, cell_dict(cell))
        return cell

    def put(self, key: str, value) -> None:
        from acemsl.checkpoint import atomic_write

        self.data[key] = value
        if self.path is None:
            return
        text = json.dumps(self.data).encode()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(self.path, lambda f: f.write(text))

    def __len__(self) -> int:
        return len(self.data)

    def remove(self) -> None:
        if self.path is not None:
            self.path.unlink(missing_ok=True)


def write_tables(cells: list[CellResult], out_dir: str | Path, name: str = "model") -> dict[str, Path]:
    import csv

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "results.json", "csv": out / "results.csv", "md": out / "tables.md"}
    paths["json"].write_text(json.dumps([cell_dict(c) for c in cells], indent=2))
    with open(paths["csv"], "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(cell_dict(cells[0]).keys()))
        w.writeheader()
        for c in cells:
            w.writerow(cell_dict(c))
    paths["md"].write_text(markdown_tables(cells, name) + "\n")
    return paths


def write_table(rows: list[dict], out_dir, stem: str, markdown: str, command: str | None = None) -> dict[str, Path]:
    """``OUT/STEM.md`` (``markdown``, the command that made it first) and ``OUT/STEM.json`` (``rows``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"md": out / f"{stem}.md", "json": out / f"{stem}.json"}
    paths["md"].write_text((f"`{command}`\n\n" if command else "") + markdown.rstrip() + "\n")
    paths["json"].write_text(json.dumps(rows, indent=2))
    return paths

