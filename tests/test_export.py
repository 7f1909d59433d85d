"""ONNX export with ML-Agents' interface: names, order, agreement with PyTorch, validation."""

import math

import numpy as np
import onnx
import pytest
import torch

from acemsl.export import OnnxPolicy, export_onnx, import_onnx_policy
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_export_cli_from_a_run_directory(tmp_path):
    from acemsl.cli import main
    from acemsl.train import resolve_config, train

    cfg = resolve_config("ppo-aec", "smoke", overrides=["ppo.max_steps=128", "ppo.buffer_size=128"])
    run = train(cfg, tmp_path / "run", quiet=True)
    assert main(["export", str(run), "--out", str(tmp_path / "p.onnx"), "--deterministic"]) == 0
    pol = OnnxPolicy(tmp_path / "p.onnx", image_size=36, vector_size=17)
    a, m = pol(np.zeros((2, 3, 36, 36), np.float32), np.zeros((2, 17), np.float32), pol.initial_memory(2))
    assert a.shape == (2, 4) and m.shape == (2, 1, 32)


def _randomised(net):
    with torch.no_grad():  # weights unlike any fresh initialisation, so that a misplaced one shows
        for p in net.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    return net


@pytest.mark.slow
@pytest.mark.parametrize("shared", [True, False])
def test_import_recovers_the_exported_policy_exactly(tmp_path, shared):
    src = _randomised(_net(shared_encoder=shared))
    path = export_onnx(src, tmp_path / "m.onnx")  # stochastic (as shipped): log_std is in the graph
    torch.manual_seed(123)
    dst = ActorCritic(NetConfig(image_size=36, vector_size=17, hidden_units=32, memory_size=32, shared_encoder=shared))
    head = dst.value_head.weight.detach().clone()
    missing = import_onnx_policy(path, dst)
    assert missing == ["value_head.weight", "value_head.bias"]
    ref = src.state_dict()
    for k, v in dst.state_dict().items():
        if k.startswith(("pi", "mu", "log_std")):
            assert torch.allclose(v, ref[k], atol=1e-6), k
    assert torch.allclose(dst.normalizer.mean, ref["normalizer.mean"], atol=1e-5)
    assert torch.allclose(dst.normalizer.var, ref["normalizer.var"], rtol=1e-4)
    # the critic starts from the policy's trunk (its own CNN too when not shared) and its own head
    for k in ("mlp.0.weight", "lstm.weight_hh_l0", "lstm.bias_ih_l0"):
        assert torch.equal(dst.state_dict()["v." + k], dst.state_dict()["pi." + k])
    if not shared:
        assert torch.equal(dst.v_encoder.dense[0].weight, src.pi_encoder.dense[0].weight)
    assert torch.equal(dst.value_head.weight, head)
    # same actions as the source, step by step through the LSTM
    rng = np.random.default_rng(1)
    s1, s2 = src.initial_state(2), dst.initial_state(2)
    for _ in range(5):
        img = torch.from_numpy(rng.random((1, 2, 3, 36, 36), dtype=np.float32))
        vec = torch.from_numpy(rng.normal(size=(1, 2, 17)).astype(np.float32))
        with torch.no_grad():
            mu1, ls1, _, s1 = src(img, vec, s1)
            mu2, ls2, _, s2 = dst.eval()(img, vec, s2)
        assert torch.allclose(mu1, mu2, atol=1e-5) and torch.allclose(ls1, ls2)


def test_import_refuses_a_network_of_another_shape(tmp_path):
    path = export_onnx(_net(), tmp_path / "m.onnx", deterministic=True)
    wider = ActorCritic(NetConfig(image_size=36, vector_size=17, hidden_units=64, memory_size=32))
    with pytest.raises(ValueError, match=r"pi_encoder.dense.0.weight has shape \(32, 64\).*needs \(64, 64\)"):
        import_onnx_policy(path, wider)
    with pytest.raises(ValueError, match="obs_1 expects 17"):
        import_onnx_policy(path, ActorCritic(NetConfig(image_size=36, vector_size=14, hidden_units=32, memory_size=32)))


def test_import_check_catches_a_graph_it_misreads(tmp_path):
    path = export_onnx(_randomised(_net()), tmp_path / "m.onnx", deterministic=True)
    m = onnx.load(str(path))
    lstm = next(n for n in m.graph.node if n.op_type == "LSTM")
    for a in lstm.attribute:  # a graph that computes something else from the same weights
        if a.name == "activations":
            a.strings[:] = [b"Sigmoid", b"Sigmoid", b"Tanh"]
    if not any(a.name == "activations" for a in lstm.attribute):
        lstm.attribute.append(onnx.helper.make_attribute("activations", ["Sigmoid", "Sigmoid", "Tanh"]))
    onnx.save(m, str(tmp_path / "odd.onnx"))
    net = ActorCritic(NetConfig(image_size=36, vector_size=17, hidden_units=32, memory_size=32))
    with pytest.raises(ValueError, match="do not reproduce the file's outputs"):
        import_onnx_policy(tmp_path / "odd.onnx", net)


def test_channel_standardisation_undoes_gains_and_offsets_and_folding_keeps_a_cnn():
    from acemsl.nn import NatureCNN, standardise_channels

    torch.manual_seed(0)
    x = torch.rand(4, 3, 64, 64) * 0.5 + 0.2
    y = x * torch.tensor([0.7, 1.0, 1.3]).view(1, 3, 1, 1) + torch.tensor([0.1, -0.05, 0.0]).view(1, 3, 1, 1)
    sx, sy = standardise_channels(x), standardise_channels(y)
    assert torch.allclose(sx.mean((2, 3)), torch.zeros(4, 3), atol=1e-5)
    assert (sx - sy).abs().max() < 0.1 and (x - y).abs().max() > 0.1  # nearly the same (the floor keeps a little)
    flat = standardise_channels(torch.full((1, 3, 8, 8), 0.4) + 0.01 * torch.randn(1, 3, 8, 8))
    assert flat.abs().max() < 1.0  # a plain wall's noise is not blown up
    raw = NatureCNN(64)
    folded = NatureCNN(64)
    folded.load_state_dict(raw.state_dict())
    m, s = x.mean((0, 2, 3)), torch.sqrt(x.var((2, 3)).mean(0) + 0.05**2)
    folded.fold_standardisation(m, s)
    assert folded.input_norm == "channel"
    # on a frame whose channels have exactly that mean and spread, the folded CNN gives the raw one's output
    z = standardise_channels(x[:1]) * s.view(1, 3, 1, 1) + m.view(1, 3, 1, 1)
    with torch.no_grad():
        assert torch.allclose(folded(x[:1]), raw(z), atol=1e-4)
    with pytest.raises(ValueError, match="input_norm"):
        NatureCNN(64, input_norm="grey")
    wide = NatureCNN(64)
    wide.load_state_dict(raw.state_dict())
    wide.widen_to_both()  # reads the frame standardised as well, the new channels' weights at 0: the same output
    assert wide.input_norm == "both" and wide.conv[0].in_channels == 6
    with torch.no_grad():
        assert torch.allclose(wide(x), raw(x), atol=1e-6)
