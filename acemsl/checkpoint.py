"""Checkpoints and their lineage: what every other module reads.

* ``save_checkpoint`` / ``atomic_write``: written to a temporary file, fsynced, then renamed, so a
  crash never leaves half a file; ``load_checkpoint`` / ``load_weights_file`` read with
  ``torch.load(weights_only=True)`` (no code runs on load; numpy arrays are stored as tensors) and
  turn a missing, corrupt or foreign file into one :class:`~acemsl.config.ConfigError` line.
* Encoder files (``save_encoder``, ``load_encoder``): a pretrained ``NatureCNN`` for
  ``net.encoder.init`` (``acemsl pretrain-encoder``).
* ``lineage``: how the weights of a checkpoint were made, oldest first, following every stage's
  ``init_from`` as far as the files exist; ``onnx_lineage`` for an exported policy (its card and
  hash).
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import torch

from acemsl.config import ConfigError, TrainConfig, validate
from acemsl.registry import config_command

__all__ = ["CKPT_FORMAT", "ENCODER_FORMAT", "save_checkpoint", "load_checkpoint", "load_weights_file", "atomic_write",
           "save_encoder", "load_encoder", "lineage", "onnx_lineage", "checkpoint_steps", "ONNX_LINEAGE"]


CKPT_FORMAT = "acemsl-checkpoint-1"


ENCODER_FORMAT = "acemsl-encoder-1"


def checkpoint_steps(data: dict) -> int:
    """Agent steps of a loaded checkpoint: ``final.pt`` stores them at the top, ``ckpt_*.pt`` in its
    trainer state."""
    return int(data.get("steps", data.get("ppo", {}).get("steps", 0)))


def lineage(path: str | Path) -> list[dict]:
    """How the weights in a checkpoint were made, oldest first: for every training phase its
    stage, agent steps, drones, curriculum and the ``acemsl train`` command (following each
    stage's ``init_from`` checkpoint, or the run's earlier stages, as far as the files exist)."""
    data = load_checkpoint(path)
    cfg = validate(TrainConfig, json.loads(data["config"]))
    name = data["stage"]
    steps = checkpoint_steps(data)
    idx = [s.name for s in cfg.stages].index(name)
    stage = cfg.stages[idx]
    entry = {"checkpoint": str(path), "stage": name, "steps": steps, "drones": stage.n_drones,
             "curriculum": stage.curriculum.model_dump(), "command": config_command(cfg)}
    t = cfg.ppo.teacher
    if stage.algo == "ppo" and t is not None:  # PPO with the search teacher's BC loss (an extension)
        # (the entry keeps its name of the model cards written before ppo.teacher was a sub-config)
        entry["teacher_bc"] = {"weight": t.weight, "schedule": t.schedule, "speed": t.speed}
    if "imitate" in data:  # behaviour cloning (acemsl.imitate), not PPO
        entry.update(imitate=True, command=data["imitate"]["command"], rounds=data["imitate"]["rounds"])
    if "distill" in data:  # the CNN distilled (acemsl.distill), nothing else trained
        d = data["distill"]
        entry.update(distill=True, command=d["command"], pairs=d["report"]["pairs"], epochs=d["epochs"])
    src = stage.init_from
    before: list[dict] = []
    here = Path(path).resolve().parent
    here = here.parent if here.name == "checkpoints" else here  # the stage's directory
    if src and src.endswith(".onnx"):  # as recorded when training started (the file may be replaced since)
        rec = here / ONNX_LINEAGE
        before = json.loads(rec.read_text()) if rec.is_file() else onnx_lineage(src)
    elif src and src.endswith(".pt"):
        before = lineage(src) if Path(src).is_file() else [{"checkpoint": src, "missing": True}]
    elif src:  # an earlier stage of the same run
        prev = here.parent / src / "final.pt"
        before = lineage(prev) if prev.is_file() else [{"checkpoint": str(prev), "missing": True}]
    return before + [entry]


def _to_torch(obj):
    """numpy arrays -> tagged tensors, recursively (checkpoints must load with weights_only=True)."""
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        return {"__ndarray__": torch.from_numpy(a if a.flags.writeable else a.copy())}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: _to_torch(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_torch(v) for v in obj]
    return obj


def _from_torch(obj):
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return obj["__ndarray__"].numpy()
        return {k: _from_torch(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_from_torch(v) for v in obj]
    return obj


def save_checkpoint(path: Path, payload: dict) -> None:
    """Write atomically (see :func:`atomic_write`)."""
    atomic_write(path, lambda f: torch.save(payload, f))


def atomic_write(path: Path, write) -> None:
    """``write(f)`` into a temporary file in the same folder, fsync, then rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    try:
        dfd = os.open(path.parent, os.O_RDONLY)
        os.fsync(dfd)
        os.close(dfd)
    except OSError:  # pragma: no cover - not every filesystem allows it
        pass


