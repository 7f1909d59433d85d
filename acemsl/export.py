"""ONNX export with ML-Agents' interface, so scripts written for ML-Agents models run ours unchanged.

Inputs (in this order): ``obs_0`` [B, 3, H, W] float in [0, 1] (the camera), ``obs_1`` [B, V]
(the vector observation, V = 14 or 17; absent for visual-only models), ``recurrent_in``
[B, 1, memory_size]. Outputs (in this order): ``version_number`` (= [3]), ``memory_size``
(= [256]), ``continuous_actions`` [B, 4], ``continuous_action_output_shape`` (= [4]),
``recurrent_out`` [B, 1, memory_size]. The batch axis is dynamic. The memory is the policy's
LSTM state cat(h, c) (ML-Agents 0.27: ``recurrent_in[..., :128]`` is h, the rest c).

The vector-observation normalisation is baked into the graph. ``continuous_actions`` is, as in
ML-Agents, a *sample* mu + randn * sigma clipped as ``clamp(x, -3, 3) / 3``; with
``deterministic=True`` it is the clipped mean instead. ML-Agents 2.x's extra
``deterministic_continuous_actions`` output is opt-in (``extra_deterministic_output``) because
it breaks scripts that unpack exactly five outputs.

:func:`OnnxPolicy` validates a model file against this interface and against what the caller will
feed it before use; a file that is missing, unreadable or of another interface raises
:class:`~acemsl.config.ConfigError` naming the file and what was expected.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from acemsl.config import ConfigError
from acemsl.nn import ActorCritic, copy_leading_columns
from acemsl.onnx_graph import graph_constants, input_norm_of

__all__ = ["PolicyExport", "export_onnx", "OnnxPolicy", "load_policy_net", "import_onnx_policy"]

MLAGENTS_VERSION = 3
#: the outputs every ML-Agents-style policy file has (``deterministic_continuous_actions`` is optional)
ONNX_OUTPUTS = ("version_number", "memory_size", "continuous_actions", "continuous_action_output_shape", "recurrent_out")
#: the vector observations a policy can take: the paper's 17 floats, or 14 without the teammate's
VECTOR_SIZES = (14, 17)


class PolicyExport(nn.Module):
    """The policy half of an :class:`ActorCritic`, one decision step, ML-Agents' signature."""

    def __init__(self, net: ActorCritic, deterministic: bool = False, extra_deterministic_output: bool = False):
        super().__init__()
        self.net = net
        self.deterministic = deterministic
        self.extra = extra_deterministic_output
        self.h = net.cfg.lstm_hidden
        self.register_buffer("version_number", torch.tensor([float(MLAGENTS_VERSION)]))
        self.register_buffer("memory_size_out", torch.tensor([float(net.cfg.memory_size)]))
        self.register_buffer("action_shape", torch.tensor([float(net.cfg.action_dim)]))

    def forward(self, obs_0, *rest):
        net = self.net
        if net.cfg.vector_size:
            obs_1, recurrent_in = rest
            vec = net._vec(obs_1[None])
        else:
            (recurrent_in,) = rest
            vec = None
        h = recurrent_in[:, 0, : self.h]
        c = recurrent_in[:, 0, self.h:]
        enc = net.pi_encoder(obs_0)[None]
        feat, (h2, c2) = net.pi(enc, vec, (h, c))
        mu = net.mu(feat[0])
        mean_action = torch.clamp(mu, -3.0, 3.0) / 3.0
        if self.deterministic:
            action = mean_action
        else:
            action = torch.clamp(mu + torch.randn_like(mu) * net.log_std.exp(), -3.0, 3.0) / 3.0
        memory = torch.cat([h2, c2], -1)[:, None]
        out = [self.version_number, self.memory_size_out, action, self.action_shape]
        if self.extra:
            out.append(mean_action)
        out.append(memory)
        return tuple(out)


