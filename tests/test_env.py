"""The CTS MDP: rewards by hand, episode rules, spawning by epsilon, observations, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

import acemsl
from acemsl.config import ConfigError, EnvConfig, RewardConfig, validate
from acemsl.env.cts import CTSVecEnv
from acemsl.env.reward import crash_penalty, existential_penalty
from acemsl.env.spawn import draw_hidden


def make(n_envs=1, n_drones=1, size=32, **kw):
    return acemsl.make_env({"sim": {"n_envs": n_envs, "n_drones": n_drones, "image_size": size}, **kw}, seed=0)


def test_crash_penalty_by_hand():
    cfg = RewardConfig()  # alpha 1, beta 0.1, crash 3
    # target 5 m from the crash point (3-4-5), 10 m from the start, heading 90 deg off d_T
    r = crash_penalty(cfg, contact_pos=[0, 0, 0], target_pos=[3, 4, 0], start_pos=[-3, -4, 0], forward=[-4, 3, 0])
    assert r == pytest.approx(-1.0 * 5 / 10 - 0.1 / math.pi * (math.pi / 2) - 3)
    # heading straight at the target: no angle term; straight away: the full beta
    assert crash_penalty(cfg, [0, 0, 0], [1, 0, 0], [-1, 0, 0], [1, 0, 0]) == pytest.approx(-0.5 - 3)
    assert crash_penalty(cfg, [0, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]) == pytest.approx(-0.5 - 0.1 - 3)
    assert existential_penalty(cfg, 5000) == pytest.approx(-1 / 5000)


def test_reward_config_enforces_the_papers_constraints():
    with pytest.raises(ConfigError, match="alpha"):
        validate(EnvConfig, {"reward": {"alpha": 1.5}})
    with pytest.raises(ConfigError, match=r"-r_C <= max R_T"):
        validate(EnvConfig, {"reward": {"reach": 3.0}})
    with pytest.raises(ConfigError, match=r"min R_T < R_P"):
        validate(EnvConfig, {"reward": {"crash": 0.5}})
    with pytest.raises(ConfigError, match=r"t_max: .*\[1, 100000\]"):
        validate(EnvConfig, {"t_max": 0})


def test_crash_reward_in_the_env_matches_the_formula():
    env = make(t_max=1000)
    env.reset(seed=1)
    w = env.world
    w.set_target(0, (0.4, 0.0, 1.3), 0.0, 0.25)
    w.place_drones(np.array([[[-1.5, 0.3, 1.0]]]), np.array([[0.3]]))
    target, start = w.target_pos[0].copy(), w.start_pos[0, 0].copy()  # the env resets itself after the crash
    for step in range(40):
        obs, r, term, trunc, info = env.step(np.array([[[-1.0, 0.0, 0.0, 0.0]]]))  # backwards into the wall
        if info["crashed"][0, 0]:
            break
    else:
        pytest.fail("no crash")
    contact = info["contact_pos"][0, 0]
    assert contact[0] == pytest.approx(-2.5, abs=0.03)
    fwd = np.array([math.cos(0.3), math.sin(0.3), 0.0])
    expected = -1 / 1000 + crash_penalty(env.cfg.reward, contact, target, start, fwd)
    assert r[0, 0] == pytest.approx(expected, abs=1e-4)
    assert term[0, 0] and not trunc[0, 0]
    ep = info["episodes"][0]
    assert ep["end"] == "all_crashed" and not ep["success"] and ep["crash_with"] == ["wall"]
    assert ep["returns"][0] == pytest.approx(-(step + 1) / 1000 + (r[0, 0] + 1 / 1000), abs=1e-6)


def test_reaching_the_target_pays_every_active_drone():
    env = make(n_drones=3, t_max=1000)
    env.reset(seed=2)
    w = env.world
    w.set_target(0, (0.4, 0.0, 1.3), 0.0, 0.25)
    w.place_drones(np.array([[[-0.6, 0.0, 1.3], [-1.5, 0.8, 1.0], [-1.5, -0.8, 0.15]]]), np.zeros((1, 3)))
    act = np.zeros((1, 3, 4))
    act[0, 0, 0] = 1.0  # drone 0 flies at the target
    act[0, 2, 2] = -1.0  # drone 2 dives into the floor first
    rewards, crashed_at = [], None
    for step in range(40):
        obs, r, term, trunc, info = env.step(act)
        rewards.append(r.copy())
        if info["crashed"][0, 2] and crashed_at is None:
            crashed_at = step
        if info["episode_done"][0]:
            break
    assert crashed_at is not None and crashed_at < step
    ep = info["episodes"][0]
    assert ep["success"] and ep["reached_by"] == [0] and ep["ttr_steps"] == step + 1
    assert ep["ttr_seconds"] == pytest.approx((step + 1) * 0.1)
    np.testing.assert_allclose(r[0, :2], 5 - 1 / 1000, atol=1e-6)  # equal credit to both active drones
    assert r[0, 2] == 0.0  # crashed earlier: no further rewards
    assert term[0].tolist() == [True, True, False] and not trunc.any()
    # after its crash drone 2 got nothing, and its image was black
    assert all(rr[0, 2] == 0.0 for rr in rewards[crashed_at + 1:])
    assert (info["final_obs"]["image"][0, 2] == 0).all()
    assert ep["crashed_drones"] == [2] and ep["crash_with"] == ["floor"]
    assert ep["crash_steps"] == [crashed_at + 1]  # the decision (counted from 1) that ended in the crash


def _two_drones_the_first_crashed():
    """One environment, two drones: drone 0 flown into the floor (crashed), drone 1 flying."""
    env = make(n_drones=2, t_max=1000)
    env.reset(seed=3)
    env.world.place_drones(np.array([[[-1.0, 0.0, 0.15], [-1.0, 0.6, 0.25]]]), np.zeros((1, 2)))
    act = np.zeros((1, 2, 4))
    act[0, 0, 2] = -1.0
    for _ in range(5):
        env.step(act)
    assert not env.world.active[0, 0] and env.world.active[0, 1]
    return env


def test_crashed_drone_does_not_collide_any_more():
    env = _two_drones_the_first_crashed()
    # drone 1 flies through the place where drone 0 crashed
    act = np.zeros((1, 2, 4))
    act[0, 1] = (0.0, -1.0, -0.1, 0.0)
    for _ in range(8):
        _, r, _, _, info = env.step(act)
        assert not info["crashed"][0, 1]
    assert env.world.drone_pos[0, 1, 1] < 0.1


def test_time_out_is_a_truncation_not_a_termination():
    env = make(n_drones=2, t_max=7)
    env.reset(seed=4)
    total = np.zeros(2)
    for step in range(7):
        obs, r, term, trunc, info = env.step(np.zeros((1, 2, 4)))
        total += r[0]
        if step < 6:
            assert not trunc.any() and not term.any()
    assert trunc[0].all() and not term.any()
    ep = info["episodes"][0]
    assert ep["end"] == "timeout" and ep["length"] == 7
    np.testing.assert_allclose(total, -1.0, atol=1e-6)  # R_P sums to -t / T_max
    assert env.steps[0] == 0  # autoreset started the next episode
    assert "final_obs" in info and info["_final_obs"][0]


@pytest.mark.slow
@pytest.mark.parametrize("eps", [0.1, 0.5, 0.9])
def test_fraction_of_hidden_targets_matches_epsilon(eps):
    env = make(n_envs=100, size=16, epsilon=eps)
    env.reset(seed=5)
    hidden = [env.hidden.copy()]
    for _ in range(29):  # 3000 episode starts
        env.reset_envs(np.arange(100))
        hidden.append(env.hidden.copy())
    h = np.concatenate(hidden)
    spots = np.asarray(env.world.target_spot)
    assert ((spots > 0) == env.hidden).all()
    assert abs(h.mean() - eps) <= 0.03  # 3000 draws: binomial sd <= 0.0092
    rng = np.random.default_rng(0)
    assert abs(draw_hidden(rng, np.full(100000, eps)).mean() - eps) < 0.006


def test_nearest_active_teammate_for_three_drones_one_crashed():
    env = make(n_drones=3, t_max=1000)
    env.reset(seed=6)
    p = np.array([[[-1.0, 0.0, 1.0], [-1.0, 1.0, 1.2], [-1.0, -0.4, 0.15]]])
    env.world.place_drones(p, np.zeros((1, 3)))
    obs = env._observe()
    np.testing.assert_allclose(obs["vector"][0, 0, 14:], p[0, 2] - p[0, 0], atol=1e-6)  # drone 2 nearest
    np.testing.assert_allclose(obs["vector"][0, 2, 14:], p[0, 0] - p[0, 2], atol=1e-6)
    act = np.zeros((1, 3, 4))
    act[0, 2, 2] = -1.0
    for _ in range(5):
        obs, *_ = env.step(act)
    assert not env.world.active[0, 2]
    pos = env.world.drone_pos[0]
    np.testing.assert_allclose(obs["vector"][0, 0, 14:], pos[1] - pos[0], atol=1e-5)  # now drone 1
    np.testing.assert_allclose(obs["vector"][0, 1, 14:], pos[0] - pos[1], atol=1e-5)
    assert (obs["vector"][0, 2] == 0).all()  # the crashed drone observes nothing


def test_observation_layout():
    env = make(n_drones=2, size=64)
    obs, _ = env.reset(seed=7)
    assert obs["image"].shape == (1, 2, 3, 64, 64) and obs["image"].dtype == np.uint8
    v = obs["vector"]
    assert v.shape == (1, 2, 17) and v.dtype == np.float32
    np.testing.assert_allclose(v[0, :, 0:3], env.world.drone_pos[0], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(v[0, :, 3:7], axis=-1), 1, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(v[0, :, 7:10], axis=-1), 1, atol=1e-6)
    a = np.array([[[0.5, -0.2, 0.1, 2.0], [0, 0, 0, 0]]])
    obs, *_ = env.step(a)
    np.testing.assert_allclose(obs["vector"][0, 0, 10:14], [0.5, -0.2, 0.1, 1.0], atol=1e-6)  # clipped
    single = make(n_drones=1, size=32, teammate_obs=False)
    assert single.reset(seed=0)[0]["vector"].shape == (1, 1, 14)
    visual = make(n_drones=1, size=32, observation="visual")
    assert set(visual.reset(seed=0)[0]) == {"image"}


def test_bad_actions_name_the_environment_and_drone():
    env = make(n_envs=2, n_drones=2)
    env.reset(seed=0)
    a = np.zeros((2, 2, 4))
    a[1, 0, 2] = np.nan
    with pytest.raises(ValueError, match=r"actions\[1, 0\] is NaN \(environment 1, drone 0\)"):
        env.step(a)
    with pytest.raises(ValueError, match=r"shape \(n_envs=2, n_drones=2, 4\)"):
        env.step(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="epsilon"):
        env.set_epsilon(1.5)


def test_same_seed_same_episodes():
    def run(seed):
        env = make(n_envs=2, n_drones=2, size=16, t_max=30)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(9)
        trace = [obs["vector"].copy()]
        for _ in range(40):
            obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, (2, 2, 4)))
            trace += [obs["vector"].copy(), obs["image"].copy(), r.copy()]
        return trace

    a, b, c = run(11), run(11), run(12)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_episode_end_callback_can_drive_epsilon():
    env = make(n_envs=2, size=16, t_max=3, epsilon=0.0)
    env.reset(seed=0)
    seen = []

    def curriculum(ids, successes):
        seen.append((ids.tolist(), successes.tolist()))
        env.set_epsilon(1.0, ids)

    env.episode_end_callbacks.append(curriculum)
    for _ in range(3):
        obs, r, term, trunc, info = env.step(np.zeros((2, 1, 4)))
    assert seen == [([0, 1], [False, False])]
    assert [e["epsilon"] for e in info["episodes"]] == [0.0, 0.0]
    assert env.hidden.all() and (env.episode_epsilon == 1.0).all()


def test_step_before_reset_is_an_error():
    env = CTSVecEnv(EnvConfig(sim={"image_size": 16}))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((1, 1, 4)))


def test_sphere_radius_widens_the_set_of_targets_in_plain_view():
    def spread(**sim):
        env = acemsl.make_env({"sim": {"n_envs": 50, "image_size": 16, **sim}, "epsilon": 0.0}, seed=0)
        env.reset(seed=1)
        d = []
        for _ in range(6):
            d.append(np.linalg.norm(np.asarray(env.world.target_pos) - env.world.layout.sphere_center, axis=1))
            env.reset_envs(np.arange(50))
        env.close()
        return np.concatenate(d)

    base, wide = spread(), spread(sphere_radius=1.2)
    assert base.max() <= 0.5 + 1e-9 < wide.max() <= 1.2 + 1e-9
    assert np.median(wide) > 2 * np.median(base)
    with pytest.raises(ConfigError, match="sphere_radius"):
        acemsl.make_env({"sim": {"sphere_radius": -1.0}})


def test_place_target_moves_it_into_view_and_rejects_overlaps():
    env = make(n_envs=2, size=32, epsilon=1.0)
    obs, _ = env.reset(seed=2)
    assert env.hidden.all()
    before = obs["image"].copy()
    start = np.asarray(env.world.drone_pos)[1, 0]
    ahead = start + np.array([0.8, 0.0, 0.0])  # the drones start facing +x
    obs = env.place_target([1], [ahead])
    assert not env.hidden[1] and env.hidden[0] and np.asarray(env.world.target_spot)[1] == 0
    np.testing.assert_allclose(np.asarray(env.world.target_pos)[1], ahead)
    assert (obs["image"][0] == before[0]).all() and (obs["image"][1] != before[1]).any()
    with pytest.raises(ValueError, match="positions: .*overlaps"):
        env.place_target([0], [[0.0, 0.0, -0.05]])  # in the floor
    for outside in ([3.0, 0.0, 1.0], [0.0, -4.0, 1.0], [0.0, 0.0, 5.0]):  # beyond a wall or the ceiling
        with pytest.raises(ValueError, match="positions: .*overlaps"):
            env.place_target([0], [outside])
    # flying straight at it reaches it
    for _ in range(30):
        obs, _, term, trunc, info = env.step(np.tile([0.5, 0.0, 0.0, 0.0], (2, 1, 1)))
        if info["episode_done"][1]:
            break
    assert info["episode_done"][1] and [ep for ep in info["episodes"] if ep["env"] == 1][0]["success"]


def test_coverage_bonus_pays_each_new_cube_of_the_team_once():
    # two drones side by side fly forward together, then back over the same cubes
    actions = [np.array([[[1.0, 0.0, 0.0, 0.0]] * 2])] * 12 + [np.array([[[-1.0, 0.0, 0.0, 0.0]] * 2])] * 12
    runs = {}
    for bonus in (0.0, 0.05):
        env = make(n_drones=2, t_max=1000, reward={"coverage": {"bonus": bonus, "cell": 0.5} if bonus else None})
        env.reset(seed=3)
        w = env.world
        w.set_target(0, (1.9, 1.9, 0.3), 0.0, 0.25)  # out of the way
        w.place_drones(np.array([[[-1.6, -0.5, 1.2], [-1.6, 0.5, 1.2]]]), np.array([[0.0, 0.0]]))
        env._visited[:] = False
        env._visit(np.ones((1, 2), bool))
        rewards, cubes, new = [], [set(env._cells(np.asarray(w.drone_pos))[0].tolist())], []
        for a in actions:
            _, r, _, _, info = env.step(a)
            assert not info["crashed"].any() and not info["episode_done"].any()
            c = env._cells(np.asarray(w.drone_pos))[0].tolist()
            new.append([c[n] not in cubes[-1] for n in range(2)])
            cubes.append(cubes[-1] | set(c))
            rewards.append(r[0])
        runs[bonus] = (np.array(rewards), np.array(new), cubes[-1], int(env._visited[0].sum()))
    r0, new0, cubes0, count0 = runs[0.0]
    r1, new1, cubes1, count1 = runs[0.05]
    assert np.array_equal(new0, new1) and cubes0 == cubes1
    assert count0 == len(cubes0) >= 2 * 4  # forward ~1.2 m at 1 m/s: each drone crosses 2-3 cubes
    assert r0 == pytest.approx(np.full_like(r0, -1 / 1000))  # bonus off: the paper's reward
    assert r1 - r0 == pytest.approx(0.05 * new1)  # bonus on: +0.05 for every new cube of the team
    assert new1[:12].sum() >= 4 and not new1[16:].any()  # back over visited cubes (after the braking) pays nothing


def test_approach_shaping_pays_the_metres_gained_toward_the_target():
    # one drone flies toward the target, then away again
    actions = [np.array([[[1.0, 0.0, 0.0, 0.0]]])] * 10 + [np.array([[[-1.0, 0.0, 0.0, 0.0]]])] * 10
    runs = {}
    for k in (0.0, 0.5):
        env = make(n_drones=1, t_max=1000, reward={"approach": {"weight": k} if k else None})
        env.reset(seed=3)
        env.world.place_drones(np.array([[[-1.6, 0.0, 1.2]]]), np.array([[0.0]]))
        env.place_target([0], [(1.6, 0.0, 1.2)])  # 3.2 m ahead
        d = [float(env._distances()[0, 0])]
        rewards = []
        for a in actions:
            _, r, _, _, info = env.step(a)
            assert not info["crashed"].any() and not info["episode_done"].any()
            d.append(float(env._distances()[0, 0]))
            rewards.append(float(r[0, 0]))
        runs[k] = (np.array(rewards), np.array(d))
    (r0, d0), (r1, d1) = runs[0.0], runs[0.5]
    assert np.allclose(d0, d1) and d1[0] == pytest.approx(3.2) and d1[10] < 2.5
    assert r0 == pytest.approx(np.full_like(r0, -1 / 1000))  # off: the paper's reward
    gained = d1[:-1] - d1[1:]
    assert r1 - r0 == pytest.approx(0.5 * gained, abs=1e-6)
    assert (gained[:10] > 0).all() and (r1 - r0)[-3:].max() < 0  # flying away costs
    assert (r1 - r0).sum() == pytest.approx(0.5 * (d1[0] - d1[-1]), abs=1e-6)  # it telescopes


def test_team_approach_shaping_pays_everyone_the_nearest_drones_gain():
    # drone 0 flies toward the target, drone 1 (farther away) hovers
    act = np.array([[[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]])
    out = {}
    for by in ("drone", "team"):
        env = make(n_drones=2, t_max=1000, reward={"approach": {"weight": 0.5, "by": by}})
        env.reset(seed=3)
        env.world.place_drones(np.array([[[-1.6, -0.5, 1.2], [-1.9, 0.8, 1.2]]]), np.array([[0.0, 0.0]]))
        env.place_target([0], [(1.6, -0.5, 1.2)])
        d, r = [env._distances()[0].copy()], []
        for _ in range(8):
            _, rew, _, _, info = env.step(act)
            assert not info["crashed"].any()
            d.append(env._distances()[0].copy())
            r.append(rew[0] + 1 / 1000)  # the shaping alone
        out[by] = (np.array(r), np.array(d))
    (r_d, d_d), (r_t, d_t) = out["drone"], out["team"]
    assert np.allclose(d_d, d_t)
    assert r_d[:, 0] == pytest.approx(0.5 * (d_d[:-1, 0] - d_d[1:, 0]), abs=1e-6) and np.abs(r_d[:, 1]).max() < 0.01
    team = d_t.min(1)  # drone 0 is the nearest throughout
    assert r_t[:, 0] == pytest.approx(0.5 * (team[:-1] - team[1:]), abs=1e-6)
    assert r_t[:, 1] == pytest.approx(r_t[:, 0], abs=1e-6) and r_t[:, 1].sum() > 0.2


def test_separation_term_warns_both_drones_as_they_close_in():
    act = np.array([[[0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]])  # drone 0 drifts towards drone 1
    out = {}
    for k in (0.0, 0.05):
        env = make(n_drones=2, t_max=1000, reward={"separation": {"weight": k, "radius": 0.6} if k else None})
        env.reset(seed=3)
        env.world.place_drones(np.array([[[-1.0, -0.5, 1.2], [-1.0, 0.5, 1.2]]]), np.array([[0.0, 0.0]]))
        gaps, r = [], []
        for _ in range(16):
            _, rew, _, _, info = env.step(act)
            if info["crashed"].any():
                break
            pos = np.asarray(env.world.drone_pos)[0]
            gaps.append(float(np.linalg.norm(pos[0] - pos[1])))
            r.append(rew[0] + 1 / 1000)  # the term alone
        out[k] = (np.array(gaps), np.array(r))
    (g0, r0), (g1, r1) = out[0.0], out[0.05]
    assert np.allclose(g0, g1) and g1[0] > 0.6 and g1[-1] < 0.45  # it closed in, past the radius
    assert np.abs(r0).max() < 1e-6  # off: the paper's reward
    want = np.where(g1 < 0.6, -0.05 * (1 - g1 / 0.6), 0.0)
    assert r1[:, 0] == pytest.approx(want, abs=1e-6) and r1[:, 1] == pytest.approx(want, abs=1e-6)
    assert (want[g1 < 0.6] < 0).all() and (want == 0).any()
    with pytest.raises(Exception, match=r"separation.weight: .*\(0, 0.1\]"):
        make(n_drones=2, reward={"separation": {"weight": 0.5}})


def test_episode_summary_reports_coverage_and_reset_clears_it():
    env = make(n_envs=2, t_max=20)
    env.reset(seed=0)
    episodes = []
    for _ in range(20):
        _, _, _, _, info = env.step(np.tile([[[0.6, 0.3, 0.0, 0.5]]], (2, 1, 1)))
        episodes += info["episodes"]
    assert len(episodes) == 2 and all(ep["end"] in ("timeout", "all_crashed", "success") for ep in episodes)
    assert all(1 <= ep["coverage"] <= 600 for ep in episodes)
    assert (env._visited.sum(1) == 1).all()  # the new episodes start with the start cube only


def test_episode_summaries_say_where_the_drones_started():
    env = make(n_envs=4, n_drones=2, t_max=3, epsilon=1.0,
               sim={"n_envs": 4, "n_drones": 2, "image_size": 16, "start_near": {"share": 1.0}})
    env.reset(seed=1)
    start = np.asarray(env.world.start_pos).copy()
    d0 = np.linalg.norm(start - np.asarray(env.world.target_pos)[:, None], axis=-1)
    assert (d0 <= 2.0 + 1e-9).all()  # every target hidden (eps 1), every team started near it
    for _ in range(3):
        *_, info = env.step(np.zeros((4, 2, 4), np.float32))
    eps = info["episodes"]
    assert len(eps) == 4 and all(ep["hidden"] and ep["start_near"] for ep in eps)
    plain = make(n_envs=2, t_max=1, epsilon=0.0, sim={"n_envs": 2, "n_drones": 1, "image_size": 16, "start_near": {"share": 1.0}})
    plain.reset(seed=1)
    *_, info = plain.step(np.zeros((2, 1, 4), np.float32))
    assert [ep["start_near"] for ep in info["episodes"]] == [False, False]  # only hidden targets move the start


def test_target_label_gives_the_targets_direction_in_each_drones_camera_frame():
    env = make(n_envs=2, n_drones=2, size=32, epsilon=0.0)
    env.reset(seed=4)
    pos = np.asarray(env.world.drone_pos).copy()
    fwd = np.asarray(env.world.camera_forward)
    # environment 0: the target 1.2 m straight ahead of drone 0; environment 1: 1 m to drone 0's left
    left = np.stack([-fwd[1, 0, 1], fwd[1, 0, 0], 0.0])
    env.place_target([0, 1], [pos[0, 0] + 1.2 * fwd[0, 0], pos[1, 0] + 1.0 * left])
    lab = env.target_label()
    assert lab.shape == (2, 2, 4) and lab.dtype == np.float32
    np.testing.assert_allclose(lab[0, 0], [1.0, 0.0, 0.0, 1.2 / 5.0], atol=1e-5)
    np.testing.assert_allclose(lab[1, 0], [0.0, 1.0, 0.0, 1.0 / 5.0], atol=1e-5)
    # every drone: a unit direction, the distance, and a forward component that is the cosine
    # between the camera's axis and the offset to the target
    np.testing.assert_allclose(np.linalg.norm(lab[..., :3], axis=-1), 1.0, atol=1e-5)
    rel = np.asarray(env.world.target_pos)[:, None] - pos
    np.testing.assert_allclose(np.linalg.norm(rel, axis=-1) / 5.0, lab[..., 3], atol=1e-5)
    np.testing.assert_allclose(lab[..., 0], (fwd * rel).sum(-1) / np.linalg.norm(rel, axis=-1), atol=1e-5)
    # turning a drone turns the label with it
    for _ in range(5):
        env.step(np.tile([0.0, 0.0, 0.0, 1.0], (2, 2, 1)))
    turned = env.target_label()
    assert turned[0, 0, 1] < -0.3  # the target drifted to the right of a drone that turned left
    # a crashed drone's label is zero
    lab = _two_drones_the_first_crashed().target_label()
    assert (lab[0, 0] == 0).all() and lab[0, 1, 3] > 0
