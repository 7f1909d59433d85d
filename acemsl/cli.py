"""The ``acemsl`` command: demo, render (more subcommands arrive with training and deployment)."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

from acemsl.config import CloneConfig, ConfigError, DistillConfig, parse_room


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    return value


def _number(kind: type, lo: float | None = None, hi: float | None = None, lo_open: bool = False):
    """An argparse type: a number of ``kind`` in [lo, hi] (``(lo, hi]`` with ``lo_open``), else one line
    saying what was expected."""
    what = "a whole number" if kind is int else "a number"
    f = str if kind is int else (lambda v: f"{v:g}")
    rng = ("> " if lo_open else ">= ") + f(lo) if hi is None else f"in {'(' if lo_open else '['}{f(lo)}, {f(hi)}]"

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what} {rng}, got {text!r}") from None
        if (lo is not None and (value <= lo if lo_open else value < lo)) or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be {what} {rng}, got {text!r}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


_DRONES = _number(int, 1, 8)  # drones per team (SimConfig.n_drones)
_SHARE = _number(float, 0.0, 1.0)  # a probability: the target-difficulty level (epsilon), packet loss
_SECONDS = _number(float, 0.0)
_SEED = _number(int, 0, 2**31 - 1)


def _room(v: str) -> str:
    try:
        parse_room(v)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return v


def _layout_seed(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        k = -1
    if not 0 <= k < 2**31:
        raise argparse.ArgumentTypeError(f"layout seed must be an integer in [0, 2^31), got {text!r}")
    return k


def _eval_options(p: argparse.ArgumentParser, out: str) -> None:
    """The options ``eval`` and ``compare`` share."""
    p.add_argument("--seed", type=_SEED, default=0)
    p.add_argument("--deterministic", action="store_true", help="mean actions (default: sampled, as the authors' ONNX)")
    p.add_argument("--envs", type=_positive_int, default=16, help="environments run in parallel")
    p.add_argument("--t-max", type=_positive_int, default=None, help="episode limit (default: the model's training value)")
    p.add_argument("--out", default=out)
    p.add_argument("--quiet", action="store_true")


def cmd_render(args: argparse.Namespace) -> int:
    from acemsl.demo import render_room

    for room in args.room:
        for k in args.layout_seed:
            for p in render_room(room, args.out, sizes=tuple(args.size), n_drones=args.drones, seed=args.seed,
                                 hidden=args.hidden, layout_seed=k):
                print(p)
    return 0


def _print_flight(label: str, res: dict) -> None:
    ttr = "-" if res["ttr_steps"] is None else (f"{res['ttr_steps'][0]:.0f} +- {res['ttr_steps'][1]:.0f} steps "
                                               f"({res['ttr_seconds'][0]:.1f} +- {res['ttr_seconds'][1]:.1f} s)")
    print(f"  {label}: SR {res['sr']:.0f} % ({res['successes']}/{res['episodes']}, 95 % CI "
          f"{res['sr_ci'][0]:.0f}-{res['sr_ci'][1]:.0f} %), TTR {ttr}, {res['wall_s']:.0f} s")
    for key in ("video", "png"):
        if res.get(key):
            print(f"    wrote {res[key]}")


def cmd_demo(args: argparse.Namespace) -> int:
    from acemsl.demo import model_flight, render_room, scripted_flight, shipped_models
    from acemsl.generalisation import FIRST_HELD_OUT

    out = Path(args.out)
    models = {args.drones: Path(args.model)} if args.model else shipped_models()
    if models:
        where = "" if not args.layout_seed else f" (furniture layout {args.layout_seed}" + (
            ", never drawn in training)" if args.layout_seed >= FIRST_HELD_OUT else ")")
        print(f"acemsl demo: flying trained models in the {args.room} room{where}, epsilon {args.epsilon}, "
              f"{args.episodes} episodes each, stochastic actions")
        for n, path in sorted(models.items()):
            res = model_flight(path, out, n_drones=n, episodes=args.episodes, epsilon=args.epsilon, seed=args.seed,
                               room=args.room, layout_seed=args.layout_seed)
            _print_flight(f"{n} drone(s) [{path.name}]", res)
        return 0
    print(f"acemsl demo: no model found; flying {args.drones} scripted drone(s) in the {args.room} room")
    for p in render_room(args.room, out, n_drones=args.drones, seed=args.seed):
        print(f"  wrote {p}")
    res = scripted_flight(out, room=args.room, n_drones=args.drones, seed=args.seed, dynamics=args.dynamics)
    status = f"reached the target in {res['steps']} decision steps ({res['seconds']:.1f} s)" if res["reached"] else "did not reach the target"
    print(f"  scripted flight {status}; crashes: {res['crashes'] or 'none'}; wall time {res['wall_s']:.1f} s")
    print(f"  wrote {out / 'flight_top.png'} and {out / 'flight_frames.png'}")
    return 0 if res["reached"] else 1


def cmd_train(args: argparse.Namespace) -> int:
    from acemsl.registry import resolve_config
    from acemsl.trainer import train

    if args.config is not None:  # a recipe file; options on the command line replace its values
        from acemsl.config import RecipeConfig, load_config

        rec = load_config(args.config, RecipeConfig)
        args.method = args.method or rec.method
        args.preset = args.preset or rec.preset
        args.seed = rec.seed if args.seed is None else args.seed
        args.set = [*rec.overrides, *args.set]
        args.stages = args.stages or rec.stages
        args.init_from = args.init_from or rec.init_from
        args.until = args.until or rec.until
    if args.method is None:
        raise ConfigError("--method: required (or give a recipe file with --config)")
    cfg = resolve_config(args.method, args.preset or "cpu", 0 if args.seed is None else args.seed, args.set,
                         stages=args.stages, init_from=args.init_from)
    run_dir = Path(args.run_dir)
    print(f"acemsl train: method {cfg.method}, preset {cfg.preset}, seed {cfg.seed}, stages "
          f"{[s.name for s in cfg.stages]} -> {run_dir}")
    ray = None
    if args.ray is not None:
        from acemsl.distributed import RayOptions

        ray = RayOptions(address=args.ray, workers=args.workers, cpus_per_worker=args.cpus_per_worker)
        print(f"rollouts on Ray ({args.ray}): {args.workers} workers x {args.cpus_per_worker} CPU")
    train(cfg, run_dir, resume=args.resume, quiet=args.quiet, ray=ray, until=args.until)
    paused = any(not (run_dir / s.name / "final.pt").exists() for s in cfg.stages)
    print(f"paused at --until {args.until}: {run_dir} (--resume continues)" if paused else f"done: {run_dir}")
    return 0


def distill_config(args: argparse.Namespace) -> DistillConfig:
    """The :class:`DistillConfig` of ``acemsl distill-encoder``'s options."""
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(DistillConfig) if f.name != "randomise"}
    rand = tuple((k, v) for k, v in (("camera", args.camera), ("appearance", args.appearance)) if v != "off")
    return DistillConfig(**{k: v for k, v in given.items() if v is not None}, randomise=rand)


