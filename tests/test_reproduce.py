"""acemsl reproduce: an experiment grid trains each arm once, shares stages, resumes, evaluates."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from acemsl.config import ConfigError
from acemsl.reproduce import arm_status, load_experiment, plan, run

GRID = """
name: tiny
defaults: {preset: smoke, overrides: [env.t_max=20, ppo.buffer_size=128]}
evaluation: {episodes: 2, tdls: [0.3], tests_tdl: 0.3, tests_drones: [1, 2], tests_rooms: [5x5x3], n_envs: 2}
arms:
  - {name: a, method: acemsl, seed: 0, budget: {stage1: 128, stage2: 128}, tests: true}
  - {name: c, method: cm3, seed: 0, share: {stage1: a}, budget: {stage2: 128}}
"""


@pytest.mark.slow
def test_grid_trains_each_arm_once_and_evaluates(tmp_path):
    (tmp_path / "grid.yaml").write_text(GRID)
    exp = load_experiment(tmp_path / "grid.yaml")
    root = tmp_path / "runs"
    assert "c: cm3, seed 0, preset smoke: waiting" in plan(exp, root)
    assert plan(exp, root).endswith("\nleft to train: 384 agent steps")  # a's two stages and c's stage 2
    assert run(exp, root, log=lambda m: None) == 0
    assert plan(exp, root).endswith("\nleft to train: 0 agent steps")
    st = {a.name: arm_status(exp, a, root) for a in exp.arms}
    assert st["a"]["state"] == "done" and st["c"]["state"] == "done"
    assert st["a"]["stages"]["stage1"]["steps"] >= 128 and st["a"]["stages"]["stage2"]["done"]
    assert st["c"]["stages"]["stage1"]["shared_with"] == "a"
    assert not (root / "c" / "stage1").exists()  # the shared stage is not trained again
    assert st["a"]["evaluated"] == ["performance", "tests"] and st["c"]["evaluated"] == ["performance"]
    perf = json.loads((root / "a" / "eval" / "performance.json").read_text())
    assert [c["drones"] for c in perf["cells"]] == [2] and perf["cells"][0]["episodes"] == 2
    tests = json.loads((root / "a" / "eval" / "tests.json").read_text())
    assert sorted(c["drones"] for c in tests["cells"]) == [1, 2]
    from acemsl.results import write_results

    data = write_results(exp, root, tmp_path / "docs" / "results.md", tmp_path / "docs" / "results" / "results.json", "grid.yaml")
    saved = json.loads((tmp_path / "docs" / "results" / "results.json").read_text())
    assert saved == json.loads(json.dumps(data))
    arm_a = next(a for a in saved["arms"] if a["name"] == "a")
    assert arm_a["state"] == "done" and arm_a["steps"]["stage2"] >= 128 and arm_a["wall_s"] > 0
    cell = arm_a["tables"]["performance"][0]
    assert set(cell) >= {"tdl", "drones", "room", "episodes", "successes", "sr", "sr_ci", "ttr_decisions",
                         "ttr_paper_steps", "plain_view", "hidden"}
    assert cell["plain_view"]["episodes"] + cell["hidden"]["episodes"] == cell["episodes"] == 2
    if cell["ttr_decisions"] is not None:
        assert cell["ttr_paper_steps"] == pytest.approx(5 * cell["ttr_decisions"])
    md = (tmp_path / "docs" / "results.md").read_text()
    assert "| ACEMSL beats CM3 (AEC in stage 2 over a fixed TDL) |" in md
    # both arms met the same targets (paired evaluation), so the claim is decided on paired episodes
    assert len(cell["outcomes"]) == 2 and cell["targets"]
    claim = next(r for r in md.splitlines() if r.startswith("| ACEMSL beats CM3"))
    assert "2 paired (seeds 0): ACEMSL alone" in claim, claim
    assert "79.3 / 107" in md  # the paper's figure beside ours
    # where each stage's curriculum went, with the stage's own curriculum named (CM3's stage 2 is fixed)
    assert "## Where the curriculum went" in md and "| a | stage1 | aec from 0.1 | " in md
    assert "| c | stage2 | fixed 0.3 | " in md and "| c | stage1 |" not in md  # a shared stage is its owner's row
    # the paper's learning curves, ACEMSL's stage 1 and both arms' stage 2 (grouped by arm name less its seed)
    assert "![stage1-train](results/curves-stage1-train.png)" in md and "1 run(s): a)" in md
    assert "![multi-train](results/curves-multi-train.png)" in md and "2 run(s): a, c)" in md
    assert (tmp_path / "docs" / "results" / "curves-multi-train.png").stat().st_size > 10_000
    stamps = {p: p.stat().st_mtime_ns for p in root.rglob("final.pt")}
    messages = []
    run(exp, root, log=messages.append)  # again: nothing is trained or evaluated twice
    assert {p: p.stat().st_mtime_ns for p in root.rglob("final.pt")} == stamps
    assert not any("training" in m or "evaluating" in m for m in messages)
    # a table stopped after its first cell goes on from the second: the kept cell is not run again
    from acemsl.evaluate import CellCache, evaluate_grid

    model = root / "a" / "stage2" / "final.pt"
    partial = root / "a" / "eval" / "tests.partial.json"
    timeless = lambda cells: [{k: v for k, v in c.items() if k != "wall_s"} for c in cells]  # noqa: E731
    for episodes, reused in ((2, True), (3, False)):
        (root / "a" / "eval" / "tests.json").unlink()
        partial.unlink(missing_ok=True)
        first = evaluate_grid(model, tdls=(0.3,), drones=(1,), rooms=("5x5x3",), episodes=episodes, seed=0, n_envs=2,
                              quiet=True, cache=CellCache(partial), paired=True)[0]  # the first cell, then a stop
        kept = CellCache(partial)
        key = next(iter(kept.data))
        kept.put(key, {**kept.data[key], "crashes_per_episode": 99.0})  # a mark no evaluation makes
        assert arm_status(exp, exp.arms[0], root)["evaluated"] == ["performance"]
        messages = []
        run(exp, root, log=messages.append)
        assert any("1 of 2 cells kept from before a stop" in m for m in messages) == reused, messages
        again = json.loads((root / "a" / "eval" / "tests.json").read_text())
        assert not partial.exists()
        if reused:
            assert again["cells"][0]["crashes_per_episode"] == 99.0
            assert timeless(again["cells"][1:]) == timeless(tests["cells"][1:])
            assert again["wall_s"] == pytest.approx(first.wall_s + again["cells"][1]["wall_s"])
        else:
            assert timeless(again["cells"]) == timeless(tests["cells"])
    # a machine that lost its run directories: the committed results.json keeps the finished arms
    import shutil

    from acemsl.results import recorded_arms

    js = tmp_path / "docs" / "results" / "results.json"
    write_results(exp, root, tmp_path / "docs" / "results.md", js, "grid.yaml")
    before = json.loads(js.read_text())
    assert [len(a["curves"]["stage2"]["steps"]) for a in before["arms"]] == [1, 1]  # one update per 128-step stage
    shutil.rmtree(root)
    assert "a: acemsl, seed 0, preset smoke: new" in plan(exp, root)  # without the record: nothing is done
    rec = recorded_arms(js)
    assert sorted(rec) == ["a", "c"]
    assert "a: acemsl, seed 0, preset smoke: done, recorded (evaluated performance, tests" in plan(exp, root, rec)
    messages = []
    assert run(exp, root, log=messages.append, recorded=rec) == 0
    assert sum("not trained again" in m for m in messages) == 2 and not (root / "a").exists() and not (root / "c").exists()
    kept = write_results(exp, root, tmp_path / "docs" / "results.md", js, "grid.yaml", rec)
    assert [{**a, "recorded": True} for a in before["arms"]] == json.loads(json.dumps(kept["arms"]))
    md = (tmp_path / "docs" / "results.md").read_text()
    assert "Recorded arms (" in md and "2 run(s): a, c)" in md and "| a | done, recorded |" in md
    # a record of another definition (seed, overrides, evaluation) is not this arm
    for change in ({"seed": 1}, {"overrides": ["env.t_max=21"]}, {"evaluation": {**rec["a"]["definition"]["evaluation"], "episodes": 3}}):
        other = {"a": {**rec["a"], "definition": {**rec["a"]["definition"], **change}}}
        assert "a: acemsl, seed 0, preset smoke: new" in plan(exp, root, other), change
    # an arm that shares a stage of a recorded arm has it trained again
    messages = []
    assert run(exp, root, log=messages.append, recorded={"a": rec["a"]}) == 0
    assert any("training a's stage1 again" in m for m in messages), messages
    assert (root / "a" / "stage1" / "final.pt").is_file() and not (root / "a" / "stage2").exists()
    assert arm_status(exp, exp.arms[1], root)["state"] == "done" and (root / "c" / "eval" / "performance.json").is_file()
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    with pytest.raises(ConfigError, match=r"bad\.json: not a results\.json of acemsl reproduce"):
        recorded_arms(bad)
    # a run lost before it finished, further than the one here (a's stage1 only, 128 steps): its record stands
    lost = {**before, "arms": [{**before["arms"][0], "state": "training", "steps": {"stage1": 10_000, "stage2": 5_000},
                                "tables": {}}]}
    js.write_text(json.dumps(lost))
    rec = recorded_arms(js)
    assert arm_status(exp, exp.arms[0], root, rec)["state"] == "training"  # still trained here, not done
    assert "a: acemsl, seed 0, preset smoke: training (recorded training at 15,000 agent steps; that run is not here)" \
        in plan(exp, root, rec)
    kept = write_results(exp, root, tmp_path / "docs" / "results.md", js, "grid.yaml", rec)["arms"][0]
    assert kept["recorded"] and kept["steps"] == {"stage1": 10_000, "stage2": 5_000}
    assert kept["steps_here"] == {"stage1": 128, "stage2": 0} and kept["curves"] == before["arms"][0]["curves"]
    md = (tmp_path / "docs" / "results.md").read_text()
    assert "Recorded runs lost before they finished" in md and "a recorded at 15,000 agent steps, 128 so far here" in md
    assert "| a | training, recorded, 128 steps so far here |" in md
    # the run here once further than the record: the run here is the entry
    js.write_text(json.dumps({**lost, "arms": [{**lost["arms"][0], "steps": {"stage1": 100, "stage2": 0}}]}))
    kept = write_results(exp, root, tmp_path / "docs" / "results.md", js, "grid.yaml", recorded_arms(js))["arms"][0]
    assert not kept.get("recorded") and kept["steps"] == {"stage1": 128, "stage2": 0}


@pytest.mark.slow
def test_an_interrupted_arm_resumes_from_its_checkpoint(tmp_path):
    (tmp_path / "grid.yaml").write_text(GRID.replace("stage1: 128, stage2: 128", "stage1: 384, stage2: 128"))
    exp = load_experiment(tmp_path / "grid.yaml")
    root = tmp_path / "runs"
    from acemsl.reproduce import arm_config
    from acemsl.train import train

    train(arm_config(exp, exp.arms[0], root), root / "a", until=128, quiet=True)  # stopped part-way
    st = arm_status(exp, exp.arms[0], root)
    assert st["state"] == "training" and 128 <= st["stages"]["stage1"]["steps"] < 384
    done, wall = st["stages"]["stage1"]["steps"], st["stages"]["stage1"]["wall_s"]
    left = 384 - done + 128 + 128  # the rest of a's stage 1, its stage 2 and c's stage 2
    assert plan(exp, root).endswith(f"left to train: {left:,} agent steps, about {left / (done / wall) / 3600:.1f} h at the "
                                    f"{done / wall:.0f} agent-steps/s of the stages trained so far")
    messages = []
    run(exp, root, evaluate=False, only=["a"], log=messages.append)
    assert any("stage1 128/384" in m or "stage1 2" in m for m in messages), messages
    assert arm_status(exp, exp.arms[0], root)["state"] == "done"
    assert "resumed from" in (root / "a" / "stage1" / "events.log").read_text()


def test_bad_experiment_files_name_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\narms:\n  - {name: a, method: nope}\n")
    with pytest.raises(ConfigError, match=r"arms\[0\] \(a\)\.method: unknown 'nope'"):
        load_experiment(bad)
    bad.write_text("name: x\narms:\n  - {name: c, method: cm3, share: {stage1: later}}\n  - {name: later, method: acemsl}\n")
    with pytest.raises(ConfigError, match=r"share\.stage1: 'later' is not an earlier arm"):
        load_experiment(bad)
    bad.write_text("name: x\narms:\n  - {name: a, method: acemsl, budgets: {}}\n")
    with pytest.raises(ConfigError, match="budgets"):
        load_experiment(bad)


def test_an_arm_that_does_not_resolve_is_an_error_naming_it_not_a_wait(tmp_path):
    (tmp_path / "grid.yaml").write_text(GRID.replace("  - {name: c, method: cm3, seed: 0, share: {stage1: a}, budget: {stage2: 128}}",
                                                     "  - {name: c, method: cm3, seed: 0, share: {stage1: a}, budget: {stage2: 128},"
                                                     " overrides: [ppo.batch_size=4096]}"))
    exp = load_experiment(tmp_path / "grid.yaml")
    root = tmp_path / "runs"
    assert arm_status(exp, exp.arms[0], root)["state"] == "new"
    for call in (lambda: plan(exp, root), lambda: run(exp, root, log=lambda m: None)):
        with pytest.raises(ConfigError, match=r"(?s)arm c of tiny: .*batch_size \(4096\) must be <= buffer_size \(128\)"):
            call()
    assert not (root / "a").exists()  # nothing trained before the error
    # a good arm that shares an unfinished stage waits, with the budgets of its own stages
    (tmp_path / "good.yaml").write_text(GRID)
    good = load_experiment(tmp_path / "good.yaml")
    st = arm_status(good, good.arms[1], root)
    assert st["state"] == "waiting" and st["stages"]["stage2"]["budget"] == 128
    # its stage overrides index the stages it trains, whether it waits or not
    (tmp_path / "idx.yaml").write_text(GRID.replace("budget: {stage2: 128}}", "overrides: [stages.1.max_steps=5]}"))
    with pytest.raises(ConfigError, match=r"arm c of tiny: .*stages\.1\.max_steps"):
        plan(load_experiment(tmp_path / "idx.yaml"), root)
    assert st["stages"]["stage1"] == {"shared_with": "a", "steps": 0, "wall_s": 0.0, "done": False, "budget": None}


def test_the_papers_grid_loads():
    exp = load_experiment("configs/experiments/paper.yaml")
    names = [a.name for a in exp.arms]
    assert names[:8] == ["acemsl-s0", "ppo-aec-s0", "ppo-no-aec-s0", "ppo-aec-sw-s0", "cm3-s0", "direct-s0",
                         "td-a3c-s0", "sac-aec-s0"]
    assert exp.evaluation.episodes == 500 and names[-1] == "ppo-aec-e2e-s0"
    # the control has a row of its own; every other arm is its method's
    assert {a.name: a.group for a in exp.arms if a.group} == {"ppo-aec-e2e-s0": "ppo-aec-e2e"}
    from acemsl.reproduce import eval_seed

    assert [eval_seed(exp.evaluation, exp.arm(n)) for n in ("ppo-aec-s0", "cm3-s0", "ppo-aec-s2")] == [0, 0, 2000]
    from acemsl.reproduce import arm_config

    sac = arm_config(exp, exp.arm("sac-aec-s0"), Path("/nonexistent"))  # on the fast path, as every PPO arm
    assert sac.net.encoder.freeze and sac.net.encoder.init == "acemsl/models/encoder64.pt" and sac.stages[0].algo == "sac"


def test_sr_difference_is_newcombes_interval():
    from acemsl.results import sr_difference

    # Newcombe (1998), Stat. Med. 17:873, method 10, example (a): 56/70 - 48/80 = 0.2000, 95 % CI 0.0524 to 0.3339
    d, lo, hi = sr_difference(56, 70, 48, 80)
    assert d == pytest.approx(0.2, abs=1e-12)
    assert (lo, hi) == (pytest.approx(0.0524, abs=1e-4), pytest.approx(0.3339, abs=1e-4))


def test_results_json_keeps_curves_thinned_to_their_first_and_last_rows(tmp_path):
    from acemsl.results import CURVE_KEYS, CURVE_POINTS, _curve_record

    stage = tmp_path / "stage1"
    stage.mkdir()
    rows = ["stage,steps,reward,episode_length,tdl_mean,tdl_std,cum_sr_mean,cum_sr_std,extra"]
    for i in range(1000):
        reward = "nan" if i == 1 else ("inf" if i == 999 else str(i / 10))
        rows.append(f"stage1,{(i + 1) * 100},{reward},20,0.1,0.0,0.5,0.1,7")
    (stage / "metrics.csv").write_text("\n".join(rows) + "\n")
    rec = _curve_record(stage)
    assert set(rec) == set(CURVE_KEYS) and all(len(v) == CURVE_POINTS for v in rec.values())
    assert rec["steps"][0] == 100 and rec["steps"][-1] == 100_000  # the first and the last row kept
    assert rec["steps"] == sorted(rec["steps"]) and len(set(rec["steps"])) == CURVE_POINTS
    assert rec["reward"][-1] is None and None not in rec["reward"][:-1]  # infinity as null (row 1 is not kept)
    assert _curve_record(tmp_path / "nothing") is None
    (stage / "metrics.csv").write_text(rows[0] + "\nstage1,100,nan,20,0.1,0.0,0.5,0.1,7\n")
    # a column the file lacks (episodes) is null
    assert _curve_record(stage) == {"steps": [100], "episodes": [None], "reward": [None], "episode_length": [20],
                                    "tdl_mean": [0.1], "tdl_std": [0.0], "cum_sr_mean": [0.5], "cum_sr_std": [0.1]}


def test_a_curriculum_has_settled_from_the_first_step_it_stays_near_its_last_fifth():
    from acemsl.results import settled

    steps = [10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 110]
    tdl = [0.1, 0.2, 0.5, 0.3, 0.44, 0.46, 0.5, None, 0.48, 0.52, 0.48]  # a row without a value is left out
    got = settled(steps, tdl)
    assert got["mean"] == pytest.approx(0.50) and (got["min"], got["max"]) == (0.48, 0.52) and got["start"] == 0.1
    # 0.5 at step 30 was near the end's 0.50 but left it (0.3); 0.44 is 0.06 from it, 0.46 stays within 0.05
    assert got["since"] == 60
    assert settled(steps, [None] * 11) is None
    # an oscillating TDL whose last row is far from the last fifth's mean has not settled
    assert settled(list(range(10)), [0.3, 0.9] * 5)["since"] is None  # last fifth 0.3, 0.9: mean 0.6


def test_a_paired_sr_difference_is_newcombes_and_narrower_where_outcomes_agree():
    from acemsl.results import paired_counts, sr_difference, sr_difference_paired

    assert paired_counts("VVHhvH", "VvHHvh") == (2, 2, 1, 1)
    with pytest.raises(ValueError, match="6 episodes against 2"):
        paired_counts("VVHhvH", "Vv")
    # uncorrelated outcomes (both x neither = A only x B only): the interval of two independent rates
    assert sr_difference_paired(10, 10, 10, 10) == pytest.approx(sr_difference(20, 40, 20, 40))
    # the same 400 episodes, most of them reached by both: paired, the 20 against 4 discordant episodes decide
    d, lo, hi = sr_difference_paired(300, 20, 4, 76)
    d0, lo0, hi0 = sr_difference(320, 400, 304, 400)
    assert d == pytest.approx(0.04) == pytest.approx(d0) and lo0 < 0 < lo < d < hi < hi0
    # the method on the example tables of Fagerland, Lydersen and Laake's paired 2x2 chapter (Bentur et al. 2009, Cavo
    # et al. 2012), computed by hand through the formula of Altman et al.'s "Statistics with confidence"
    assert sr_difference_paired(1, 1, 7, 12) == pytest.approx((-0.2857, -0.5069, -0.0256), abs=2e-4)
    assert sr_difference_paired(59, 6, 16, 80) == pytest.approx((-0.0621, -0.1186, -0.0046), abs=2e-4)
    # two policies that reach exactly the same episodes differ by 0, within a point
    d, lo, hi = sr_difference_paired(300, 0, 0, 200)
    assert d == 0 and -0.01 < lo <= 0 <= hi < 0.01


def test_claims_are_decided_on_paired_episodes_where_the_arms_have_them():
    from acemsl.results import _performance_rows, _verdicts

    def arm(method, outcomes, targets="t0", seed=0, name=None, paired=True, group=None):
        cell = {"tdl": 0.3, "successes": sum(ch.isupper() for ch in outcomes), "episodes": len(outcomes),
                "outcomes": outcomes if paired else None, "targets": targets if paired else None, "sr": 0.0,
                "ttr_paper_steps": None, "hidden": {"sr": None}}
        return {"name": name or f"{method}-s{seed}", "method": method, "seed": seed, "state": "done", "group": group,
                "tables": {"performance": [cell]}}

    def claim(arms, text="PPO w/o AEC)"):
        return next(r for r in _verdicts(arms, [0.3]) if text in r)

    a = "V" * 300 + "V" * 20 + "v" * 4 + "v" * 76
    b = "V" * 300 + "v" * 20 + "V" * 4 + "v" * 76
    row = claim([arm("ppo-aec", a), arm("ppo-no-aec", b)])
    assert "| holds |" in row and "400 paired (seeds 0): PPO-AEC alone 20, PPO w/o AEC alone 4" in row
    # other targets (another evaluation seed), or a record without outcomes: not paired, and the pooled
    # counts cannot tell
    for other in (arm("ppo-no-aec", b, "t1"), arm("ppo-no-aec", b, paired=False)):
        row = claim([arm("ppo-aec", a), other])
        assert "cannot tell" in row and "400 vs 400, not paired" in row
    # seeds pair with their own seed only, and the row names them
    row = claim([arm("ppo-aec", a), arm("ppo-no-aec", b), arm("ppo-aec", a, seed=1), arm("ppo-no-aec", b, seed=2)])
    assert "400 paired (seeds 0)" in row
    # the end-to-end control is a group of its own: its own row, and the control's claim, not PPO-AEC's pool
    arms = [arm("ppo-aec", a), arm("ppo-aec", b, name="ppo-aec-e2e-s0", group="ppo-aec-e2e")]
    rows = _performance_rows(arms, [0.3])
    assert any(r.startswith("| PPO-AEC | 0 | 80.0 ") for r in rows), rows
    assert any(r.startswith("| PPO-AEC end to end (control) | 0 | 76.0 ") for r in rows), rows
    row = claim(arms, "the control")
    assert "does not hold (PPO-AEC is better here)" in row and "PPO-AEC end to end (control) alone 4, PPO-AEC alone 20" in row


def test_an_aec_sw_window_is_full_once_every_environment_has_run_its_length():
    from acemsl.results import _curriculum_cell, window_full

    steps, episodes = [100, 200, 300, 400], [10, 35, 41, None]  # 4 environments, a window of 10 episodes each
    assert window_full(steps, episodes, 10, 4) == (300.0, 41 / 4)
    assert window_full(steps, episodes, 10, 1) == (100.0, 41.0)  # one shared window
    assert window_full(steps, episodes, 20, 4) == (None, 41 / 4)
    cur = {"label": "aec-sw (window 20) from 0.1", "kind": "aec-sw", "window": 20, "windows": 4}
    assert _curriculum_cell(cur, {"steps": steps, "episodes": episodes}) == \
        "aec-sw (window 20) from 0.1; its window never full (10 of 20 episodes per window at the end)"
    assert _curriculum_cell({**cur, "window": 10, "label": "aec-sw (window 10) from 0.1"}, {"steps": [1e6, 2e6], "episodes": [20, 40]}) == \
        "aec-sw (window 10) from 0.1; its window full from 2.00 M steps"
    assert _curriculum_cell({"label": "aec from 0.1", "kind": "aec"}, {"steps": steps, "episodes": episodes}) == "aec from 0.1"


@pytest.mark.slow
def test_a_rehearsal_runs_every_arm_small_in_its_own_directory(tmp_path, capsys):
    from acemsl.cli import main
    from acemsl.reproduce import REHEARSAL_OVERRIDES, rehearsal

    (tmp_path / "grid.yaml").write_text(GRID)
    exp = load_experiment(tmp_path / "grid.yaml")
    small = rehearsal(exp, steps=64)
    assert [a.budget for a in small.arms] == [{"stage1": 64, "stage2": 64}, {"stage2": 64}]  # c's stage 1 is a's
    assert all(a.overrides[-len(REHEARSAL_OVERRIDES):] == list(REHEARSAL_OVERRIDES) for a in small.arms)
    assert small.evaluation.episodes == 2 and exp.evaluation.episodes == 2 and small.arms[0].tests
    out = tmp_path / "rehearsal"
    page = Path(exp.results_dir) / "results.md"  # the experiment's own page (docs/results.md, relative to here)
    before = page.stat().st_mtime_ns if page.exists() else None
    assert main(["reproduce", str(tmp_path / "grid.yaml"), "--rehearse", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "rehearsal passed" in printed and "left to train: 0 agent steps" in printed
    assert (out / "runs" / "a" / "stage2" / "final.pt").is_file() and (out / "runs" / "c" / "eval" / "performance.json").is_file()
    # nothing outside its directory: neither runs/tiny nor the experiment's results page
    assert (out / "results.md").is_file() and not Path("runs/tiny").exists()
    assert (page.stat().st_mtime_ns if page.exists() else None) == before
    cfg = json.loads((out / "runs" / "a" / "eval" / "tests.json").read_text())
    assert [c["episodes"] for c in cfg["cells"]] == [2, 2]


def test_only_a_grid_that_asks_shows_the_shipped_models_tables_linked_from_its_own_page(tmp_path, monkeypatch):
    import re

    from acemsl.results import STANDALONE, write_results

    repo = Path(__file__).parent.parent
    monkeypatch.chdir(repo)  # STANDALONE's paths are the repository's
    (tmp_path / "grid.yaml").write_text(GRID)
    title, rel = STANDALONE[0]
    out = tmp_path / "pages" / "grid"
    for shipped in (False, True):
        exp = load_experiment(tmp_path / "grid.yaml").model_copy(update={"shipped_tables": shipped})
        write_results(exp, tmp_path / "runs", out / "results.md", out / "results" / "results.json", "grid.yaml")
        md = (out / "results.md").read_text()
        assert (f"## {title}" in md) == shipped
        if shipped:
            link = re.search(rf"From \[{re.escape(rel)}\]\(([^)]+)\)", md).group(1)
            assert (out / link).resolve() == (repo / rel).resolve()
    assert load_experiment(repo / "configs" / "experiments" / "paper.yaml").shipped_tables