def load_weights_file(path: str | Path, expected: str, map_location="cpu"):
    """``torch.load(weights_only=True)`` of a file the user names: a missing, unreadable or corrupt
    file raises :class:`ConfigError` naming it and what was ``expected``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file; expected {expected}")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except OSError as err:
        reason = f"cannot be read ({err.strerror or type(err).__name__})"
    except pickle.UnpicklingError:
        reason = "not a PyTorch file, or one holding Python objects besides tensors (weights_only=True runs no code)"
    except Exception:  # torch.load raises EOFError, KeyError, RuntimeError, ... on bytes of another kind
        reason = "not a PyTorch file, or a truncated one"
    raise ConfigError(f"{path}: {reason}; expected {expected}")


def load_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """Load without executing code (``weights_only=True``); a missing or unreadable file, or one of
    another format, raises :class:`ConfigError`."""
    written = "final.pt or ckpt_*.pt written by acemsl train"
    data = load_weights_file(path, f"an acemsl checkpoint ({written})", map_location)
    if not isinstance(data, dict) or data.get("format") != CKPT_FORMAT:
        found = (f"format {data['format']!r}" if isinstance(data, dict) and "format" in data
                 else f"a {type(data).__name__} without acemsl's format tag")
        raise ConfigError(f"{path}: not an acemsl checkpoint ({found}); expected {written}")
    return data


def save_encoder(path: str | Path, encoder, image_size: int, note: str = "") -> None:
    """Write a ``NatureCNN``'s weights for ``NetworkConfig.encoder.init`` (atomically)."""
    data = {"format": ENCODER_FORMAT, "image_size": int(image_size), "width": int(encoder.dense[0].out_features),
            "note": note, "encoder": {k: v.detach().cpu() for k, v in encoder.state_dict().items()}}
    save_checkpoint(Path(path), data)


def load_encoder(path: str | Path, image_size: int, width: int, field: str = "net.encoder.init") -> dict:
    """The encoder weights of a :func:`save_encoder` file (``weights_only=True``), checked against
    the run's image size and encoder width (``net.hidden_units``)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{field}: {path} does not exist")
    try:
        data = load_weights_file(path, "an acemsl encoder file (written by acemsl.train.save_encoder)")
    except ConfigError as err:
        raise ConfigError(f"{field}: {err}") from None
    if not isinstance(data, dict) or data.get("format") != ENCODER_FORMAT:
        raise ConfigError(f"{field}: {path} is not an acemsl encoder file (format {ENCODER_FORMAT!r}, "
                          "written by acemsl.train.save_encoder)")
    if int(data["image_size"]) != image_size:
        raise ConfigError(f"{field}: {path} holds an encoder for {data['image_size']}x{data['image_size']} images; "
                          f"this run renders {image_size}x{image_size} (env.sim.image_size)")
    if int(data["width"]) != width:
        raise ConfigError(f"{field}: {path} holds an encoder of {data['width']} outputs; this run's is {width} "
                          "(net.hidden_units)")
    return data["encoder"]


#: where a stage started from an ONNX file records that file's lineage (and hash) when it starts
ONNX_LINEAGE = "init_lineage.json"


def onnx_lineage(path: str | Path) -> list[dict]:
    """The lineage of an exported policy: its model card's phases (the ``.json`` beside it; ``lineage``
    in cards written before ``phases``), then the file (with its SHA-256)."""
    import hashlib

    path = Path(path)
    card = path.with_suffix(".json")
    before: list[dict] = []
    if card.is_file():
        try:
            data = json.loads(card.read_text())
            before = list(data.get("phases", data.get("lineage", [])))
        except (ValueError, AttributeError):
            before = []
    entry = {"checkpoint": str(path), "onnx": True, "missing": not path.is_file()}
    if path.is_file():
        entry["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    return before + [entry]