def export_onnx(net: ActorCritic, out: str | Path, deterministic: bool = False, extra_deterministic_output: bool = False,
                opset: int = 17) -> Path:
    """Write ``net``'s policy as ONNX with ML-Agents' names; checks the file with ``onnx.checker``."""
    import onnx

    if not hasattr(net, "pi_encoder"):
        raise ConfigError("ONNX export supports the PPO policies (recurrent, ML-Agents' interface); SAC-AEC is feed-forward")
    if not net.cfg.use_lstm:
        raise ConfigError("export needs a recurrent policy (net.use_lstm=true): ML-Agents' interface has recurrent_in")
    net = net.eval().cpu()
    wrapper = PolicyExport(net, deterministic, extra_deterministic_output).eval()
    s, v, m = net.cfg.image_size, net.cfg.vector_size, net.cfg.memory_size
    args = [torch.zeros(1, 3, s, s)]
    inputs = ["obs_0"]
    if v:
        args.append(torch.zeros(1, v))
        inputs.append("obs_1")
    args.append(torch.zeros(1, 1, m))
    inputs.append("recurrent_in")
    outputs = ["version_number", "memory_size", "continuous_actions", "continuous_action_output_shape"]
    if extra_deterministic_output:
        outputs.append("deterministic_continuous_actions")
    outputs.append("recurrent_out")
    dyn = {name: {0: "batch"} for name in inputs}
    dyn.update({"continuous_actions": {0: "batch"}, "recurrent_out": {0: "batch"}})
    if extra_deterministic_output:
        dyn["deterministic_continuous_actions"] = {0: "batch"}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    with torch.no_grad():
        torch.onnx.export(wrapper, tuple(args), str(tmp), input_names=inputs, output_names=outputs,
                          dynamic_axes=dyn, opset_version=opset, dynamo=False, do_constant_folding=True)
    model = onnx.load(str(tmp))
    onnx.checker.check_model(model)
    tmp.replace(out)
    return out


def resolve_model_path(path: str | Path) -> Path:
    """A checkpoint file, or a run directory (its last finished stage's ``final.pt``, else the
    newest checkpoint of its last stage with any). A missing path, or a directory without any,
    raises :class:`~acemsl.config.ConfigError`."""
    import yaml

    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise ConfigError(f"{path}: no such file or directory; expected a checkpoint (*.pt) or a run directory")
    order = []
    if (path / "config.yaml").exists():
        try:
            saved = yaml.safe_load((path / "config.yaml").read_text()) or {}
            order = [s["name"] for s in saved.get("stages", [])]
        except (yaml.YAMLError, AttributeError, KeyError, TypeError):
            raise ConfigError(f"{path / 'config.yaml'}: not a run's configuration (expected the stages that "
                              "acemsl train writes)") from None
    order = order or sorted(p.name for p in path.iterdir() if p.is_dir())
    for name in reversed(order):
        if (path / name / "final.pt").exists():
            return path / name / "final.pt"
        ckpts = sorted((path / name / "checkpoints").glob("ckpt_*.pt"))
        if ckpts:
            return ckpts[-1]
    raise ConfigError(f"{path}: no final.pt or checkpoints/ckpt_*.pt in any stage (stages: {', '.join(order) or 'none'}); "
                      "expected a run directory of acemsl train")


def load_policy_net(path: str | Path) -> ActorCritic:
    """The :class:`ActorCritic` of a checkpoint, ``final.pt`` or run directory (``weights_only=True``)."""
    import json

    from acemsl.config import TrainConfig, validate
    from acemsl.checkpoint import load_checkpoint
    from acemsl.registry import build_net, stage_env_config

    if Path(path).suffix == ".onnx":
        raise ConfigError(f"{path}: an exported ONNX policy; expected a checkpoint (*.pt) or a run directory")
    data = load_checkpoint(resolve_model_path(path))
    cfg = validate(TrainConfig, json.loads(data["config"]))
    stage = next(s for s in cfg.stages if s.name == data["stage"])
    env_cfg = stage_env_config(cfg, stage)
    state = data["net"] if "net" in data else data["ppo"]["net"]
    if stage.algo == "sac":
        from acemsl.algo.sac import SACNet

        net = SACNet.for_run(cfg, env_cfg)
        net.load_state_dict(state)
        net.image_size, net.vector_size = env_cfg.sim.image_size, env_cfg.vector_size
        return net.eval()
    net = build_net(cfg, stage, env_cfg)
    net.load_state_dict(state)
    return net.eval()


