"""Methods and presets -> resolved configurations (paper "Adaptive Curriculum Embedded Multistage
Learning", "Baselines and Ablations").

A *method* (``acemsl/configs/methods/NAME.yaml``) is a list of stages, each with the paper's step
budget (``max_steps``); a *preset* (``acemsl/configs/presets/NAME.yaml``) sets the environment,
network and PPO values. They merge into one validated :class:`~acemsl.config.TrainConfig`, which
a run directory keeps as ``RUN/config.yaml``. Also: the network and the environment config of a
stage (``build_net``, ``stage_env_config``) and the ``acemsl train`` command of a config.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import yaml

from acemsl.config import ConfigError, EnvConfig, StageConfig, TrainConfig, is_weights_file, validate

__all__ = ["METHODS", "PRESETS", "CONFIG_DIR", "resolve_config", "config_command", "build_net", "stage_env_config"]


CONFIG_DIR = resources.files("acemsl") / "configs"


METHODS = sorted(p.name[:-5] for p in (CONFIG_DIR / "methods").iterdir() if p.name.endswith(".yaml"))


PRESETS = sorted(p.name[:-5] for p in (CONFIG_DIR / "presets").iterdir() if p.name.endswith(".yaml"))


def _deep_merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _set_path(d, dotted: str, value) -> None:
    """Set ``a.b.0.c``-style paths (integers index lists, e.g. ``stages.0.curriculum.kind``). A
    mapping on the way that is absent or None (an extension's sub-config that is off, such as
    ``net.encoder``) is created: ``net.encoder.init=FILE`` turns it on."""
    keys = dotted.split(".")
    for i, k in enumerate(keys[:-1]):
        if isinstance(d, list):
            try:
                d = d[int(k)]
            except (ValueError, IndexError):
                raise ConfigError(f"override {dotted!r}: {k!r} is not an index of a list of {len(d)}") from None
        else:
            if d.get(k) is None:
                d[k] = {}
            d = d[k]
        if not isinstance(d, (dict, list)):
            raise ConfigError(f"override {dotted!r}: {'.'.join(keys[:i + 1])} is {d!r}, not a mapping")
    last = keys[-1]
    if isinstance(d, list):
        try:
            d[int(last)] = value
        except (ValueError, IndexError):
            raise ConfigError(f"override {dotted!r}: {last!r} is not an index of a list of {len(d)}") from None
    else:
        d[last] = value


def resolve_config(method: str, preset: str = "cpu", seed: int = 0, overrides: list[str] | None = None,
                   stages: list[str] | None = None, init_from: str | None = None,
                   init_must_exist: bool = True) -> TrainConfig:
    """Merge a preset and a method (plus ``key.path=value`` overrides) into a validated TrainConfig.

    ``stages`` keeps only the named stages of the method (in its order; overrides then index the
    kept stages: ``stages.0`` is the first stage run); ``init_from`` (a checkpoint
    file) initialises the first kept stage, e.g. ``stages=["stage2"], init_from="runs/x/stage1/final.pt"``
    runs a method's stage 2 from another run's stage-1 weights; an exported policy (*.onnx) also gives
    ``net.input_norm`` (how its CNN standardises the frames, read from the graph) unless an override
    names it; ``init_must_exist=False`` accepts an ``init_from`` that another run has yet to write (to
    check a configuration before it can train)."""
    if method not in METHODS:
        raise ConfigError(f"method: unknown {method!r} (allowed: {', '.join(METHODS)})")
    if preset not in PRESETS:
        raise ConfigError(f"preset: unknown {preset!r} (allowed: {', '.join(PRESETS)})")
    data = yaml.safe_load((CONFIG_DIR / "presets" / f"{preset}.yaml").read_text()) or {}
    data = _deep_merge(data, yaml.safe_load((CONFIG_DIR / "methods" / f"{method}.yaml").read_text()) or {})
    data.update(method=method, preset=preset, seed=seed)
    if stages:
        known = [s.get("name") for s in data.get("stages", [])]
        unknown = [n for n in stages if n not in known]
        if unknown:
            raise ConfigError(f"stages: unknown {unknown} for method {method!r} (allowed: {known})")
        data["stages"] = [s for s in data["stages"] if s.get("name") in stages]
        kept = {s["name"] for s in data["stages"]}
        dropped = {}  # stage -> the dropped stage it started from
        for s in data["stages"]:
            if s.get("init_from") is not None and s["init_from"] not in kept and not is_weights_file(s["init_from"]):
                dropped[s["name"]] = s["init_from"]
                s["init_from"] = None
    # A method file's ``max_steps`` per stage is the paper's budget; a preset or an override that
    # sets ``ppo.max_steps`` (``sac.max_steps`` for SAC stages) replaces it for every stage (tests, quick
    # trials); ``stages.N.max_steps`` replaces it for one stage.
    budgets = [s.pop("max_steps", None) for s in data.get("stages", [])]
    preset_algo_steps = {k for k in ("ppo", "sac") if "max_steps" in (data.get(k) or {})}
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected key.path=value")
        key, raw = item.split("=", 1)
        _set_path(data, key.strip(), yaml.safe_load(raw))
        if key.strip() in ("ppo.max_steps", "sac.max_steps"):
            preset_algo_steps.add(key.strip().split(".")[0])
    for s, budget in zip(data.get("stages", []), budgets):
        if isinstance(s, dict) and s.get("max_steps") is None and budget is not None \
                and s.get("algo", "ppo") not in preset_algo_steps:
            s["max_steps"] = budget
    if init_from is not None:
        if not is_weights_file(init_from):
            raise ConfigError(f"init_from: {init_from!r} must be a checkpoint (*.pt) or an exported policy (*.onnx)")
        if init_must_exist and not Path(init_from).is_file():
            raise ConfigError(f"init_from: {init_from} does not exist")
        data["stages"][0]["init_from"] = str(init_from)
    elif stages and data["stages"] and data["stages"][0]["name"] in dropped and data["stages"][0].get("init_from") is None:
        first = data["stages"][0]["name"]
        raise ConfigError(f"init_from: stage {first!r} starts from {dropped[first]!r}, which --stages "
                          "dropped; give a checkpoint file with --init-from")
    _input_norm_from_onnx(data, overrides)
    return validate(TrainConfig, data)


def _input_norm_from_onnx(data: dict, overrides) -> None:
    """An exported policy that starts the first stage (``--init-from``, ``--set stages.0.init_from=``, a
    config file) gives ``net.input_norm``: its CNN standardises the frames as the file's graph does,
    unless an override names ``net.input_norm``."""
    stages = data.get("stages") or []
    src = stages[0].get("init_from") if stages and isinstance(stages[0], dict) else None
    given = {item.split("=", 1)[0].strip() for item in overrides or []}
    if not (isinstance(src, str) and src.endswith(".onnx") and Path(src).is_file()) or "net.input_norm" in given:
        return
    from acemsl.onnx_graph import onnx_input_norm

    norm = onnx_input_norm(src)
    if norm is not None:
        data.setdefault("net", {})["input_norm"] = norm


def _flatten(d, prefix=""):
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_flatten(v, f"{prefix}{k}."))
    elif isinstance(d, list) and d and all(isinstance(x, dict) for x in d):
        for i, v in enumerate(d):
            out.update(_flatten(v, f"{prefix}{i}."))
    else:
        out[prefix[:-1]] = d
    return out


_REQUIRED = object()


def _field_default(dotted: str):
    """The default of a TrainConfig field by its path, through optional sub-configs (the default of
    ``env.sim.near_spot.gap``, say, while the preset leaves ``near_spot`` out), as JSON would give it;
    ``_REQUIRED`` for a field without a default (or a path that is no field)."""
    from pydantic import BaseModel

    from acemsl.config import _submodel

    cls, info = TrainConfig, None
    for part in dotted.split("."):
        cls = _submodel(cls)
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)) or part not in cls.model_fields:
            return _REQUIRED
        info = cls.model_fields[part]
        cls = info.annotation
    if info is None or info.is_required():
        return _REQUIRED
    return json.loads(json.dumps(info.default))


def _reference(ref: dict, key: str):
    """What ``key`` is without overrides: its flattened value in ``ref``; where ``ref`` has a
    sub-config there that ``key`` leaves out (None), the sub-config; else the field's default."""
    if key in ref:
        return ref[key]
    if any(k.startswith(key + ".") for k in ref):
        return _REQUIRED
    return _field_default(key)


