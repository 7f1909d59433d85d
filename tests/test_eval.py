"""Evaluation: Wilson intervals, episode quotas, tables, checkpoint/ONNX agreement, seeds."""

import json

import numpy as np
import pytest

from acemsl.evaluate import evaluate_cell, evaluate_grid, load_eval_policy, markdown_tables, wilson_interval, write_tables


def test_wilson_interval_against_hand_computed_values():
    # 8/10: p = 0.8, z = 1.96 -> centre 0.7167, half-width 0.2266 (textbook example)
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    lo, hi = wilson_interval(500, 500)
    assert hi == 1.0 and lo == pytest.approx(0.99239, abs=1e-4)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from acemsl.train import resolve_config, train

    cfg = resolve_config("ppo-aec", "smoke", seed=1, overrides=["ppo.max_steps=128", "ppo.buffer_size=128"])
    return train(cfg, tmp_path_factory.mktemp("run") / "r", quiet=True)


@pytest.mark.slow
def test_exactly_the_requested_episodes_and_reproducible(tiny_run):
    pol = load_eval_policy(tiny_run, seed=3)
    a = evaluate_cell(pol, 0.5, 1, "5x5x3", episodes=11, seed=3, n_envs=4, t_max=25)
    b = evaluate_cell(load_eval_policy(tiny_run, seed=3), 0.5, 1, "5x5x3", episodes=11, seed=3, n_envs=4, t_max=25)
    assert a.episodes == 11 and a == b
    assert 0 <= a.sr_low <= a.sr <= a.sr_high <= 100
    # the visible / hidden split partitions the episodes and their successes
    assert a.visible_episodes + a.hidden_episodes == 11
    won = sum(round((getattr(a, f"{k}_sr") or 0) * getattr(a, f"{k}_episodes") / 100) for k in ("visible", "hidden"))
    assert won == a.successes
    always_hidden = evaluate_cell(pol, 1.0, 1, "5x5x3", episodes=4, seed=3, n_envs=4, t_max=5)
    assert (always_hidden.hidden_episodes, always_hidden.visible_episodes, always_hidden.visible_sr) == (4, 0, None)
    # coverage: at least the start cube, at most what 5 steps at <= 2 m/s can reach; all episodes hidden
    assert 1 <= always_hidden.coverage_mean <= 8 and always_hidden.hidden_coverage_mean == always_hidden.coverage_mean


@pytest.mark.slow
def test_on_step_sees_every_step_of_every_episode_before_it_restarts(tiny_run):
    calls, ended = [], []

    def on_step(env, info):
        calls.append(env.steps.copy())
        ended.extend((ep["env"], ep["length"]) for ep in info["episodes"])
        assert (env.steps[info["episode_done"]] > 0).all()  # not yet reset to a new episode

    res = evaluate_cell(load_eval_policy(tiny_run, seed=3), 0.5, 1, "5x5x3", episodes=6, seed=3, n_envs=3,
                        t_max=12, on_step=on_step)
    plain = evaluate_cell(load_eval_policy(tiny_run, seed=3), 0.5, 1, "5x5x3", episodes=6, seed=3, n_envs=3, t_max=12)
    assert res == plain  # watching does not change the episodes
    # 2 episodes per environment, back to back: the loop lasts as long as the slowest environment
    per_env = [sum(n for e, n in ended if e == i) for i in range(3)]
    assert len(ended) == 6 and all(1 <= n <= 12 for _, n in ended)
    assert len(calls) == max(per_env)


@pytest.mark.slow
def test_sim_overrides_change_the_world_of_a_probe_only(tiny_run):
    spots = []
    on_step = lambda env, info: spots.extend(ep["spot"] for ep in info["episodes"])  # noqa: E731
    kw = dict(tdl=0.0, drones=1, room="5x5x3", episodes=4, seed=1, n_envs=2, t_max=5)
    evaluate_cell(load_eval_policy(tiny_run, seed=1), **kw, on_step=on_step, sim={"near_spot": {"share": 1.0}})
    assert len(spots) >= 4 and all(s <= -1 for s in spots)  # beside a hiding spot, every one
    spots.clear()
    evaluate_cell(load_eval_policy(tiny_run, seed=1), **kw, on_step=on_step)
    assert len(spots) >= 4 and all(s == 0 for s in spots)  # the paper's world: B at TDL 0
    with pytest.raises(Exception, match="near_spot.share"):
        evaluate_cell(load_eval_policy(tiny_run, seed=1), **kw, sim={"near_spot": {"share": 2.0}})