class OnnxPolicy:
    """An ML-Agents-style ONNX policy run with onnxruntime, validated before use.

    ``OnnxPolicy(path, image_size=64, vector_size=17)`` raises :class:`~acemsl.config.ConfigError`
    (a ``ValueError``) naming the file and the input when the file is missing or unreadable, when
    its graph lacks ML-Agents' interface (inputs ``obs_0`` [B, 3, H, H], optionally ``obs_1``
    [B, 14 or 17], ``recurrent_in`` [B, 1, M]; the outputs :data:`ONNX_OUTPUTS`, ``continuous_actions``
    [B, 4] and ``recurrent_out`` [B, 1, M]), or when its inputs do not match what the caller will
    feed it.
    """

    def __init__(self, path: str | Path, image_size: int | None = None, vector_size: int | None = None,
                 seed: int | None = None, threads: int = 1, deterministic: bool = False):
        import onnx
        import onnxruntime as ort
        from google.protobuf.message import DecodeError
        from onnxruntime.capi import onnxruntime_pybind11_state as ort_errors

        self.path = Path(path)
        if not self.path.is_file():
            raise ConfigError(f"{self.path}: no such file; expected an ONNX policy (*.onnx)")
        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        model: bytes | str = str(self.path)
        try:
            proto = onnx.load(str(self.path))
        except DecodeError:
            raise ConfigError(f"{self.path}: not an ONNX file (the protobuf does not parse); expected an ONNX policy "
                              "such as acemsl export writes") from None
        if not proto.graph.node:
            raise ConfigError(f"{self.path}: the ONNX file holds no graph; expected an ONNX policy such as acemsl export writes")
        samplers = [n for n in proto.graph.node if n.op_type in ("RandomNormalLike", "RandomNormal")]
        if seed is not None and samplers:  # seed the sampling nodes so that stochastic runs are reproducible
            for i, node in enumerate(samplers):
                for a in list(node.attribute):
                    if a.name == "seed":
                        node.attribute.remove(a)
                node.attribute.append(onnx.helper.make_attribute("seed", float(seed + i)))
            model = proto.SerializeToString()
        try:
            self.session = ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])
        except (ort_errors.InvalidProtobuf, ort_errors.InvalidGraph, ort_errors.InvalidArgument, ort_errors.Fail,
                ort_errors.NotImplemented) as err:
            reason = str(err).split(":", 3)[-1].strip().splitlines()[0] if str(err) else type(err).__name__
            raise ConfigError(f"{self.path}: onnxruntime cannot load the graph ({reason}); expected an ONNX policy "
                              "such as acemsl export writes") from None
        ins = {i.name: i for i in self.session.get_inputs()}
        outs = [o.name for o in self.session.get_outputs()]
        self._check_interface(ins, {o.name: o for o in self.session.get_outputs()})
        self.image_size = int(ins["obs_0"].shape[2])
        self.vector_size = int(ins["obs_1"].shape[1]) if "obs_1" in ins else 0
        self.memory_size = int(ins["recurrent_in"].shape[2])
        if image_size is not None and image_size != self.image_size:
            raise ConfigError(f"{self.path}: obs_0 expects {self.image_size}x{self.image_size} images, caller gives {image_size}x{image_size}")
        if vector_size is not None and vector_size != self.vector_size:
            raise ConfigError(f"{self.path}: obs_1 expects {self.vector_size} floats, caller gives {vector_size}")
        self._out_index = {n: i for i, n in enumerate(outs)}
        self.graph = proto.graph  # as read (sampling seeds aside), for import_onnx_policy
        # which output gives the actions, and what they are: the file decides, not the request
        self._actions = "continuous_actions"
        if deterministic and samplers:
            if "deterministic_continuous_actions" not in outs:
                raise ConfigError(f"{self.path}: the file samples its actions and has no deterministic_continuous_actions "
                                 "output; for mean actions export with --deterministic or --extra-deterministic-output, "
                                 "or evaluate the checkpoint")
            self._actions = "deterministic_continuous_actions"
        #: "stochastic" when the actions returned are samples, else "deterministic"
        self.mode = "stochastic" if samplers and self._actions == "continuous_actions" else "deterministic"

    def _check_interface(self, ins: dict, outs: dict) -> None:
        """ML-Agents' names and shapes (see the class); a ``ConfigError`` naming the first mismatch."""
        expected = "an ML-Agents-style policy such as acemsl export writes"
        for name in ("obs_0", "recurrent_in"):
            if name not in ins:
                raise ConfigError(f"{self.path}: input {name!r} missing (inputs: {list(ins)}); expected {expected}")
        extra = [n for n in ins if n not in ("obs_0", "obs_1", "recurrent_in")]
        if extra:
            raise ConfigError(f"{self.path}: unexpected input(s) {extra}; expected obs_0, obs_1 (optional) and "
                              f"recurrent_in of {expected}")
        missing = [n for n in ONNX_OUTPUTS if n not in outs]
        if missing:
            raise ConfigError(f"{self.path}: output(s) {missing} missing (outputs: {list(outs)}); expected {expected}")

        def fixed(dim) -> bool:
            return isinstance(dim, int) and dim > 0

        shp = ins["obs_0"].shape
        if len(shp) != 4 or shp[1] != 3 or not fixed(shp[2]) or shp[2] != shp[3]:
            raise ConfigError(f"{self.path}: input obs_0 must be [batch, 3, H, H], got {shp}")
        if "obs_1" in ins:
            shp = ins["obs_1"].shape
            if len(shp) != 2 or shp[1] not in VECTOR_SIZES:
                raise ConfigError(f"{self.path}: input obs_1 must be [batch, 14] or [batch, 17], got {shp}")
        mem = ins["recurrent_in"].shape
        if len(mem) != 3 or mem[1] != 1 or not fixed(mem[2]):
            raise ConfigError(f"{self.path}: input recurrent_in must be [batch, 1, memory_size], got {mem}")
        shp = outs["recurrent_out"].shape
        if len(shp) != 3 or shp[1:] != mem[1:]:
            raise ConfigError(f"{self.path}: output recurrent_out must be [batch, 1, {mem[2]}] as recurrent_in, got {shp}")
        for name in ("continuous_actions", "deterministic_continuous_actions"):
            shp = outs[name].shape if name in outs else [None, 4]
            if len(shp) != 2 or shp[1] != 4:
                raise ConfigError(f"{self.path}: output {name} must be [batch, 4] (vx, vy, vz, yaw rate), got {shp}")

    def initial_memory(self, batch: int = 1) -> np.ndarray:
        return np.zeros((batch, 1, self.memory_size), np.float32)

    def __call__(self, image: np.ndarray, vector: np.ndarray | None, memory: np.ndarray):
        """image [B, 3, H, W] float in [0, 1] (or uint8), vector [B, V] -> (actions [B, 4], memory)."""
        img = image.astype(np.float32) / 255.0 if image.dtype == np.uint8 else image.astype(np.float32, copy=False)
        if img.ndim != 4 or img.shape[1:] != (3, self.image_size, self.image_size):
            raise ValueError(f"image must be [B, 3, {self.image_size}, {self.image_size}], got {img.shape}")
        feed = {"obs_0": img, "recurrent_in": memory.astype(np.float32, copy=False)}
        if self.vector_size:
            if vector is None or vector.shape[-1] != self.vector_size:
                raise ValueError(f"vector must be [B, {self.vector_size}], got {None if vector is None else vector.shape}")
            feed["obs_1"] = vector.astype(np.float32, copy=False)
        res = self.session.run(None, feed)
        return res[self._out_index[self._actions]], res[self._out_index["recurrent_out"]]