def cmd_distill_encoder(args: argparse.Namespace) -> int:
    from acemsl.distill import distill

    final = distill(args.model, args.out, distill_config(args), args.method, args.preset, args.stage, args.overrides)
    print(f"acemsl distill-encoder: wrote {final}")
    return 0


def cmd_imitate(args: argparse.Namespace) -> int:
    from acemsl.imitate import clone

    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(CloneConfig)}
    cc = CloneConfig(**{k: v for k, v in given.items() if v is not None})
    if args.init_from is None and not any(o.split("=", 1)[0].strip() == "net.encoder.init" for o in args.overrides):
        raise ConfigError("imitate: give --init-from MODEL or --set net.encoder.init=FILE (the student's frozen "
                          "encoder needs trained weights)")
    final = clone(args.run_dir, args.init_from, args.method, args.preset, args.seed, args.overrides, cc, stage=args.stage)
    print(f"acemsl imitate: wrote {final}")
    return 0


def cmd_pretrain_encoder(args: argparse.Namespace) -> int:
    from acemsl.encoder import pretrain_encoder
    from acemsl.checkpoint import save_encoder

    layouts = tuple(args.layout_seed)
    enc, report = pretrain_encoder(size=args.size, frames=args.frames, epochs=args.epochs, seed=args.seed,
                                   epsilon=args.epsilon, face=args.face, near=args.near, room=args.room,
                                   layout_seeds=layouts,
                                   randomise={"camera": "training", "appearance": "training"} if args.randomise == "training" else None,
                                   depth_grid=args.depth_grid, work_dir=args.work_dir)
    command = (f"acemsl pretrain-encoder --out {args.out} --size {args.size} --frames {args.frames} --epochs {args.epochs}"
               f" --seed {args.seed} --epsilon {args.epsilon:g} --face {args.face:g} --near {args.near:g} --room {args.room}"
               f" --layout-seed {' '.join(str(x) for x in layouts)}" + (" --randomise training" if args.randomise == "training" else "")
               + (f" --depth-grid {args.depth_grid}" if args.depth_grid else ""))
    save_encoder(args.out, enc, args.size, note=command + "\n" + "\n".join(report.lines()))
    for line in report.lines():
        print(line)
    print(f"wrote {args.out} (for --set net.encoder.init={args.out} --set net.encoder.freeze=true)")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from acemsl import reproduce

    from acemsl.results import recorded_arms, write_results

    exp = reproduce.load_experiment(args.config)
    root = Path(args.runs) if args.runs else Path("runs") / exp.name
    out = Path(args.results_dir or exp.results_dir)
    if args.rehearse:  # the whole campaign at a few hundred steps per stage, in its own directory
        exp, root, out = reproduce.rehearsal(exp), Path(args.rehearse) / "runs", Path(args.rehearse)
    md, js = out / "results.md", out / "results" / "results.json"
    recorded = recorded_arms(js) if args.keep_recorded and not args.rehearse else None
    if args.plan:
        print(reproduce.plan(exp, root, recorded))
        return 0

    def results() -> None:
        write_results(exp, root, md, js, args.config, recorded)
        print(f"wrote {md} and {js}")

    if args.results:
        results()
        return 0
    left = reproduce.run(exp, root, evaluate=not args.no_eval, only=args.arms, recorded=recorded,
                         log=lambda m: print(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {m}", flush=True))
    print(reproduce.plan(exp, root, recorded))
    results()
    if args.rehearse and left == 0:
        print(f"rehearsal passed: every arm trained, evaluated and written up ({md}); the campaign's code paths run")
    return 0 if left == 0 else 1


def cmd_plot(args: argparse.Namespace) -> int:
    from acemsl.plot import plot_runs

    out = plot_runs(args.runs, args.out, stage=args.stage, labels=args.labels, max_steps=args.max_steps)
    print(out)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from acemsl.export import export_onnx, load_policy_net, resolve_model_path

    src = resolve_model_path(args.model)
    out = export_onnx(load_policy_net(src), args.out, deterministic=args.deterministic,
                      extra_deterministic_output=args.extra_deterministic_output)
    print(f"{src} -> {out}")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    import time

    from acemsl.evaluate import evaluate_grid, markdown_tables, model_name, write_tables

    t0 = time.perf_counter()
    cache = _cell_cache(args.out, "results")
    cells = evaluate_grid(args.model, args.tdl, args.drones, args.room, args.episodes, args.seed,
                          args.deterministic, args.envs, args.t_max, quiet=args.quiet, layout_seeds=tuple(args.layout_seed),
                          cache=cache)
    name = model_name(args.model)
    paths = write_tables(cells, args.out, name)
    cache.remove()
    print(markdown_tables(cells, name))
    print(f"wrote {', '.join(str(p) for p in paths.values())} in {time.perf_counter() - t0:.0f} s")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    import time

    from acemsl.compare import compare_models, markdown_compare, write_compare

    t0 = time.perf_counter()
    rows = compare_models(args.model_a, args.model_b, args.drones, args.tdl, args.room, args.episodes, args.seed,
                          args.deterministic, args.envs, args.t_max, quiet=args.quiet)
    paths = write_compare(rows, args.out)
    print(markdown_compare(rows))
    print(f"wrote {', '.join(str(p) for p in paths.values())} in {time.perf_counter() - t0:.0f} s")
    return 0


def _table_command(name: str, compute, write, markdown) -> int:
    """Run ``compute()`` (its ValueError: one line), write its rows with the command line that made
    them (``write(rows, command)``), print the table and where it went."""
    import shlex
    import time

    t0 = time.perf_counter()
    try:
        rows = compute()
    except ValueError as err:
        raise ConfigError(str(err)) from None
    command = f"acemsl {name} " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 2 else None
    paths = write(rows, command)
    print(markdown(rows))
    print(f"wrote {', '.join(str(p) for p in paths.values())} in {time.perf_counter() - t0:.0f} s")
    return 0


def _cell_cache(out_dir: str, table: str):
    """OUT/TABLE.partial.json: the cells a stopped table command finished (removed once the table is written)."""
    from acemsl.evaluate import CellCache

    cache = CellCache(Path(out_dir) / f"{table}.partial.json")
    if cache.discarded:
        print(f"{cache.path}: unreadable; the table starts afresh", flush=True)
    elif len(cache):
        print(f"{cache.path}: {len(cache)} cells finished before; those of the same models and settings are not run again",
              flush=True)
    return cache


def cmd_robustness(args: argparse.Namespace) -> int:
    from acemsl.robustness import DEFAULT_SETS, markdown_robustness, robustness, write_robustness

    say = None if args.quiet else (lambda r: print(f"  {r['name']} {r['set']}: SR {r['sr']:.1f} %", flush=True))
    cache = _cell_cache(args.out, "robustness")
    rc = _table_command(
        "robustness",
        lambda: robustness(args.model, args.drones, args.sets or DEFAULT_SETS, args.episodes, args.tdl, args.seed,
                           args.envs, args.t_max or 1000, args.room, progress=say, cache=cache),
        lambda rows, command: write_robustness(rows, args.out, command), markdown_robustness)
    cache.remove()
    return rc


def cmd_generalisation(args: argparse.Namespace) -> int:
    from acemsl.generalisation import HELD_OUT, generalisation, markdown_generalisation, write_generalisation

    say = None if args.quiet else (lambda r: print(f"  {r['name']} {r['room']} eps {r['tdl']:g} {r['layouts']}: "
                                                   f"SR {r['sr']:.1f} %", flush=True))
    cache = _cell_cache(args.out, "generalisation")
    rc = _table_command(
        "generalisation",
        lambda: generalisation(args.model, args.drones, args.room, args.tdl, tuple(args.held_out or HELD_OUT),
                               args.episodes, args.base_episodes, args.teacher_drones, args.seed, args.envs,
                               args.t_max or 1000, progress=say, deterministic=args.deterministic, cache=cache,
                               teacher_route=args.teacher_route),
        lambda rows, command: write_generalisation(rows, args.out, command), markdown_generalisation)
    cache.remove()
    return rc


def cmd_replay(args: argparse.Namespace) -> int:
    from acemsl.demo import model_flight

    res = model_flight(args.model, args.out, n_drones=args.drones, episodes=args.episodes, epsilon=args.epsilon,
                       seed=args.seed, room=args.room, t_max=args.t_max, tag=args.tag, layout_seed=args.layout_seed)
    _print_flight(f"{args.drones} drone(s) [{Path(args.model).name}]", res)
    return 0


def cmd_emulate(args: argparse.Namespace) -> int:
    """Serve emulated Tellos until Ctrl-C; the emulator's events (SDK mode, takeoff, landing,
    auto-land, crash, emergency, faults) are printed to stderr, one line each, as they happen."""
    import logging
    import time

    from acemsl.config import SimConfig
    from acemsl.deploy.emulator import TelloEmulator

    events = logging.getLogger("acemsl.deploy")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s.%(msecs)03d %(message)s", datefmt="%H:%M:%S"))
    handler.setLevel(logging.INFO)
    level = events.level
    events.addHandler(handler)
    if events.getEffectiveLevel() > logging.INFO:
        events.setLevel(logging.INFO)
    try:
        # the emulator's physics at 25 Hz (2 x 0.02 s), as TelloEmulator's default
        sim = SimConfig(room=args.room, n_envs=1, n_drones=args.drones, image_size=64, decision_period=2,
                        dynamics=args.dynamics)
        emu = TelloEmulator(args.drones, sim=sim, seed=args.seed, fps=args.fps, packet_loss=args.packet_loss,
                            latency=args.latency, drop_video=args.drop_video, drop_state=args.drop_state)
        pose_server = None
        try:
            emu.start()
            from acemsl.deploy.mocap import UdpPoseServer

            pose_server = UdpPoseServer(emu, "127.0.0.1", args.pose_port)
            print(f"  mock motion capture (poses of the drones and 'target'): emulator://127.0.0.1:{args.pose_port}",
                  flush=True)
            hosts = ", ".join(f"{n} at {h}:{emu.cmd_port}" for n, h in zip(emu.names, emu.hosts))
            print(f"acemsl emulate: {args.drones} emulated Tello EDU(s) in the {args.room} room, {args.dynamics} "
                  f"dynamics ({hosts}); "
                  "Ctrl-C stops", flush=True)
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            if pose_server is not None:
                pose_server.close()
            emu.close()
    finally:
        events.removeHandler(handler)
        events.setLevel(level)
    return 0


def _parse_drone(url: str):
    """``tello://HOST[:PORT][?bind=LOCAL_IP&name=NAME]`` -> (host, port, bind_ip, name)."""
    from urllib.parse import parse_qs, urlparse

    u = urlparse(url)
    if u.scheme != "tello" or not u.hostname:
        raise argparse.ArgumentTypeError(f"--drone {url!r}: expected tello://HOST[?bind=LOCAL_IP&name=NAME]")
    q = parse_qs(u.query)
    return u.hostname, u.port or 8889, q.get("bind", ["0.0.0.0"])[0], q.get("name", [None])[0]


def cmd_fly(args: argparse.Namespace) -> int:
    from acemsl.config import parse_room
    from acemsl.deploy.fly import DroneLink, Flight, Safety
    from acemsl.deploy.mocap import open_pose_source
    from acemsl.deploy.tello import TelloClient
    from acemsl.export import OnnxPolicy

    policy = OnnxPolicy(args.model, seed=args.seed, threads=2)  # validated before anything takes off
    poses = open_pose_source(args.mocap)
    links = []
    try:
        for i, url in enumerate(args.drone):
            host, port, bind, name = _parse_drone(url)
            c = TelloClient(host, cmd_port=port, bind_ip=bind, name=name or f"tello{i}")
            c.connect()
            print(f"{c.name}: battery {c.battery()} %")
            c.streamon()
            links.append(DroneLink(c, name or f"tello{i}"))
        # everything that can refuse the flight is checked on the ground
        try:
            flight = Flight(policy, links, poses, target=args.target, safety=Safety(bounds=parse_room(args.room)),
                            reach_distance=args.reach, brake_time=args.brake_time)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        try:
            for d in links:
                d.client.takeoff()
        except BaseException:  # one drone failed to take off (or Ctrl-C): the others land
            flight.land_all()
            raise
        res = flight.run(timeout=args.timeout)
        rest = [f"{d:.2f}" if d is not None else "-" for d in res.get("rest_distance", [])]
        print(f"fly: {'reached the target' if res['reached'] else 'did not reach the target'} in {res['seconds']:.1f} s; "
              f"distances {['%.2f' % d for d in res.get('distance', [])]}" + (f", at rest (horizontal) {rest}" if rest else ""))
        return 0 if res["reached"] else 1
    finally:
        for d in links:
            d.client.close()
        if hasattr(poses, "close"):
            poses.close()


def cmd_bench(args: argparse.Namespace) -> int:
    import tempfile

    from acemsl.deploy.bench import PAPER_LAPTOP, bench_deploy

    models = list(args.model or [])
    if not models:  # the shipped model and an untrained 224x224 one of the paper's size
        from acemsl.demo import shipped_models
        from acemsl.export import export_onnx
        from acemsl.nn import ActorCritic, NetConfig

        models = [str(p) for p in shipped_models().values()]
        tmp = Path(tempfile.mkdtemp()) / "paper224.onnx"
        export_onnx(ActorCritic(NetConfig(image_size=224, vector_size=17)), tmp)
        models.append(str(tmp))
    print(f"Table devices on this machine (mean +- std, ms), one drone, onnxruntime on {args.threads} CPU thread(s)")
    print(f"{'component':>22} " + " ".join(f"{Path(m).stem[:18] + ' (' + str(bench_deploy(m, 20)['image_size']) + ')':>26}" for m in models)
          + f" {'paper laptop (224)':>22}")
    results = [bench_deploy(m, args.repeats, threads=args.threads) for m in models]
    for key, label in (("image", "image processing"), ("model", "ONNX model"), ("control", "control commands"), ("all", "all process")):
        row = " ".join(f"{r[key][0]:>17.2f} +- {r[key][1]:<5.2f}" for r in results)
        pm, ps = PAPER_LAPTOP[key]
        print(f"{label:>22} {row} {pm:>14.2f} +- {ps:<5.2f}")
    print(f"{'all process (fps)':>22} " + " ".join(f"{r['fps'][0]:>17.1f} +- {r['fps'][1]:<5.1f}" for r in results)
          + f" {51.2:>14.1f} +- {1.3:<5.1f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="acemsl", description="Visual drone swarms that search for a hidden target (ACEMSL).")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="bird's-eye view with numbered hidden spots and drone camera images")
    r.add_argument("--room", nargs="+", type=_room, default=["5x5x3"])
    r.add_argument("--out", default="out/render")
    r.add_argument("--size", nargs="+", type=_number(int, 16, 512), default=[224, 64])
    r.add_argument("--drones", type=_DRONES, default=2)
    r.add_argument("--seed", type=_SEED, default=0)
    r.add_argument("--hidden", action="store_true", help="hide the target in C instead of B")
    r.add_argument("--layout-seed", type=_layout_seed, nargs="+", default=[0], metavar="K",
                   help="furniture layouts (0: the base room at 5x5x3, the Table tests rooms at other sizes); "
                        "files of a layout other than 0 are named room_<room>_layout<K>_*")
    r.set_defaults(func=cmd_render)
    d = sub.add_parser("demo", help="the main demo: the shipped models fly episodes in plain view and hidden (video, tables)")
    d.add_argument("--room", type=_room, default="5x5x3")
    d.add_argument("--out", default="out/demo")
    d.add_argument("--drones", type=_DRONES, default=2)
    d.add_argument("--seed", type=_SEED, default=0)
    d.add_argument("--dynamics", choices=["velocity", "quadrotor"], default="velocity")
    d.add_argument("--model", default=None, help="an ONNX file or run directory instead of the shipped models")
    d.add_argument("--episodes", type=_positive_int, default=8)
    d.add_argument("--epsilon", type=_SHARE, default=0.3)
    d.add_argument("--layout-seed", type=_layout_seed, default=0, metavar="K",
                   help="the room's furniture layout (0: the base room; 1001-1010: the held-out layouts no training draws)")
    d.set_defaults(func=cmd_demo)
    from acemsl.registry import METHODS, PRESETS

    t = sub.add_parser("train", help="train a method (multistage, with curriculum) into a run directory")
    t.add_argument("--config", default=None, metavar="FILE",
                   help="a recipe file (method, preset, seed, overrides, stages, init_from, until; configs/recipes/)")
    t.add_argument("--method", default=None, choices=METHODS)
    t.add_argument("--preset", default=None, choices=PRESETS, help="default: cpu")
    t.add_argument("--run-dir", required=True)
    t.add_argument("--seed", type=_SEED, default=None, help="default: 0")
    t.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set ppo.max_steps=100000 --set env.sim.n_envs=8")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="collect rollouts in Ray actors: no ADDRESS starts a local instance on loopback, "
                        "'auto' or HOST:PORT joins a cluster (ray start --head)")
    t.add_argument("--workers", type=_positive_int, default=2, help="Ray rollout workers (with --ray)")
    t.add_argument("--cpus-per-worker", type=_number(float, 0.0, lo_open=True), default=1.0, help="CPUs Ray reserves per worker (with --ray)")
    t.add_argument("--stages", nargs="+", default=None, metavar="NAME",
                   help="run only these stages of the method (e.g. stage2)")
    t.add_argument("--init-from", default=None, metavar="CKPT",
                   help="checkpoint (*.pt) or exported policy (*.onnx, e.g. a shipped model: its critic starts "
                        "fresh) whose weights initialise the first stage run, e.g. another run's stage1/final.pt")
    t.add_argument("--until", type=_positive_int, default=None, metavar="STEPS",
                   help="pause once the stage being trained has STEPS agent steps (checkpoint, no final.pt); "
                        "--resume with a larger --until or none continues, e.g. to compare methods at equal steps")
    t.set_defaults(func=cmd_train)
    im = sub.add_parser("imitate", help="behaviour cloning + DAgger from the scripted search teacher (an extension) "
                                        "into RUN/STAGE/final.pt; run it again to resume")
    im.add_argument("run_dir", metavar="RUN")
    im.add_argument("--init-from", default=None, help="the student's start: a checkpoint (*.pt) or exported policy (*.onnx); "
                    "without it, a fresh policy on the encoder of --set net.encoder.init=FILE")
    im.add_argument("--method", default="acemsl")
    im.add_argument("--preset", default="cpu")
    im.add_argument("--seed", type=_SEED, default=0)
    im.add_argument("--stage", default=None, help="the method's stage to clone into (default: its last)")
    im.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                    help="config override, e.g. env.sim.layout_pool=[1,32] (repeatable)")
    for f in dataclasses.fields(CloneConfig):  # one option per field; defaults and checks are CloneConfig's
        im.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=None, help=f"default {f.default}")
    im.set_defaults(func=cmd_imitate)
    de = sub.add_parser("distill-encoder", help="a policy with its CNN distilled to see through the camera's and the room's "
                        "randomisation what it saw clean (an extension) into OUT/STAGE/final.pt; run it again to resume")
    de.add_argument("model", help="the policy: an exported model (*.onnx) or a checkpoint (*.pt)")
    de.add_argument("--out", required=True, metavar="OUT")
    de.add_argument("--method", default="acemsl")
    de.add_argument("--preset", default="cpu")
    de.add_argument("--stage", default=None, help="the method's stage the policy belongs to (default: its last)")
    de.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                    help="config override (repeatable)")
    de.add_argument("--camera", default="training", help="the camera's randomisation (SimConfig.randomise.camera): "
                    "a set name or 'off' (default training)")
    de.add_argument("--appearance", default="training", help="the room's appearance (SimConfig.randomise.appearance): "
                    "a set name or 'off' (default training)")
    de.add_argument("--no-augment", dest="augment", action="store_const", const=False, default=None,
                    help="the camera's effects as the randomised world drew them per episode, not afresh per mini-batch")
    de.add_argument("--appearance-per-episode", dest="fresh_appearance", action="store_const", const=False, default=None,
                    help="draw the room's appearance once per episode, not afresh for every rendered decision")
    for f in dataclasses.fields(DistillConfig):  # one option per field; defaults and checks are DistillConfig's
        if f.name not in ("randomise", "augment", "fresh_appearance"):
            de.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=None, help=f"default {f.default}")
    de.set_defaults(func=cmd_distill_encoder)
    pe = sub.add_parser("pretrain-encoder", help="train the image encoder from the simulator by supervision (for "
                        "net.encoder.init with net.encoder.freeze: PPO's fast path; an extension)")
    pe.add_argument("--out", required=True, metavar="FILE.pt")
    pe.add_argument("--size", type=_positive_int, default=64, help="image size (the run's env.sim.image_size)")
    pe.add_argument("--frames", type=_positive_int, default=64000)
    pe.add_argument("--epochs", type=_positive_int, default=20)
    pe.add_argument("--seed", type=_SEED, default=1)
    pe.add_argument("--epsilon", type=_SHARE, default=0.5, help="share of hidden targets")
    pe.add_argument("--face", type=_SHARE, default=0.8, help="share of the poses turned toward the target")
    pe.add_argument("--near", type=_SHARE, default=0.0, help="share of the poses 0.5-2 m from the target")
    pe.add_argument("--room", type=_room, default="5x5x3")
    pe.add_argument("--randomise", choices=("none", "training"), default="none",
                    help="training: the frames through the camera's effects and the room's appearance at their training ranges")
    pe.add_argument("--layout-seed", type=_layout_seed, nargs="+", default=[0], metavar="K",
                    help="furniture layouts the frames are split over (0: the base room)")
    pe.add_argument("--depth-grid", type=_number(int, 0, 16), default=0, metavar="G",
                    help="also learn the frame's depth on a GxG grid (nearest surface per cell, clipped at 3 m), "
                         "so that the features see the furniture (0: off)")
    pe.add_argument("--work-dir", default=None, metavar="DIR",
                    help="keep the rendered frames and a checkpoint per epoch here; the same command again resumes")
    pe.set_defaults(func=cmd_pretrain_encoder)
    rp_ = sub.add_parser("reproduce", help="train every arm of an experiment grid (YAML) to its budget, resumably, "
                         "then evaluate them")
    rp_.add_argument("config", help="experiment file, e.g. configs/experiments/paper.yaml")
    rp_.add_argument("--plan", action="store_true", help="print the arms, their budgets and what is done; run nothing")
    rp_.add_argument("--runs", default=None, metavar="DIR", help="run directories (default: runs/NAME)")
    rp_.add_argument("--arms", nargs="+", default=None, metavar="ARM", help="only these arms")
    rp_.add_argument("--rehearse", default=None, metavar="DIR",
                     help="run the whole experiment at a few hundred steps per stage and 2 episodes per cell in DIR "
                          "(minutes), to find a broken arm before the campaign")
    rp_.add_argument("--no-eval", action="store_true", help="train only")
    rp_.add_argument("--results", action="store_true",
                     help="only regenerate the results page (RESULTS_DIR/results.md, RESULTS_DIR/results/results.json)")
    rp_.add_argument("--results-dir", default=None, metavar="RESULTS_DIR", help="default: the experiment's results_dir")
    rp_.add_argument("--keep-recorded", action="store_true",
                     help="arms that RESULTS_DIR/results/results.json records as finished and evaluated, with the same "
                          "definition (method, seed, preset, overrides, budgets, tables, evaluation settings), and that have "
                          "no finished run here, count as done: not trained again, their tables and curves kept "
                          "(for a machine that lost its run directories); an arm it records as training keeps its recorded "
                          "steps and curves on the results page while the run here is behind them")
    rp_.set_defaults(func=cmd_reproduce)
    pl = sub.add_parser("plot", help="the paper's four-panel learning-curve figure from run directories")
    pl.add_argument("runs", nargs="+")
    pl.add_argument("--out", default="out/curves.png")
    pl.add_argument("--stage", default=None, help="stage to plot (default: the last stage of each run)")
    pl.add_argument("--labels", nargs="*", default=None)
    pl.add_argument("--max-steps", type=_positive_int, default=None, metavar="STEPS",
                    help="cut each curve at the first point at or beyond STEPS (equal-budget comparisons)")
    pl.set_defaults(func=cmd_plot)
    ex = sub.add_parser("export", help="export a trained policy to ONNX with ML-Agents' interface")
    ex.add_argument("model", help="run directory or checkpoint file")
    ex.add_argument("--out", required=True)
    ex.add_argument("--deterministic", action="store_true", help="output the clipped mean instead of a sample")
    ex.add_argument("--extra-deterministic-output", action="store_true",
                    help="add ML-Agents 2.x's deterministic_continuous_actions output (six outputs)")
    ex.set_defaults(func=cmd_export)
    ev = sub.add_parser("eval", help="success rate and time to reach tables (checkpoint, run directory or ONNX)")
    ev.add_argument("model")
    ev.add_argument("--tdl", nargs="+", type=_SHARE, default=[0.3, 0.5, 0.7, 0.9])
    ev.add_argument("--episodes", type=_positive_int, default=500)
    ev.add_argument("--drones", nargs="+", type=_DRONES, default=[1])
    ev.add_argument("--room", nargs="+", type=_room, default=["5x5x3"])
    ev.add_argument("--layout-seed", type=_layout_seed, nargs="+", default=[0], metavar="K",
                    help="furniture layouts, a cell each (0: the base room at 5x5x3, the Table tests rooms at other sizes)")
    _eval_options(ev, "out/eval")
    ev.set_defaults(func=cmd_eval)
    cp = sub.add_parser("compare", help="two models on the same (paired) episodes: SR, and TTR where both reach the target")
    cp.add_argument("model_a")
    cp.add_argument("model_b")
    cp.add_argument("--drones", nargs=2, type=_positive_int, default=[2, 1], metavar=("N_A", "N_B"),
                    help="swarm sizes of A and B (default: 2 1)")
    cp.add_argument("--tdl", nargs="+", type=_SHARE, default=[0.3])
    cp.add_argument("--episodes", type=_positive_int, default=300)
    cp.add_argument("--room", type=_room, default="5x5x3")
    _eval_options(cp, "out/compare")
    cp.set_defaults(func=cmd_compare)
    rb = sub.add_parser("robustness", help="SR, plain-view and hidden SR under camera and appearance perturbation sets, the same episodes for every set")
    rb.add_argument("model", nargs="+")
    rb.add_argument("--drones", nargs="+", type=_positive_int, default=[1], help="swarm size per model (one for all)")
    rb.add_argument("--sets", nargs="+", default=None, help="perturbation sets (default: all; see acemsl.robustness.SETS and APPEARANCE_SETS)")
    rb.add_argument("--tdl", type=_SHARE, default=0.3)
    rb.add_argument("--episodes", type=_positive_int, default=100)
    rb.add_argument("--room", type=_room, default="5x5x3")
    _eval_options(rb, "out/robustness")
    rb.set_defaults(func=cmd_robustness)
    ge = sub.add_parser("generalisation", help="SR, plain-view and hidden SR in the base room and on held-out furniture layouts")
    ge.add_argument("model", nargs="*", help="models (ONNX, checkpoint or run directory); none: the teacher only")
    ge.add_argument("--drones", nargs="+", type=_positive_int, default=[1], help="swarm size per model (one for all)")
    ge.add_argument("--teacher-drones", type=_positive_int, default=None, help="add the scripted search teacher with N drones")
    ge.add_argument("--teacher-route", choices=("spots", "sweep"), default="spots",
                    help="the teacher's route: every hiding place (spots) or a lawnmower through fixed viewpoints (sweep)")
    ge.add_argument("--room", type=_room, nargs="+", default=["5x5x3", "8x8x3"])
    ge.add_argument("--tdl", type=_SHARE, nargs="+", default=[0.3, 0.7])
    ge.add_argument("--held-out", type=_layout_seed, nargs="+", default=None, metavar="K",
                    help="held-out layout seeds (default: acemsl.generalisation.HELD_OUT, 1001-1010)")
    ge.add_argument("--episodes", type=_positive_int, default=10, help="episodes per held-out layout")
    ge.add_argument("--base-episodes", type=_positive_int, default=100, help="episodes in the base layout")
    _eval_options(ge, "out/generalisation")
    ge.set_defaults(func=cmd_generalisation)
    rp = sub.add_parser("replay", help="fly any model (run directory, checkpoint or ONNX) and write MP4 + PNG")
    rp.add_argument("model")
    rp.add_argument("--episodes", type=_positive_int, default=8)
    rp.add_argument("--drones", type=_DRONES, default=1)
    rp.add_argument("--epsilon", type=_SHARE, default=0.3)
    rp.add_argument("--room", type=_room, default="5x5x3")
    rp.add_argument("--seed", type=_SEED, default=0)
    rp.add_argument("--t-max", type=_positive_int, default=1000)
    rp.add_argument("--tag", default=None, help="file name prefix (default: NdroneS)")
    rp.add_argument("--layout-seed", type=_layout_seed, default=0, metavar="K", help="the room's furniture layout (0: the base room)")
    rp.add_argument("--out", default="out/replay")
    rp.set_defaults(func=cmd_replay)
    em = sub.add_parser("emulate", help="serve emulated Tello EDUs (SDK 2.0 over UDP on 127.0.0.N) backed by the simulator")
    em.add_argument("--drones", type=_DRONES, default=1)
    em.add_argument("--room", type=_room, default="5x5x3")
    em.add_argument("--seed", type=_SEED, default=0)
    em.add_argument("--dynamics", choices=["velocity", "quadrotor"], default="velocity",
                    help="velocity: first-order velocity tracking, always level; quadrotor: thrust and attitude, "
                         "so the state packets' pitch and roll tilt while the drone accelerates")
    em.add_argument("--fps", type=_number(float, 0.0, 60.0, lo_open=True), default=15.0, help="video frames per second")
    em.add_argument("--packet-loss", type=_SHARE, default=0.0, help="share of datagrams dropped")
    em.add_argument("--latency", type=_SECONDS, default=0.0, help="s added to every answer")
    em.add_argument("--drop-video", action="store_true")
    em.add_argument("--drop-state", action="store_true")
    em.add_argument("--pose-port", type=_number(int, 1, 65535), default=7777, help="UDP port of the mock motion-capture stream")
    em.set_defaults(func=cmd_emulate)
    fl = sub.add_parser("fly", help="fly an ONNX policy on Tello EDUs (real or emulated) from motion-capture poses")
    fl.add_argument("--model", required=True)
    fl.add_argument("--drone", action="append", required=True, help="tello://HOST[?bind=LOCAL_IP&name=NAME], repeat per drone")
    fl.add_argument("--mocap", required=True, help="emulator://HOST:PORT or vrpn|optitrack|vicon|qualisys://HOST[?y_up=1]")
    fl.add_argument("--target", default="target", help="rigid-body name of the target in the pose stream")
    fl.add_argument("--room", type=_room, default="5x5x3", help="room size for the geofence")
    fl.add_argument("--reach", type=_number(float, 0.0, lo_open=True), default=0.5)
    fl.add_argument("--brake-time", type=_SECONDS, default=0.3,
                    help="s: stop when the drone's position this far ahead, at its current velocity, is within reach")
    fl.add_argument("--timeout", type=_number(float, 0.0, lo_open=True), default=120.0)
    fl.add_argument("--seed", type=_SEED, default=0)
    fl.set_defaults(func=cmd_fly)
    be = sub.add_parser("bench", help="benchmarks: `acemsl bench deploy` prints the paper's Table devices here")
    be.add_argument("what", choices=["deploy"])
    be.add_argument("--model", nargs="*", default=None)
    be.add_argument("--repeats", type=_number(int, 2), default=300)
    be.add_argument("--threads", type=_positive_int, default=2, help="onnxruntime intra-op threads")
    be.set_defaults(func=cmd_bench)
    return p