@pytest.mark.slow
def test_checkpoint_and_onnx_give_the_same_numbers(tiny_run, tmp_path):
    from acemsl.export import export_onnx, load_policy_net

    onnx_path = export_onnx(load_policy_net(tiny_run), tmp_path / "m.onnx", deterministic=True)
    kw = dict(tdl=0.3, drones=2, room="5x5x3", episodes=6, seed=5, n_envs=3, t_max=30, mode="deterministic")
    ck = evaluate_cell(load_eval_policy(tiny_run, deterministic=True), **kw)
    ox = evaluate_cell(load_eval_policy(onnx_path), **kw)
    assert (ck.successes, ck.episodes, ck.crashes_per_episode) == (ox.successes, ox.episodes, ox.crashes_per_episode)
    assert ck.ttr_steps_mean == ox.ttr_steps_mean


@pytest.mark.slow
def test_onnx_mode_is_what_the_file_does_not_what_was_asked(tiny_run, tmp_path):
    from acemsl.export import export_onnx, load_policy_net

    net = load_policy_net(tiny_run)
    sampling = export_onnx(net, tmp_path / "s.onnx")
    with pytest.raises(ValueError, match="samples its actions.*--extra-deterministic-output"):
        load_eval_policy(sampling, deterministic=True)
    assert load_eval_policy(sampling).mode == "stochastic"
    assert load_eval_policy(export_onnx(net, tmp_path / "d.onnx", deterministic=True)).mode == "deterministic"
    both = load_eval_policy(export_onnx(net, tmp_path / "x.onnx", extra_deterministic_output=True), deterministic=True)
    assert both.mode == "deterministic"
    kw = dict(tdl=0.3, drones=1, room="5x5x3", episodes=4, seed=2, n_envs=2, t_max=20, mode="deterministic")
    ck = evaluate_cell(load_eval_policy(tiny_run, deterministic=True), **kw)
    ox = evaluate_cell(both, **kw)
    assert (ck.successes, ck.crashes_per_episode, ck.ttr_steps_mean) == (ox.successes, ox.crashes_per_episode, ox.ttr_steps_mean)