# ---------------------------------------------------------------------------- import (fine-tuning)

#: ONNX's LSTM gate order is (i, o, f, c); PyTorch's is (i, f, g, o) with g = c.
_ONNX_TO_TORCH_GATES = (0, 2, 3, 1)
#: The normaliser's sample count after an import: the file keeps the statistics, not how many
#: observations made them; a large count keeps them from being overwritten by the first batches.
IMPORTED_NORMALIZER_COUNT = 1e6


def _lstm_gates(w: np.ndarray, h: int) -> np.ndarray:
    return np.concatenate([w[k * h:(k + 1) * h] for k in _ONNX_TO_TORCH_GATES], 0)


def import_onnx_policy(path: str | Path, net: ActorCritic, check: bool = True) -> list[str]:
    """Load the policy of an ML-Agents-style ONNX file written by :func:`export_onnx` into ``net``.

    The file holds the policy only (as ML-Agents' do): the CNN, dense layers, LSTM, action mean
    and log-std, and the vector normalisation folded into the graph. The weights are read by
    tracing the graph (constant folding renames and transposes them), checked for shape against
    ``net`` (``ValueError`` naming the parameter), and then, with ``check``, the imported ``net``
    must reproduce the file's ``recurrent_out`` (and, for a deterministic file, its actions) on
    random inputs. The critic, which the file does not hold, starts as a copy of the policy's
    trunk (and CNN) with ``net``'s own value head. Returns the names of the parameters that did
    not come from the file.
    """
    import onnx

    path = Path(path)
    if not hasattr(net, "pi_encoder") or not net.cfg.use_lstm:
        raise ValueError(f"{path}: only the recurrent PPO policies can start from an ONNX file")
    policy = OnnxPolicy(path, image_size=net.cfg.image_size, vector_size=net.cfg.vector_size)  # validates the interface
    graph = policy.graph
    const = graph_constants(graph)
    consumers: dict[str, list] = {}
    for node in graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)

    def ops(kind: str) -> list:
        return [n for n in graph.node if n.op_type == kind]

    def c(node, idx: int) -> np.ndarray:
        name = node.input[idx] if idx < len(node.input) else ""
        if name not in const:
            raise ValueError(f"{path}: {node.op_type} node {node.name!r} input {idx} is not a constant")
        return const[name]

    def attr(node, name: str, default):
        for a in node.attribute:
            if a.name == name:
                return onnx.helper.get_attribute_value(a)
        return default

    def linear(node) -> tuple[np.ndarray, np.ndarray]:  # Gemm -> torch (weight [out, in], bias [out])
        if attr(node, "alpha", 1.0) != 1.0 or attr(node, "beta", 1.0) != 1.0 or attr(node, "transA", 0):
            raise ValueError(f"{path}: Gemm {node.name!r} is not a plain linear layer")
        w = c(node, 1)
        return (w if attr(node, "transB", 0) else w.T), c(node, 2)

    new: dict[str, np.ndarray] = {}
    convs = ops("Conv")
    want = input_norm_of(graph, const)
    if want != net.pi_encoder.input_norm:
        raise ValueError(f"{path}: its CNN has input_norm {want!r} ({'standardises' if want != 'none' else 'does not standardise'} "
                         f"the frames' channels); the config has net.input_norm={net.pi_encoder.input_norm!r} "
                         f"(set net.input_norm={want})")
    if len(convs) != 3:
        raise ValueError(f"{path}: expected the 3 convolutions of the Nature CNN, found {len(convs)}")
    for k, node in zip((0, 2, 4), convs):
        new[f"pi_encoder.conv.{k}.weight"], new[f"pi_encoder.conv.{k}.bias"] = c(node, 1), c(node, 2)
    gemms = ops("Gemm")
    if len(gemms) != 2:
        raise ValueError(f"{path}: expected 2 Gemm nodes (CNN dense layer, action mean), found {len(gemms)}")
    new["pi_encoder.dense.0.weight"], new["pi_encoder.dense.0.bias"] = linear(gemms[0])
    new["mu.weight"], new["mu.bias"] = linear(gemms[1])
    matmuls = ops("MatMul")
    if len(matmuls) != net.cfg.num_layers:
        raise ValueError(f"{path}: {len(matmuls)} dense layers in the trunk, the config has "
                         f"net.num_layers={net.cfg.num_layers}")
    for k, node in enumerate(matmuls):
        adds = [n for n in consumers.get(node.output[0], []) if n.op_type == "Add"]
        if len(adds) != 1:
            raise ValueError(f"{path}: MatMul {node.name!r} has no bias Add")
        bias_idx = 1 if adds[0].input[0] == node.output[0] else 0
        new[f"pi.mlp.{2 * k}.weight"], new[f"pi.mlp.{2 * k}.bias"] = c(node, 1).T, c(adds[0], bias_idx)
    lstms = ops("LSTM")
    if len(lstms) != 1:
        raise ValueError(f"{path}: expected one LSTM node, found {len(lstms)}")
    lstm, h = lstms[0], net.cfg.lstm_hidden
    if attr(lstm, "hidden_size", None) != h or attr(lstm, "direction", b"forward") not in (b"forward", "forward"):
        raise ValueError(f"{path}: LSTM hidden_size {attr(lstm, 'hidden_size', None)}, the config has "
                         f"net.memory_size={net.cfg.memory_size} (hidden {h})")
    bias = c(lstm, 3)[0]
    new["pi.lstm.weight_ih_l0"] = _lstm_gates(c(lstm, 1)[0], h)
    new["pi.lstm.weight_hh_l0"] = _lstm_gates(c(lstm, 2)[0], h)
    new["pi.lstm.bias_ih_l0"] = _lstm_gates(bias[:4 * h], h)
    new["pi.lstm.bias_hh_l0"] = _lstm_gates(bias[4 * h:], h)
    exps = ops("Exp")
    if exps:
        new["log_std"] = c(exps[0], 0)
    if net.normalizer is not None:
        subs = [n for n in ops("Sub") if any(i in const for i in n.input)]
        divs = [n for n in consumers.get(subs[0].output[0], []) if n.op_type == "Div"] if subs else []
        if not divs:
            raise ValueError(f"{path}: no vector normalisation (Sub, Div) in the graph, the config has net.normalize=true")
        mean, std = c(subs[0], 1).astype(np.float64), c(divs[0], 1).astype(np.float64)
        new["normalizer.mean"], new["normalizer.var"] = mean, np.maximum(std**2 - 1e-8, 0.0)
        new["normalizer.count"] = np.array(IMPORTED_NORMALIZER_COUNT)

    tensors = dict(net.named_parameters())
    tensors.update(net.named_buffers())  # one name per tensor (shared modules are listed once)
    with torch.no_grad():
        for name, arr in new.items():
            if name not in tensors:
                raise ValueError(f"{path}: {name} has no place in the configured network")
            if tuple(tensors[name].shape) != tuple(arr.shape):
                raise ValueError(f"{path}: {name} has shape {tuple(arr.shape)}, the configured network "
                                 f"needs {tuple(tensors[name].shape)}")
            tensors[name].copy_(torch.tensor(np.asarray(arr)))
        copied = set()
        for name, t in tensors.items():  # the critic starts from the policy's trunk (and CNN, if separate)
            for dst, src in (("v.mlp.", "pi.mlp."), ("v.lstm.", "pi.lstm."), ("v_encoder.", "pi_encoder.")):
                if name.startswith(dst) and src + name[len(dst):] in new:
                    s = tensors[src + name[len(dst):]]
                    if s.shape != t.shape:  # an asymmetric critic's first layer: privileged columns start at 0
                        copy_leading_columns(t, s)
                    else:
                        t.copy_(s)
                    copied.add(name)
    if check:
        _check_import(policy, net, deterministic=not exps)
    return [n for n in tensors if n not in new and n not in copied]


def _check_import(policy: OnnxPolicy, net: ActorCritic, deterministic: bool, batch: int = 4) -> None:
    gen = np.random.default_rng(0)
    s, v, m = net.cfg.image_size, net.cfg.vector_size, net.cfg.memory_size
    img = gen.random((batch, 3, s, s), dtype=np.float32)
    vec = gen.normal(size=(batch, v)).astype(np.float32) if v else None
    mem = gen.normal(scale=0.5, size=(batch, 1, m)).astype(np.float32)
    act, mem_out = policy(img, vec, mem)
    wrapper = PolicyExport(net.eval(), deterministic=True)
    with torch.no_grad():
        args = [torch.from_numpy(img)] + ([torch.from_numpy(vec)] if v else []) + [torch.from_numpy(mem)]
        out = wrapper(*args)
    err = float(np.abs(out[-1].numpy() - mem_out).max())
    if deterministic:
        err = max(err, float(np.abs(out[2].numpy() - act).max()))
    if err > 1e-4:
        raise ValueError(f"{policy.path}: the imported weights do not reproduce the file's outputs (max error {err:.2e}); "
                         "the graph is not one acemsl exported")
    net.train()
