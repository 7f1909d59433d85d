"""The acemsl command: render and the demo write real pictures."""

import cv2
import numpy as np
import pytest

from acemsl.cli import main


def count_frames(path) -> tuple[int, tuple[int, int]]:
    """Decode an MP4 back: (number of frames, (width, height))."""
    import av

    n, size = 0, (0, 0)
    with av.open(str(path)) as c:
        for frame in c.decode(video=0):
            n += 1
            size = (frame.width, frame.height)
    return n, size


def test_render_writes_top_view_and_cameras(tmp_path, capsys):
    assert main(["render", "--room", "5x5x3", "--out", str(tmp_path), "--size", "64", "--drones", "2"]) == 0
    top = cv2.imread(str(tmp_path / "room_5x5x3_top.png"))
    cams = cv2.imread(str(tmp_path / "room_5x5x3_cameras_64.png"))
    assert top.shape[0] > 500 and top.std() > 20
    assert cams.shape == (224, 448, 3) and cams.std() > 10
    # the hidden spots are drawn as red discs: count distinct red blobs
    red = (top[..., 2] > 180) & (top[..., 1] < 60) & (top[..., 0] < 60)
    n, _ = cv2.connectedComponents(red.astype(np.uint8))
    assert n - 1 >= 8


def test_scripted_flight_reaches_the_target(tmp_path):
    from acemsl.demo import scripted_flight

    res = scripted_flight(tmp_path, n_drones=2, image_size=64)
    assert res["reached"] and not res["crashes"] and res["steps"] < 100
    for name in ("flight_top.png", "flight_frames.png"):
        assert cv2.imread(str(tmp_path / name)) is not None


@pytest.mark.slow
def test_demo_flies_a_model_and_writes_a_playable_mp4(tmp_path, capsys):
    from acemsl.export import export_onnx, load_policy_net
    from acemsl.train import resolve_config, train

    run = train(resolve_config("ppo-aec", "smoke", overrides=["ppo.max_steps=128", "ppo.buffer_size=128"]),
                tmp_path / "run", quiet=True)
    onnx_path = export_onnx(load_policy_net(run), tmp_path / "m.onnx")
    assert main(["demo", "--model", str(onnx_path), "--drones", "2", "--episodes", "3", "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "2 drone(s)" in out and "SR" in out
    assert all(f"episode {k}/3, target " in out for k in (1, 2, 3))
    frames, (w, h) = count_frames(tmp_path / "d" / "2drone_flight.mp4")
    assert frames >= 3 * (2 + 15) and w > 240 and h >= 240  # every episode: its start, a step, its end held
    assert cv2.imread(str(tmp_path / "d" / "2drone_trajectories.png")) is not None


def test_shipped_models_have_cards():
    import json

    from acemsl.demo import MODELS_DIR, shipped_models

    for n, path in shipped_models().items():
        card = json.loads(path.with_suffix(".json").read_text())
        assert card["drones"] == n and card["file"] == path.name
        for key in ("method", "preset", "steps", "seed", "command", "eval"):
            assert key in card, key
        assert path.stat().st_size < 10 * 2**20
        assert (MODELS_DIR / (path.stem + ".md")).exists()


def test_shipped_models_can_seed_a_training_run():
    """The cpu preset's network takes the shipped policies back (fine-tuning, --init-from *.onnx)."""
    from acemsl.demo import shipped_models
    from acemsl.train import onnx_init_weights, resolve_config

    for n, path in shipped_models().items():
        cfg = resolve_config("acemsl", "cpu", stages=["stage2"], init_from=str(path),
                             overrides=[f"stages.0.n_drones={n}"])
        state = onnx_init_weights(cfg, cfg.stages[0], path)
        assert state["normalizer.count"] > 1e5 and float(state["log_std"].abs().sum()) > 0


def test_bad_room_is_rejected(capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["render", "--room", "5x5", "--out", "/tmp/x"])
    assert "WxLxH" in capsys.readouterr().err


@pytest.mark.slow
def test_replay_of_a_run_directory(tmp_path, capsys):
    from acemsl.train import resolve_config, train

    run = train(resolve_config("ppo-aec", "smoke", overrides=["ppo.max_steps=128", "ppo.buffer_size=128"]),
                tmp_path / "run", quiet=True)
    assert main(["replay", str(run), "--episodes", "2", "--t-max", "15", "--out", str(tmp_path / "r"), "--tag", "x"]) == 0
    assert count_frames(tmp_path / "r" / "x_flight.mp4")[0] >= 2
    assert "SR" in capsys.readouterr().out


def test_a_reader_that_stops_early_ends_the_command_quietly(tmp_path):
    """`acemsl reproduce CONFIG --plan | head -1`: the rest of the output has nowhere to go; the
    command ends without a traceback, with the status of a Unix tool killed by SIGPIPE (141). The
    reader here (`true`) is gone before the command writes anything, so every run hits the case."""
    import subprocess
    import sys

    cmd = f"{sys.executable} -m acemsl.cli reproduce configs/experiments/paper.yaml --plan --runs {tmp_path} | true"
    out = subprocess.run(["bash", "-c", f"{cmd}; echo ${{PIPESTATUS[0]}}"], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "141", (out.stdout, out.stderr)
    assert "Traceback" not in out.stderr and "BrokenPipe" not in out.stderr, out.stderr


def test_a_broken_pipe_elsewhere_is_a_bug_not_a_quiet_stop(monkeypatch):
    """A BrokenPipeError while standard output is fine (a simulator worker's socket) raises."""
    import acemsl.cli as cli

    def broken(args):
        raise BrokenPipeError("a worker's socket")

    monkeypatch.setattr(cli, "cmd_plot", broken)
    with pytest.raises(BrokenPipeError, match="worker"):
        cli.main(["plot", "some-run"])
