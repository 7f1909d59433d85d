"""Furniture layouts: the base room unchanged, procedural rooms that keep their promises (every
piece type, no overlaps, every hiding place reachable), evaluation and pictures by layout."""

import hashlib
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from acemsl.sim.scene import (
    FURNITURE,
    Placed,
    box_distances,
    boxes_to_arrays,
    box_overlaps,
    make_layout,
    reachable_spots,
    sofa,
    spot_fits,
)

ROOMS = ["5x5x3", "8x8x3", "10x10x3"]
MODELS = Path(__file__).resolve().parents[1] / "acemsl" / "models"


def _digest(lay) -> str:
    s = repr([(p.furniture.kind, round(p.x, 9), round(p.y, 9), round(p.yaw, 9)) for p in lay.pieces]
             + [(h.number, h.name, tuple(round(v, 9) for v in h.position)) for h in lay.hidden]
             + [tuple(round(v, 9) for v in lay.sphere_center), lay.sphere_radius, tuple(lay.start_center)])
    return hashlib.sha1(s.encode()).hexdigest()


# pieces, hidden set C, B and the start of layout 0 of each size: the base room (the shipped models'
# room) and the rooms of Table tests
LAYOUT_0 = {
    "5x5x3": "7b07c818fda4f2c3b2133a76b2cfc5333de80836",
    "8x8x3": "68abebc2b5a01b418005da91566301f830683b39",
    "10x10x3": "a3e387b823ccec974409faa6d2ac20bbf6efa3b2",
}


def test_layout_0_of_every_size_is_unchanged():
    for room, want in LAYOUT_0.items():
        assert _digest(make_layout(room, 0)) == want, room
    base = make_layout("5x5x3", 0)
    assert [(p.furniture.kind, p.x, p.y) for p in base.pieces][:3] == [("desk", 2.13, 0.6), ("chair", 1.5, 0.6), ("sofa", 1.0, -0.95)]
    assert [h.name for h in base.hidden][-1] == "on the bottom shelf of the bookcase"


@pytest.mark.parametrize("room", ROOMS)
def test_layout_0_hiding_places_are_reachable(room):
    assert all(reachable_spots(make_layout(room, 0)))


def _check_promises(lay):
    kinds = Counter(p.furniture.kind for p in lay.pieces)
    assert set(kinds) == set(FURNITURE), (lay.name, kinds)
    w, l, h = lay.size
    for b in lay.furniture_boxes():  # inside the room
        c, s = abs(math.cos(b.yaw)), abs(math.sin(b.yaw))
        assert abs(b.center[0]) + b.half[0] * c + b.half[1] * s <= w / 2 + 1e-9, lay.name
        assert abs(b.center[1]) + b.half[0] * s + b.half[1] * c <= l / 2 + 1e-9, lay.name
    for i, p in enumerate(lay.pieces):  # no two pieces overlap
        others = [b for j, q in enumerate(lay.pieces) if j != i for b in q.world_boxes()]
        oc, oh, oy = boxes_to_arrays(others)
        for b in p.world_boxes():
            assert not box_overlaps(b.center, b.half, b.yaw, oc, oh, oy).any(), (lay.name, p.furniture.kind, b.label)
    assert lay.hidden and [s.number for s in lay.hidden] == list(range(1, len(lay.hidden) + 1))
    arrays = boxes_to_arrays(lay.static_boxes())
    assert all(spot_fits(arrays, s.position) for s in lay.hidden), lay.name
    assert all(reachable_spots(lay)), lay.name
    lay.spot_pieces()  # every spot belongs to a piece
    # the start area and B are free
    fc, fh, fy = boxes_to_arrays(lay.furniture_boxes())
    assert box_distances(np.array([lay.sphere_center]), fc, fh, fy).min() > lay.sphere_radius
    for p in lay.start_positions(4):
        assert not box_overlaps(p, (0.3, 0.3, 0.3), 0.0, fc, fh, fy).any()


@pytest.mark.slow
@pytest.mark.parametrize("room", ROOMS)
def test_procedural_layouts_keep_their_promises_first_seeds(room):
    for seed in (1, 2):
        _check_promises(make_layout(room, seed))


@pytest.mark.slow
@pytest.mark.parametrize("room", ROOMS)
def test_procedural_layouts_keep_their_promises_seeds_1_to_30(room):
    for seed in range(1, 31):
        _check_promises(make_layout(room, seed))


@pytest.mark.slow
def test_procedural_layouts_are_seeded_and_small_rooms_get_every_piece():
    a, b, c = make_layout("5x5x3", 7), make_layout("5x5x3", 7), make_layout("5x5x3", 8)
    assert _digest(a) == _digest(b) != _digest(c)
    assert len(a.pieces) == 8 and len(make_layout("8x8x3", 1).pieces) > 8


def test_a_spot_with_no_way_in_is_not_reachable():
    lay = make_layout("5x5x3", 0)
    # a couch with its back to the far wall: nothing fits behind it
    f = sofa()
    pinned = Placed(f, 2.5 - 0.43, 0.0, math.pi)
    lay.pieces = [pinned]
    lay._boxes = None
    (name, xyz), = pinned.world_spots()
    assert reachable_spots(lay, [(name, xyz)]) == [False]
    # the same couch in the open: its spot is reachable
    free = Placed(f, 1.0, 0.0, math.pi)
    lay.pieces = [free]
    lay._boxes = None
    assert reachable_spots(lay, free.world_spots()) == [True]


@pytest.mark.slow
def test_eval_and_render_by_layout(tmp_path, capsys):
    from acemsl.cli import main

    model = MODELS / "acemsl-stage1-1drone.onnx"
    assert main(["eval", str(model), "--tdl", "0.5", "--episodes", "2", "--envs", "2", "--t-max", "5",
                 "--layout-seed", "0", "3", "--out", str(tmp_path / "eval"), "--quiet"]) == 0
    cells = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert [c["layout_seed"] for c in cells] == [0, 3] and all(c["episodes"] == 2 for c in cells)
    md = (tmp_path / "eval" / "tables.md").read_text()
    assert "room 5x5x3 layout 0, by TDL" in md and "room 5x5x3 layout 3, by TDL" in md
    assert main(["render", "--layout-seed", "3", "--size", "16", "--out", str(tmp_path / "img")]) == 0
    assert (tmp_path / "img" / "room_5x5x3_layout3_top.png").exists()
    with pytest.raises(SystemExit):
        main(["eval", str(model), "--layout-seed", "-1"])


def test_default_tables_do_not_name_layouts():
    from acemsl.evaluate import CellResult, markdown_tables

    cell = dict(tdl=0.3, drones=1, room="5x5x3", episodes=1, successes=1, sr=100.0, sr_low=20.0, sr_high=100.0,
                ttr_steps_mean=10.0, ttr_steps_std=0.0, ttr_seconds_mean=1.0, ttr_seconds_std=0.0,
                crashes_per_episode=0.0, mode="stochastic")
    assert "layout" not in markdown_tables([CellResult(**cell)])
    assert "room 5x5x3 layout 4" in markdown_tables([CellResult(**cell, layout_seed=4)])
