"""ONNX export with ML-Agents' interface: names, order, agreement with PyTorch, validation."""

import math

import numpy as np
import onnx
import pytest
import torch

from acemsl.export import OnnxPolicy, export_onnx
from acemsl.nn import ActorCritic, NetConfig, squash_action


def _net(vector_size=17, size=36, **kw):
    torch.manual_seed(0)
    net = ActorCritic(NetConfig(image_size=size, vector_size=vector_size, hidden_units=32, memory_size=32, **kw))
    if net.normalizer is not None:  # a non-trivial normaliser, baked into the graph
        net.normalizer.update(torch.randn(500, vector_size) * 3 + 1)
    return net.eval()


def test_interface_names_and_order(tmp_path):
    path = export_onnx(_net(), tmp_path / "m.onnx")
    m = onnx.load(str(path))
    assert [i.name for i in m.graph.input] == ["obs_0", "obs_1", "recurrent_in"]
    assert [o.name for o in m.graph.output] == [
        "version_number", "memory_size", "continuous_actions", "continuous_action_output_shape", "recurrent_out"]
    pol = OnnxPolicy(path)
    assert (pol.image_size, pol.vector_size, pol.memory_size) == (36, 17, 32)
    out = pol.session.run(None, {"obs_0": np.zeros((5, 3, 36, 36), np.float32), "obs_1": np.zeros((5, 17), np.float32),
                                 "recurrent_in": np.zeros((5, 1, 32), np.float32)})
    assert out[0].tolist() == [3.0] and out[1].tolist() == [32.0] and out[3].tolist() == [4.0]
    assert out[2].shape == (5, 4) and out[4].shape == (5, 1, 32)  # dynamic batch
    six = onnx.load(str(export_onnx(_net(), tmp_path / "m6.onnx", extra_deterministic_output=True)))
    assert [o.name for o in six.graph.output][4] == "deterministic_continuous_actions"


def test_onnxruntime_matches_pytorch_over_a_50_step_recurrent_rollout(tmp_path):
    net = _net()
    pol = OnnxPolicy(export_onnx(net, tmp_path / "m.onnx", deterministic=True), image_size=36, vector_size=17)
    rng = np.random.default_rng(0)
    B = 3
    mem = pol.initial_memory(B)
    state = net.initial_state(B)
    worst = 0.0
    for _ in range(50):
        img = rng.integers(0, 256, (B, 3, 36, 36), dtype=np.uint8)
        vec = rng.normal(size=(B, 17)).astype(np.float32)
        a, mem = pol(img, vec, mem)
        with torch.no_grad():
            mu, _, _, state = net(torch.from_numpy(img)[None], torch.from_numpy(vec)[None], state)
        ref_a = squash_action(mu[0]).numpy()
        ref_m = torch.cat([state[0], state[1]], -1).numpy()
        worst = max(worst, np.abs(a - ref_a).max(), np.abs(mem[:, 0] - ref_m).max())
    assert worst < 1e-4


def test_sampled_actions_follow_the_policy_distribution(tmp_path):
    net = _net()
    with torch.no_grad():
        net.log_std.fill_(math.log(0.3))
    pol = OnnxPolicy(export_onnx(net, tmp_path / "m.onnx"))
    B = 4000
    img = np.full((B, 3, 36, 36), 0.5, np.float32)
    vec = np.zeros((B, 17), np.float32)
    a, _ = pol(img, vec, pol.initial_memory(B))
    with torch.no_grad():
        mu, *_ = net(torch.from_numpy(img[:1])[None], torch.from_numpy(vec[:1])[None], net.initial_state(1))
    np.testing.assert_allclose(a.mean(0), mu[0, 0].numpy() / 3, atol=0.01)
    np.testing.assert_allclose(a.std(0), 0.3 / 3, rtol=0.08)
    assert np.abs(a).max() <= 1.0


def test_visual_only_model_has_no_vector_input(tmp_path):
    m = onnx.load(str(export_onnx(_net(vector_size=0), tmp_path / "v.onnx")))
    assert [i.name for i in m.graph.input] == ["obs_0", "recurrent_in"]


def test_wrong_inputs_are_refused_before_use(tmp_path):
    path = export_onnx(_net(), tmp_path / "m.onnx")
    with pytest.raises(ValueError, match=r"obs_0 expects 36x36 images, caller gives 64x64"):
        OnnxPolicy(path, image_size=64)
    with pytest.raises(ValueError, match=r"obs_1 expects 17 floats, caller gives 14"):
        OnnxPolicy(path, vector_size=14)
    pol = OnnxPolicy(path)
    with pytest.raises(ValueError, match=r"image must be \[B, 3, 36, 36\]"):
        pol(np.zeros((1, 3, 64, 64), np.float32), np.zeros((1, 17), np.float32), pol.initial_memory(1))
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(Exception):
        OnnxPolicy(tmp_path / "junk.onnx")


def test_export_cli_from_a_run_directory(tmp_path):
    from acemsl.cli import main
    from acemsl.train import resolve_config, train

    cfg = resolve_config("ppo-aec", "smoke", overrides=["ppo.max_steps=128", "ppo.buffer_size=128"])
    run = train(cfg, tmp_path / "run", quiet=True)
    assert main(["export", str(run), "--out", str(tmp_path / "p.onnx"), "--deterministic"]) == 0
    pol = OnnxPolicy(tmp_path / "p.onnx", image_size=36, vector_size=17)
    a, m = pol(np.zeros((2, 3, 36, 36), np.float32), np.zeros((2, 17), np.float32), pol.initial_memory(2))
    assert a.shape == (2, 4) and m.shape == (2, 1, 32)
