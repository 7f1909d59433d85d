"""Mistakes a user can act on: one line ``acemsl: error: ...`` naming the file or field, exit status 2."""

import subprocess
import sys

import numpy as np
import onnx
import pytest
import torch
from onnx import TensorProto, helper

from acemsl.cli import main
from acemsl.config import ConfigError


def _fails(capsys, argv: list[str], *names: str) -> str:
    """Run ``acemsl ARGV`` in this process; it must exit 2 with one ``acemsl: error:`` line naming ``names``."""
    try:
        code = main(argv)
    except SystemExit as exit_:  # argparse's usage errors
        code = exit_.code
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert code == 2, (code, out.err)
    assert len(lines) == 1 and lines[0].startswith("acemsl: error: "), out.err
    assert "Traceback" not in out.err + out.out
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def _policy_graph(path, obs_0=("batch", 3, 36, 36), obs_1=("batch", 17), memory=("batch", 1, 8),
                  outputs=("version_number", "memory_size", "continuous_actions", "continuous_action_output_shape",
                           "recurrent_out")):
    """A tiny ONNX graph with ML-Agents' names and the given shapes (constant actions, memory passed through)."""
    f = TensorProto.FLOAT
    inputs = [helper.make_tensor_value_info("obs_0", f, list(obs_0))]
    if obs_1 is not None:
        inputs.append(helper.make_tensor_value_info("obs_1", f, list(obs_1)))
    inputs.append(helper.make_tensor_value_info("recurrent_in", f, list(memory)))
    consts = {"version_number": [3.0], "memory_size": [float(memory[-1])], "continuous_action_output_shape": [4.0]}
    nodes, outs = [], []
    for name in outputs:
        if name == "recurrent_out":
            nodes.append(helper.make_node("Identity", ["recurrent_in"], [name]))
            outs.append(helper.make_tensor_value_info(name, f, list(memory)))
        elif name == "continuous_actions":
            value = helper.make_tensor("zeros", f, [1, 4], [0.0] * 4)
            nodes.append(helper.make_node("Constant", [], [name], value=value))
            outs.append(helper.make_tensor_value_info(name, f, ["batch", 4]))
        else:
            value = helper.make_tensor(name, f, [1], consts[name])
            nodes.append(helper.make_node("Constant", [], [name], value=value))
            outs.append(helper.make_tensor_value_info(name, f, [1]))
    model = helper.make_model(helper.make_graph(nodes, "policy", inputs, outs), opset_imports=[helper.make_opsetid("", 17)])
    onnx.save(model, str(path))
    return path


def test_the_test_graph_is_a_valid_policy(tmp_path):
    from acemsl.export import OnnxPolicy

    pol = OnnxPolicy(_policy_graph(tmp_path / "ok.onnx"))
    assert (pol.image_size, pol.vector_size, pol.memory_size) == (36, 17, 8)
    act, mem = pol(np.zeros((1, 3, 36, 36), np.float32), np.zeros((1, 17), np.float32), pol.initial_memory(1))
    assert act.shape == (1, 4) and mem.shape == (1, 1, 8)


@pytest.mark.parametrize("cmd", [["eval"], ["export", "--out", "x.onnx"], ["replay"]])
def test_missing_model_path(tmp_path, capsys, cmd):
    missing = str(tmp_path / "nothing_here.pt")
    _fails(capsys, [cmd[0], missing, *cmd[1:]], "nothing_here.pt", "no such file", "expected")


def test_missing_onnx_file(tmp_path, capsys):
    _fails(capsys, ["eval", str(tmp_path / "gone.onnx")], "gone.onnx", "no such file", "ONNX")


def test_run_directory_without_checkpoints(tmp_path, capsys):
    (tmp_path / "stage1").mkdir()
    _fails(capsys, ["eval", str(tmp_path)], str(tmp_path), "stage1", "run directory")