def config_command(cfg: TrainConfig, run_dir: str = "RUN") -> str:
    """The ``acemsl train`` command line that resolves to ``cfg`` (its ``--set`` overrides are the
    differences from the method + preset defaults; an extension's sub-config that the defaults
    leave out gives its required fields and those that differ from their defaults)."""
    stages = [s.name for s in cfg.stages]
    base = json.loads(resolve_config(cfg.method, cfg.preset, cfg.seed).model_dump_json())
    sel = stages if stages != [st["name"] for st in base["stages"]] else None
    init = cfg.stages[0].init_from if cfg.stages[0].init_from and is_weights_file(cfg.stages[0].init_from) else None
    base["stages"] = [st for st in base["stages"] if st["name"] in stages]  # same order as cfg's
    mine = _flatten(json.loads(cfg.model_dump_json()))
    ref = _flatten(base)
    sets = [f"--set {k}={json.dumps(v) if not isinstance(v, str) else v}" for k, v in mine.items()
            if k not in ("method", "preset", "seed") and _reference(ref, k) != v and not k.endswith("init_from")]
    parts = [f"acemsl train --method {cfg.method} --preset {cfg.preset} --seed {cfg.seed}"]
    if sel:
        parts.append("--stages " + " ".join(sel))
    if init:
        parts.append(f"--init-from {init}")
    return " ".join(parts + sets + [f"--run-dir {run_dir}"])


def build_net(cfg: TrainConfig, stage: StageConfig, env_cfg: EnvConfig):
    from acemsl.env.cts import TARGET_LABEL_SIZE
    from acemsl.nn import ActorCritic, NetConfig

    n = cfg.net
    return ActorCritic(NetConfig.of(
        n, image_size=env_cfg.sim.image_size, vector_size=env_cfg.vector_size,
        aux_dim=TARGET_LABEL_SIZE if cfg.ppo.aux_target is not None else 0,
        critic_extra=TARGET_LABEL_SIZE if n.critic_target else 0,
    ))


def stage_env_config(cfg: TrainConfig, stage: StageConfig) -> EnvConfig:
    data = cfg.env.model_dump()
    data["sim"]["n_drones"] = stage.n_drones
    data["observation"] = stage.observation
    data["epsilon"] = stage.curriculum.epsilon0
    data["autoreset"] = True
    return validate(EnvConfig, data)