@pytest.mark.slow
def test_grid_tables_have_the_papers_shapes(tiny_run, tmp_path):
    cells = evaluate_grid(tiny_run, tdls=(0.3, 0.9), drones=(1, 2), rooms=("5x5x3", "8x8x3"), episodes=4, seed=0,
                          n_envs=4, t_max=15, quiet=True)
    assert len(cells) == 8 and {c.room for c in cells} == {"5x5x3", "8x8x3"}
    md = markdown_tables(cells, "tiny")
    assert md.count("by TDL") == 4 and md.count("room size by swarm size") == 2
    assert "| 8x8x3 |" in md and "eps=0.9" in md
    assert md.count("| target hidden (C): episodes, SR (%), TTR steps |") == 4
    assert md.count("| cubes of the room searched per episode (all / hidden target) |") == 4
    paths = write_tables(cells, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert len(data) == 8 and data[0]["mode"] == "stochastic"
    assert paths["csv"].read_text().count("\n") == 9


@pytest.mark.slow
def test_a_grid_resumed_from_its_cache_equals_one_run_without_a_stop(tiny_run, tmp_path):
    from acemsl.evaluate import CellCache

    kw = dict(tdls=(0.3, 0.9), drones=(1, 2), episodes=3, seed=5, n_envs=3, t_max=15, quiet=True)
    whole = evaluate_grid(tiny_run, **kw)  # stochastic: every cell's actions depend on its seed
    assert all(c.wall_s > 0 for c in whole)
    path = tmp_path / "results.partial.json"
    stopped = evaluate_grid(tiny_run, **{**kw, "drones": (1,)}, cache=CellCache(path))  # the first two cells, then a stop
    assert stopped == whole[:2]
    kept = CellCache(path)
    first = next(iter(kept.data))
    kept.put(first, {**kept.data[first], "crashes_per_episode": 99.0})  # a mark no evaluation makes
    cache = CellCache(path)
    resumed = evaluate_grid(tiny_run, cache=cache, **kw)
    assert cache.hits == 2 and len(cache) == 4  # only the cells after the stop ran
    assert resumed[0].crashes_per_episode == 99.0 and resumed[1:] == whole[1:]
    other = CellCache(path)
    evaluate_grid(tiny_run, cache=other, **{**kw, "seed": 6, "drones": (1,)})
    assert other.hits == 0 and len(other) == 6
    paired = CellCache(path)
    evaluate_grid(tiny_run, cache=paired, **{**kw, "drones": (1,), "paired": True})
    assert paired.hits == 0 and len(paired) == 8  # paired targets are other cells
    # a file that is not a cell cache (an older version's format) starts afresh, an entry that is not a cell runs again
    path.write_text(json.dumps({"made_by": {"model": "x"}, "wall_s": 1.0, "cells": []}))
    assert CellCache(path).discarded and not CellCache(path).data
    key = next(iter(paired.data))
    path.write_text(json.dumps({key: {"cell": paired.data[key], "targets": "t"}}))
    old = CellCache(path)
    assert not old.discarded and old.kept(key) is None and old.hits == 0  # another seed is another cell: nothing reused


@pytest.mark.slow
def test_paired_grids_keep_each_episode_and_meet_the_same_targets_whatever_the_swarm(tiny_run):
    kw = dict(tdls=(0.5, 0.9), episodes=5, seed=3, n_envs=2, t_max=15, quiet=True, paired=True)
    one, two = evaluate_grid(tiny_run, drones=(1,), **kw), evaluate_grid(tiny_run, drones=(2,), **kw)
    for c in one + two:
        assert len(c.outcomes) == c.episodes == 5 and set(c.outcomes) <= set("VvHh")
        assert sum(ch.isupper() for ch in c.outcomes) == c.successes
        assert sum(ch in "Hh" for ch in c.outcomes) == c.hidden_episodes
    # cell i of both grids meets the same targets; cells of other TDLs and seeds do not
    assert [c.targets for c in one] == [c.targets for c in two] and one[0].targets != one[1].targets
    assert evaluate_grid(tiny_run, drones=(1,), **{**kw, "paired": False})[0].outcomes is None


@pytest.mark.slow
def test_eval_cli(tiny_run, tmp_path, capsys):
    from acemsl.cli import main

    assert main(["eval", str(tiny_run), "--tdl", "0.5", "--episodes", "3", "--envs", "3", "--t-max", "10",
                 "--out", str(tmp_path), "--quiet", "--deterministic"]) == 0
    out = capsys.readouterr().out
    assert "Mode: deterministic" in out and (tmp_path / "tables.md").exists()


@pytest.mark.slow
def test_paired_episodes_meet_the_same_targets_whatever_the_swarm(tiny_run):
    """With ``paired=True`` episode (environment, k) has the same target for 1 and 2 drones, though
    the episodes end at different steps; without it the world's shared stream differs."""
    kw = dict(tdl=0.5, room="5x5x3", episodes=12, seed=4, n_envs=3, t_max=15)
    recs = {}
    for n, paired in ((1, True), (2, True), (2, False)):
        rec = []
        evaluate_cell(load_eval_policy(tiny_run, seed=4), drones=n, paired=paired, record=rec, **kw)
        recs[n, paired] = {tuple(r["episode"]): r for r in rec}
    one, two, free = recs[1, True], recs[2, True], recs[2, False]
    assert set(one) == set(two) == {(e, k) for e in range(3) for k in range(4)}
    for key, r in one.items():
        assert np.allclose(r["target"], two[key]["target"]) and (r["spot"], r["hidden"]) == (two[key]["spot"], two[key]["hidden"])
        assert r["hidden"] == (r["spot"] > 0)  # the env reports a paired hidden target as hidden
    assert {r["hidden"] for r in one.values()} == {False, True}
    assert any(not np.allclose(r["target"], free[k]["target"]) for k, r in one.items())


def test_paired_targets_do_not_depend_on_the_order_episodes_start_in():
    from acemsl.config import EnvConfig
    from acemsl.env.cts import CTSVecEnv
    from acemsl.evaluate import paired_targets

    got = []
    for order in ([[0, 1, 2]], [[2], [1, 0]]):
        env = CTSVecEnv(EnvConfig(sim={"n_envs": 3, "image_size": 36}), seed=7)
        env.reset(seed=7)
        for ids in order:
            env.reset_envs(ids)  # draws from the shared stream in this order
            paired_targets(env, ids, [3] * len(ids), seed=11, tdl=0.5)
        got.append((np.asarray(env.world.target_pos).copy(), np.asarray(env.world.target_spot).copy()))
        env.close()
    assert np.allclose(got[0][0], got[1][0]) and np.array_equal(got[0][1], got[1][1])


def test_paired_stats_against_a_hand_computation():
    from acemsl.compare import mcnemar_p, paired_stats, t_quantile

    # 11 episodes both reach, A faster by 2 +- (0, 1, -1, ...) steps; A alone reaches 2 more, B alone 1
    d = np.array([2, 3, 1, 2, 4, 0, 2, 3, 1, 2, 2], float)
    ttr_b = np.arange(20, 31, dtype=float)
    a = [dict(episode=(0, k), target=[k, 0, 1], hidden=k >= 11, success=True, ttr_steps=float(ttr_b[k] - d[k]) if k < 11 else 50.0)
         for k in range(13)] + [dict(episode=(1, 0), target=[9, 9, 1], hidden=True, success=False, ttr_steps=None)]
    b = [dict(episode=(0, k), target=[k, 0, 1], hidden=k >= 11, success=k < 11, ttr_steps=float(ttr_b[k]) if k < 11 else None)
         for k in range(13)] + [dict(episode=(1, 0), target=[9, 9, 1], hidden=True, success=True, ttr_steps=80.0)]
    s = paired_stats(a, b)
    al = s["all"]
    assert (al["episodes"], al["both"], al["a_only"], al["b_only"]) == (14, 11, 2, 1)
    assert al["ttr_diff"] == pytest.approx(-2.0)
    half = 2.228139 * d.std(ddof=1) / np.sqrt(11)  # t(0.975, 10 dof) from a table
    assert al["ttr_diff_low"] == pytest.approx(-2.0 - half, abs=1e-3) and al["ttr_diff_high"] == pytest.approx(-2.0 + half, abs=1e-3)
    assert al["a_ttr_own"] == pytest.approx((ttr_b.sum() - d.sum() + 100) / 13) and al["b_ttr_own"] == pytest.approx((ttr_b.sum() + 80) / 12)
    assert al["mcnemar_p"] == pytest.approx(1.0)  # 2 against 1 discordant: no evidence
    assert mcnemar_p(10, 2) == pytest.approx(2 * (1 + 12 + 66) / 4096)
    assert (s["visible"]["episodes"], s["hidden"]["both"], s["hidden"]["ttr_diff"]) == (11, 0, None)
    for dof, ref in ((5, 2.570582), (10, 2.228139), (30, 2.042272)):
        assert t_quantile(0.975, dof) == pytest.approx(ref, abs=3e-3)
    b[0] = {**b[0], "target": [0.5, 0, 1]}
    with pytest.raises(ValueError, match=r"episode \(0, 0\) has different targets"):
        paired_stats(a, b)
    with pytest.raises(ValueError, match="do not hold the same episodes"):
        paired_stats(a, b[:-1])


@pytest.mark.slow
def test_compare_cli(tiny_run, tmp_path, capsys):
    from acemsl.cli import main

    assert main(["compare", str(tiny_run), str(tiny_run), "--drones", "2", "1", "--tdl", "0.5", "--episodes", "6",
                 "--envs", "3", "--t-max", "10", "--seed", "2", "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "| targets | episodes | SR A % | SR B % |" in out and "6 paired episodes" in out
    (row,) = json.loads((tmp_path / "compare.json").read_text())
    assert (row["a"]["drones"], row["b"]["drones"], row["a"]["episodes"], row["paired"]["all"]["episodes"]) == (2, 1, 6, 6)
    assert row["paired"]["all"]["a_successes"] == row["a"]["successes"]
    with pytest.raises(SystemExit):
        main(["compare", str(tiny_run), str(tiny_run), "--drones", "0", "1"])


def test_a_models_name_in_tables_tells_two_runs_final_checkpoints_apart():
    from acemsl.evaluate import model_name

    assert model_name("runs/rooms/teacher/ppo/stage2/final.pt") == "ppo/stage2"
    assert model_name("runs/rooms/acemsl-rooms-s0/stage2/final.pt") == "acemsl-rooms-s0/stage2"
    assert model_name("runs/x/stage1/checkpoints/ckpt_000000001024.pt") == "x/stage1"
    assert model_name("acemsl/models/acemsl-2drones.onnx") == "acemsl-2drones"
    assert model_name("runs/paper/acemsl-s0") == "acemsl-s0" and model_name("teacher") == "teacher"
    assert model_name("elsewhere/policy.pt") == "policy"
