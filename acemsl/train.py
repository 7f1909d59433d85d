"""``acemsl.train``: the names of the training modules in one place, for scripts and user code.

The code lives in :mod:`acemsl.registry` (methods, presets, config resolution),
:mod:`acemsl.checkpoint` (checkpoint and lineage I/O) and :mod:`acemsl.trainer` (the trainer).
"""

from acemsl.checkpoint import (CKPT_FORMAT, ENCODER_FORMAT, ONNX_LINEAGE, atomic_write, checkpoint_steps, lineage,  # noqa: F401
                               load_checkpoint, load_encoder, load_weights_file, onnx_lineage, save_checkpoint,
                               save_encoder)
from acemsl.registry import CONFIG_DIR, METHODS, PRESETS, build_net, config_command, resolve_config, stage_env_config  # noqa: F401
from acemsl.trainer import (CRITIC_INPUT, METRIC_FIELDS, Trainer, fit_extensions, load_init_weights,  # noqa: F401
                            onnx_init_weights, train)

__all__ = ["CKPT_FORMAT", "ENCODER_FORMAT", "ONNX_LINEAGE", "atomic_write", "checkpoint_steps", "lineage", "load_checkpoint",
           "load_encoder", "load_weights_file", "onnx_lineage", "save_checkpoint", "save_encoder", "CONFIG_DIR", "METHODS",
           "PRESETS", "build_net", "config_command", "resolve_config", "stage_env_config", "CRITIC_INPUT", "METRIC_FIELDS",
           "Trainer", "fit_extensions", "load_init_weights", "onnx_init_weights", "train"]
