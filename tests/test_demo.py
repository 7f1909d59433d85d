"""The demo's video: every episode flown, one after another, each captioned with its outcome."""

import av
import numpy as np
import pytest

from acemsl.demo import model_flight, shipped_models
from acemsl.video import with_caption

HOLD = 15


def _model(n_drones: int):
    path = shipped_models().get(n_drones)
    if path is None:
        pytest.skip(f"no shipped {n_drones}-drone model")
    return path


def _expected_captions(res: dict, n_drones: int, hold: int):
    """The caption of every frame: the episode and its target, then the step, then the outcome, held."""
    swarm = f"{n_drones} drone{'s' if n_drones > 1 else ''}"
    for d in res["episode_list"]:
        head = f"{swarm}, episode {d['episode']}/{res['episodes']}: target {'hidden' if d['hidden'] else 'in plain view'}"
        for step in range(d["length"]):
            yield [head, f"step {step}"]
        for _ in range(1 + hold):
            yield [head, d["outcome"]]


def _check_video(res: dict, n_drones: int, hold: int) -> int:
    """Decode the MP4 and compare each frame's caption strip with the one it should carry; returns the frame count."""
    expected = list(_expected_captions(res, n_drones, hold))
    n = 0
    with av.open(res["video"]) as c:
        for frame in c.decode(video=0):
            rgb = frame.to_ndarray(format="rgb24")
            assert n < len(expected), "more frames than the episodes flown"
            strip = with_caption(np.zeros((1, rgb.shape[1], 3), np.uint8), expected[n])[:-1]
            # text pixels that differ (brightest channel, so that coloured text compares with white)
            wrong = np.abs(rgb[: len(strip)].max(-1).astype(np.int16) - strip.max(-1)) > 100
            assert wrong.sum() <= 6, (n, expected[n], int(wrong.sum()))
            n += 1
    assert n == len(expected) == res["video_frames"]
    return n


@pytest.mark.slow
def test_demo_video_has_every_episode_captioned(tmp_path, capsys):
    res = model_flight(_model(2), tmp_path, n_drones=2, hold=HOLD)  # the demo's defaults: 8 episodes, epsilon 0.3
    eps = res["episode_list"]
    assert res["episodes"] == len(eps) == 8 and [d["episode"] for d in eps] == list(range(1, 9))
    assert any(d["hidden"] for d in eps) and not res["redrawn_hidden"]
    assert res["successes"] == sum(d["success"] for d in eps)
    ttr = [d["ttr_steps"] for d in eps if d["success"]]
    assert res["ttr_steps"][0] == pytest.approx(np.mean(ttr))
    assert [d["video_frames"] for d in eps] == [d["length"] + 1 + HOLD for d in eps]
    assert _check_video(res, 2, HOLD) >= 100
    out = capsys.readouterr().out
    assert "at least 1 of 8 hidden" in out
    assert out.count("target hidden") == sum(d["hidden"] for d in eps)


def test_demo_draws_a_hidden_target_when_none_is_drawn(tmp_path, capsys):
    model = _model(1)
    # at epsilon 0 no target is drawn hidden; the last episode is drawn again with it hidden
    res = model_flight(model, tmp_path, n_drones=1, episodes=2, epsilon=0.0, t_max=20, hold=HOLD)
    eps = res["episode_list"]
    assert res["episodes"] == 2 and [d["hidden"] for d in eps] == [False, True]
    assert res["redrawn_hidden"] == [2] and eps[1]["redrawn_hidden"] and not eps[0]["redrawn_hidden"]
    assert res["successes"] == sum(d["success"] for d in eps)
    _check_video(res, 1, HOLD)
    out = capsys.readouterr().out
    assert "0 of 2 drawn hidden; episode(s) 2 drawn again hidden" in out
    assert "episode 2/2, target hidden (drawn again)" in out
    plain = model_flight(model, tmp_path, n_drones=1, episodes=2, epsilon=0.0, t_max=20, video=False, min_hidden=0, quiet=True)
    assert not any(d["hidden"] for d in plain["episode_list"]) and not plain["redrawn_hidden"]
    assert capsys.readouterr().out == ""


def test_the_demo_flies_in_a_furniture_layout_it_names(tmp_path, capsys):
    from acemsl.cli import main

    model = _model(1)
    kw = dict(n_drones=1, episodes=3, epsilon=1.0, t_max=5, video=False, quiet=True)  # every target hidden
    base = model_flight(model, tmp_path, **kw)
    other = model_flight(model, tmp_path, layout_seed=1001, **kw)
    assert base["layout_seed"] == 0 and other["layout_seed"] == 1001
    assert base["targets"] != other["targets"]  # the same draws, another room's hiding places
    assert model_flight(model, tmp_path, layout_seed=1001, **kw)["targets"] == other["targets"]
    assert main(["demo", "--model", str(model), "--drones", "1", "--episodes", "1", "--layout-seed", "1001",
                 "--out", str(tmp_path / "demo")]) == 0
    assert "(furniture layout 1001, never drawn in training)" in capsys.readouterr().out
