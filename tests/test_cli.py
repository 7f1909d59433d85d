"""The acemsl command: render and the demo write real pictures."""

import cv2
import numpy as np

from acemsl.cli import main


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


def test_demo_flies_to_the_target(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "reached the target" in out
    for name in ("flight_top.png", "flight_frames.png", "room_5x5x3_top.png"):
        assert cv2.imread(str(tmp_path / name)) is not None


def test_bad_room_is_rejected(capsys):
    import pytest

    with pytest.raises(SystemExit):
        main(["render", "--room", "5x5", "--out", "/tmp/x"])
    assert "WxLxH" in capsys.readouterr().err