def test_corrupt_onnx_file(tmp_path, capsys):
    bad = tmp_path / "random.onnx"
    bad.write_bytes(np.random.default_rng(0).bytes(4096))
    _fails(capsys, ["eval", str(bad)], "random.onnx", "not an ONNX file")
    empty = tmp_path / "empty.onnx"
    empty.write_bytes(b"")
    _fails(capsys, ["eval", str(empty)], "empty.onnx", "no graph")


def test_foreign_onnx_graph(tmp_path, capsys):
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, ["b", 10])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, ["b", 10])
    onnx.save(helper.make_model(helper.make_graph([helper.make_node("Relu", ["x"], ["y"])], "g", [x], [y]),
                                opset_imports=[helper.make_opsetid("", 17)]),  # an opset every onnxruntime here runs
              str(tmp_path / "classifier.onnx"))
    _fails(capsys, ["eval", str(tmp_path / "classifier.onnx")], "classifier.onnx", "'obs_0' missing", "['x']")


@pytest.mark.parametrize("kw, names", [
    ({"obs_0": ("batch", 1, 36, 36)}, ["obs_0", "[batch, 3, H, H]"]),
    ({"obs_0": ("batch", 3, 36, 48)}, ["obs_0", "[batch, 3, H, H]"]),
    ({"obs_1": ("batch", 9)}, ["obs_1", "[batch, 14] or [batch, 17]"]),
    ({"memory": ("batch", 2, 8)}, ["recurrent_in", "[batch, 1, memory_size]"]),
    ({"outputs": ("continuous_actions", "recurrent_out")}, ["version_number", "missing"]),
])
def test_onnx_graph_of_another_shape(tmp_path, capsys, kw, names):
    path = _policy_graph(tmp_path / "other.onnx", **kw)
    _fails(capsys, ["eval", str(path)], "other.onnx", *names)


def test_onnx_graph_with_an_input_it_cannot_be_fed(tmp_path, capsys):
    path = _policy_graph(tmp_path / "masks.onnx")
    m = onnx.load(str(path))
    m.graph.input.append(helper.make_tensor_value_info("action_masks", TensorProto.FLOAT, ["batch", 2]))
    onnx.save(m, str(path))
    _fails(capsys, ["eval", str(path)], "masks.onnx", "action_masks")


def test_corrupt_or_foreign_checkpoints(tmp_path, capsys):
    rnd = tmp_path / "random.pt"
    rnd.write_bytes(np.random.default_rng(1).bytes(4096))
    _fails(capsys, ["eval", str(rnd)], "random.pt", "not a PyTorch file", "acemsl checkpoint")
    (tmp_path / "empty.pt").write_bytes(b"")
    _fails(capsys, ["export", str(tmp_path / "empty.pt"), "--out", str(tmp_path / "x.onnx")], "empty.pt", "acemsl checkpoint")
    torch.save({"weight": torch.zeros(3)}, tmp_path / "state_dict.pt")  # someone else's weights
    _fails(capsys, ["eval", str(tmp_path / "state_dict.pt")], "state_dict.pt", "format tag", "acemsl checkpoint")
    torch.save(torch.nn.Linear(2, 2), tmp_path / "module.pt")  # a pickled module: refused by weights_only=True
    _fails(capsys, ["replay", str(tmp_path / "module.pt")], "module.pt", "Python objects besides tensors")
    assert not (tmp_path / "x.onnx").exists()


def test_export_of_an_onnx_file(tmp_path, capsys):
    path = _policy_graph(tmp_path / "policy.onnx")
    _fails(capsys, ["export", str(path), "--out", str(tmp_path / "again.onnx")], "policy.onnx", "checkpoint (*.pt)")


def test_bad_init_from_checkpoint(tmp_path, capsys):
    bad = tmp_path / "init.pt"
    bad.write_bytes(b"not a checkpoint")
    _fails(capsys, ["train", "--method", "ppo-aec", "--preset", "smoke", "--run-dir", str(tmp_path / "run"),
                    "--init-from", str(bad), "--quiet"], "stages[0].init_from", "init.pt")
    _fails(capsys, ["train", "--method", "ppo-aec", "--preset", "smoke", "--run-dir", str(tmp_path / "run"),
                    "--init-from", str(tmp_path / "absent.pt"), "--quiet"], "init_from", "absent.pt")