def _error_line(message: str) -> str:
    """``acemsl: error: MESSAGE`` on one line (a message that lists several fields joins them with "; ")."""
    head, *rest = [line.strip() for line in str(message).splitlines() if line.strip()] or ["(no message)"]
    return f"acemsl: error: {head}" + (f" {'; '.join(rest)}" if rest else "")


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line, ``acemsl: error: ...`` with a pointer to ``--help``, exit status 2."""

    def error(self, message: str):
        self.exit(2, _error_line(f"{message} (see {self.prog} --help)") + "\n")


def main(argv: list[str] | None = None) -> int:
    """Run a subcommand. A mistake of the user's (a bad option, value or file: :class:`ConfigError`)
    prints one line, ``acemsl: error: ...``, and returns 2; anything else is a bug and raises."""
    args = build_parser().parse_args(argv)
    try:
        rc = int(args.func(args) or 0)
        sys.stdout.flush()  # inside the try: a reader gone before the last buffered output ends quietly too
        return rc
    except (ConfigError, argparse.ArgumentTypeError) as err:
        print(_error_line(str(err)), file=sys.stderr)
        return 2
    except BrokenPipeError:
        if not _stdout_gone():  # another pipe (a simulator worker's socket): a bug, not the reader
            raise
        # the reader went away (`acemsl ... | head`): stop quietly, as a Unix tool does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so the exit's flush cannot fail again
        return 141


def _stdout_gone() -> bool:
    """Whether standard output is a pipe whose reader has closed it (poll reports an error on it)."""
    import select

    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLERR)
        return any(ev & select.POLLERR for _, ev in poller.poll(0))
    except (OSError, ValueError, AttributeError):
        return False


if __name__ == "__main__":
    sys.exit(main())
