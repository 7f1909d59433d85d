"""The generalisation table: models and the scripted teacher in the base room and on held-out layouts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from acemsl.generalisation import FIRST_HELD_OUT, HELD_OUT, generalisation, markdown_generalisation, write_generalisation

MODEL = Path(__file__).resolve().parents[1] / "acemsl" / "models" / "acemsl-stage1-1drone.onnx"


def test_held_out_seeds_are_outside_every_training_pool():
    import re

    assert min(HELD_OUT) >= FIRST_HELD_OUT and len(HELD_OUT) >= 10
    root = Path(__file__).resolve().parents[1] / "configs"
    pools = [(path, m) for path in root.rglob("*.yaml")
             for m in re.findall(r"layout_pool\W+(\d+)\W+(\d+)", path.read_text())]
    for path, (first, last) in pools:
        assert int(first) <= int(last) < FIRST_HELD_OUT, path


@pytest.mark.slow
def test_rows_pool_their_layouts_and_the_teacher_searches(tmp_path):
    rows = generalisation([MODEL], [1], rooms=("5x5x3",), tdls=(1.0,), held_out=(1001, 1002), episodes=2,
                          base_episodes=2, teacher_drones=1, n_envs=2, t_max=300)
    assert [(r["name"], r["layouts"]) for r in rows] == [
        ("acemsl-stage1-1drone", "base"), ("acemsl-stage1-1drone", "held-out"),
        ("search-teacher", "base"), ("search-teacher", "held-out")]
    for r in rows:
        assert [c["layout_seed"] for c in r["cells"]] == r["layout_seeds"]
        assert r["episodes"] == sum(c["episodes"] for c in r["cells"]) == 2 * len(r["layout_seeds"])
        assert r["successes"] == sum(c["successes"] for c in r["cells"])
        assert r["hidden_episodes"] == r["episodes"]  # eps 1: every target hidden
        assert r["sr_ci"][0] <= r["sr"] <= r["sr_ci"][1]
    teacher = [r for r in rows if r["name"] == "search-teacher"]
    assert all(r["sr"] >= 50.0 for r in teacher)  # the map-aware search finds hidden targets in any room
    paths = write_generalisation(rows, tmp_path, "acemsl generalisation test")
    assert json.loads(paths["json"].read_text())[0]["layouts"] == "base"
    md = markdown_generalisation(rows)
    assert "1001, 1002" in md and md.count("| search-teacher |") == 2


def test_training_seeds_are_refused_as_held_out():
    with pytest.raises(ValueError, match="held-out layout seeds start at"):
        generalisation([MODEL], [1], held_out=(3,), episodes=1, base_episodes=1)


def test_results_page_pools_the_held_out_layouts_of_an_arm():
    from acemsl.results import _generalisation_rows

    def cell(layout, successes, hidden_sr):
        return {"room": "5x5x3", "tdl": 0.3, "drones": 2, "layout_seed": layout, "episodes": 10, "successes": successes,
                "plain_view": {"episodes": 5, "sr": 100.0}, "hidden": {"episodes": 5, "sr": hidden_sr}}

    arm = {"name": "rooms-s0", "tables": {"generalisation": [cell(0, 9, 80.0), cell(1001, 5, 0.0), cell(1002, 7, 40.0)]}}
    base, held = _generalisation_rows([arm])[2:]
    assert "| base | 90.0 [60, 98] (10) |" in base and "| 80.0 [38, 96] (5) |" in base
    assert "| held-out | 60.0 [39, 78] (20) |" in held and "| 20.0 [6, 51] (10) |" in held
    assert _generalisation_rows([{"name": "x", "tables": {}}]) == []


def test_nothing_to_evaluate_is_one_clear_line(capsys):
    from acemsl.cli import main

    assert main(["generalisation", "--room", "5x5x3"]) == 2
    err = capsys.readouterr().err
    assert "nothing to evaluate; give a model or --teacher-drones N" in err and "Traceback" not in err



@pytest.mark.slow
def test_a_stopped_table_goes_on_from_its_finished_cells(tmp_path):
    """Generalisation and robustness cells kept in a CellCache are reused (a mark no evaluation makes
    survives) only for the same model file and settings; the command removes the file when done."""
    from acemsl.cli import main
    from acemsl.evaluate import CellCache
    from acemsl.robustness import robustness

    path = tmp_path / "generalisation.partial.json"
    kw = dict(rooms=("5x5x3",), tdls=(0.3,), held_out=(1001,), episodes=1, base_episodes=1, n_envs=1, t_max=20)
    rows = generalisation([MODEL], [1], cache=CellCache(path), **kw)
    kept = json.loads(path.read_text())
    assert len(kept) == 2  # the base cell and the held-out layout's
    marked = {k: {**v, "crashes_per_episode": 99.0} for k, v in kept.items()}
    path.write_text(json.dumps(marked))
    again = generalisation([MODEL], [1], cache=CellCache(path), **kw)
    assert [c["crashes_per_episode"] for r in again for c in r["cells"]] == [99.0, 99.0]
    assert [r["successes"] for r in again] == [r["successes"] for r in rows]
    other = generalisation([MODEL], [1], cache=CellCache(path), **{**kw, "t_max": 21})  # other settings: run again
    assert all(c["crashes_per_episode"] != 99.0 for r in other for c in r["cells"])
    # robustness's cells keep their targets' digest: same_targets holds for reused cells
    rpath = tmp_path / "rob.json"
    first = robustness([MODEL], [1], sets=("none", "colour"), episodes=1, n_envs=1, t_max=20, cache=CellCache(rpath))
    kept = json.loads(rpath.read_text())
    assert len(kept) == 2 and all(v["targets"] and len(v["outcomes"]) == 1 for v in kept.values())
    rpath.write_text(json.dumps({k: {**v, "crashes_per_episode": 99.0} for k, v in kept.items()}))
    second = robustness([MODEL], [1], sets=("none", "colour"), episodes=1, n_envs=1, t_max=20, cache=CellCache(rpath))
    assert [r["cell"]["crashes_per_episode"] for r in second] == [99.0, 99.0]
    assert [r["targets"] for r in second] == [r["targets"] for r in first] and all(r["same_targets"] for r in second)
    assert first[0]["targets"] == first[1]["targets"]  # every set meets the same targets
    # the command keeps OUT/generalisation.partial.json while it runs and removes it once the table is written
    out = tmp_path / "gen"
    assert main(["generalisation", str(MODEL), "--room", "5x5x3", "--tdl", "0.3", "--held-out", "1001", "--episodes", "1",
                 "--base-episodes", "1", "--envs", "1", "--t-max", "20", "--out", str(out)]) == 0
    assert (out / "generalisation.md").is_file() and not (out / "generalisation.partial.json").exists()
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert CellCache(bad).discarded and len(CellCache(bad)) == 0


def test_a_cell_key_names_the_model_file_as_it_is(tmp_path):
    import os
    import shutil

    from acemsl.evaluate import CellCache

    model = tmp_path / "m.onnx"
    shutil.copy(MODEL, model)
    key = CellCache.key(model, tdl=0.3, room="5x5x3")
    assert CellCache.key(model, room="5x5x3", tdl=0.3) == key  # the order of the settings does not matter
    st = model.stat()
    os.utime(model, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))  # the file rewritten: another model
    assert CellCache.key(model, tdl=0.3, room="5x5x3") != key
    assert CellCache.key("teacher", tdl=0.3) == CellCache.key("teacher", tdl=0.3) != CellCache.key("teacher", tdl=0.7)