def test_encoder_file_of_another_kind(tmp_path):
    from acemsl.train import load_encoder

    (tmp_path / "enc.pt").write_bytes(b"\x00" * 64)
    with pytest.raises(ConfigError, match=r"^net.encoder.init: .*enc.pt: .*acemsl encoder file"):
        load_encoder(tmp_path / "enc.pt", 64, 256)


def test_ray_not_installed(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails as if Ray were not installed
    _fails(capsys, ["train", "--method", "ppo-aec", "--preset", "smoke", "--run-dir", str(tmp_path / "run"), "--ray"],
           "--ray", 'pip install -e ".[ray]"')
    assert not (tmp_path / "run").exists()  # nothing started


def test_unknown_room_and_method(tmp_path, capsys):
    _fails(capsys, ["render", "--room", "5x5", "--out", str(tmp_path)], "--room", "WxLxH", "'5x5'")
    _fails(capsys, ["eval", "m.onnx", "--room", "5x5x30"], "--room", "height")
    _fails(capsys, ["train", "--method", "nope", "--run-dir", str(tmp_path / "r")], "--method", "'nope'", "ppo-aec")
    _fails(capsys, ["train", "--run-dir", str(tmp_path / "r")], "--method", "required")


def test_config_values_out_of_range_are_named_on_one_line(tmp_path, capsys):
    line = _fails(capsys, ["train", "--method", "ppo-aec", "--preset", "smoke", "--run-dir", str(tmp_path / "run"),
                           "--set", "env.t_max=0", "--set", "ppo.gamma=2"], "env.t_max", "[1, 100000]", "ppo.gamma")
    assert "; ppo.gamma" in line and not (tmp_path / "run").exists()


def test_plot_of_a_directory_that_is_no_run(tmp_path, capsys):
    _fails(capsys, ["plot", str(tmp_path), "--out", str(tmp_path / "c.png")], str(tmp_path), "metrics.csv")
    _fails(capsys, ["plot", str(tmp_path / "none"), "--out", str(tmp_path / "c.png")], "none", "no such directory")


@pytest.mark.slow
def test_the_console_command_prints_one_line_and_exits_2(tmp_path):
    bad = tmp_path / "random.onnx"
    bad.write_bytes(np.random.default_rng(2).bytes(4096))
    res = subprocess.run([sys.executable, "-m", "acemsl.cli", "eval", str(bad)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [res.stderr.strip()] and res.stderr.startswith("acemsl: error: ")
    assert "random.onnx" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.parametrize("argv, names", [
    (["emulate", "--drones", "9"], ("--drones", "[1, 8]", "'9'")),
    (["emulate", "--fps", "0"], ("--fps", "(0, 60]")),
    (["emulate", "--packet-loss", "2"], ("--packet-loss", "[0, 1]")),
    (["emulate", "--latency", "-1"], ("--latency", ">= 0")),
    (["bench", "deploy", "--repeats", "0"], ("--repeats", ">= 2")),
    (["eval", "m.onnx", "--episodes", "0"], ("--episodes", ">= 1")),
    (["eval", "m.onnx", "--tdl", "2"], ("--tdl", "[0, 1]")),
    (["eval", "m.onnx", "--drones", "0"], ("--drones",)),
    (["demo", "--episodes", "zero"], ("--episodes", "'zero'")),
    (["replay", "m.onnx", "--epsilon", "1.5"], ("--epsilon",)),
    (["render", "--size", "8"], ("--size", "[16, 512]")),
    (["demo", "--seed", "-1"], ("--seed", "2147483647")),
    (["pretrain-encoder", "--out", "e.pt", "--frames", "256", "--layout-seed", "1", "2"], ("--frames", "320", "256")),
    (["pretrain-encoder", "--out", "e.pt", "--depth-grid", "5"], ("--depth-grid", "5", "64x64")),
])
def test_numbers_out_of_range_name_the_flag(capsys, argv, names):
    _fails(capsys, argv, *names)
