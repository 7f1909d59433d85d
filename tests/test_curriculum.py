"""AEC / AEC-SW / fixed curricula checked step by step against literal re-implementations of the
paper's Algorithms 1 and 2 (with the max/min clipping fix)."""

import copy
import io

import numpy as np
import pytest

from acemsl.config import CurriculumConfig
from acemsl.curriculum import AEC, AECSlidingWindow, Curriculum, FixedCurriculum, make_curriculum

P = dict(epsilon0=0.1, delta=0.1, epsilon_min=0.1, epsilon_max=0.9, sr_high=0.85, sr_low=0.40)


# ---------------------------------------------------------------- literal pseudo-code, one environment
def ref_aec(outcomes, epsilon0=0.1, delta=0.1, epsilon_min=0.1, epsilon_max=0.9, sr_high=0.85, sr_low=0.40):
    SR, successCount, episodeCount, eps = 0.0, 0, 0, epsilon0
    traj = []
    for success in outcomes:
        # on each episode begin
        if episodeCount != 0:
            SR = successCount / episodeCount
        episodeCount = episodeCount + 1
        if SR > sr_high:
            eps = min(eps + delta, epsilon_max)
        if SR < sr_low:
            eps = max(eps - delta, epsilon_min)
        traj.append(eps)
        # the episode runs
        if success:
            successCount = successCount + 1
    return traj


def ref_sw(outcomes, wl, epsilon0=0.1, delta=0.1, epsilon_min=0.1, epsilon_max=0.9, sr_high=0.85, sr_low=0.40):
    movingSR, slidingWindow, episodeCount, eps = 0.0, [0] * wl, 0, epsilon0
    traj = []
    for success in outcomes:
        if episodeCount != 0:
            movingSR = sum(slidingWindow) / wl
        index = episodeCount % wl
        slidingWindow[index] = 0
        episodeCount = episodeCount + 1
        if movingSR > sr_high:
            eps = min(eps + delta, epsilon_max)
        if movingSR < sr_low:
            eps = max(eps - delta, epsilon_min)
        traj.append(eps)
        if success:
            slidingWindow[index] = 1
    return traj


def drive(cur, outcomes, env=0):
    """One environment: begin, record epsilon, end with the outcome."""
    traj = []
    for ok in outcomes:
        eps = cur.begin([env])
        assert eps[0] == cur.epsilon[env]
        traj.append(float(eps[0]))
        cur.end([env], [ok])
    return traj


RNG = np.random.default_rng(0)
SEQUENCES = {
    "all_success": [True] * 30,
    "all_failure": [False] * 25,
    "up_then_down": [True] * 20 + [False] * 60,
    "alternating": [True, True, True, False] * 15,
    "random_70": list(RNG.random(120) < 0.7),
    "random_90_then_20": list(RNG.random(60) < 0.9) + list(RNG.random(60) < 0.2),
}


@pytest.mark.parametrize("name", SEQUENCES)
def test_aec_matches_algorithm_1(name):
    seq = SEQUENCES[name]
    assert np.array_equal(drive(AEC(1, **P), seq), ref_aec(seq))


@pytest.mark.parametrize("wl", [1, 3, 5])
@pytest.mark.parametrize("name", SEQUENCES)
def test_sliding_window_matches_algorithm_2(name, wl):
    seq = SEQUENCES[name]
    assert np.array_equal(drive(AECSlidingWindow(1, window=wl, **P), seq), ref_sw(seq, wl))


@pytest.mark.parametrize("params", [dict(P, delta=0.25, epsilon_min=0.2, epsilon_max=0.7, epsilon0=0.45),
                                    dict(P, sr_high=0.6, sr_low=0.5, epsilon0=0.9)])
def test_other_parameters_match_reference(params):
    seq = SEQUENCES["random_90_then_20"] + SEQUENCES["alternating"]
    assert np.array_equal(drive(AEC(1, **params), seq), ref_aec(seq, **params))
    assert np.array_equal(drive(AECSlidingWindow(1, window=4, **params), seq), ref_sw(seq, 4, **params))


def test_literal_trajectories():
    r = lambda xs: [round(x, 10) for x in xs]
    # AEC: SR 0 at the first begin, then 1.0 -> +0.1 per episode up to 0.9, and it stays
    assert r(drive(AEC(1, **P), [True] * 12)) == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.9, 0.9, 0.9]
    assert r(drive(AEC(1, **P), [False] * 10)) == [0.1] * 10
    # worked example of the AEC docstring: S, F, F, x -> SR 0, 1, 1/2, 1/3
    cur = AEC(1, **P)
    assert r(drive(cur, [True, False, False, True])) == [0.1, 0.2, 0.2, 0.1]
    # AEC-SW, wl=5: movingSR at begin k is min(k-1, 5)/5 -> climbs once the window is full
    assert r(drive(AECSlidingWindow(1, window=5, **P), [True] * 15)) == [0.1] * 5 + [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.9, 0.9]
    assert r(drive(AECSlidingWindow(1, window=5, **P), [False] * 8)) == [0.1] * 8
    # up then down with the window: movingSR 1.0, 0.8, 0.6, 0.4 (not < 0.4), then 0.2, 0.0, ...
    up_down = drive(AECSlidingWindow(1, window=5, **P), [True] * 10 + [False] * 10)
    assert r(up_down) == [0.1] * 5 + [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.7, 0.7, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1]


def test_aec_up_then_down_reaches_both_bounds():
    traj = drive(AEC(1, **P), SEQUENCES["up_then_down"])
    assert np.isclose(max(traj), 0.9) and np.isclose(traj[-1], 0.1)


def test_success_rate_is_the_value_of_the_latest_begin():
    cur = AEC(1, **P)
    cur.begin([0]); cur.end([0], [True])
    assert cur.success_rate()[0] == 0.0  # SR is only recomputed at begin
    cur.begin([0]); cur.end([0], [False])
    assert cur.success_rate()[0] == 1.0
    cur.begin([0])
    assert cur.success_rate()[0] == 0.5
    sw = AECSlidingWindow(1, window=4, **P)
    drive(sw, [True, True, False])
    sw.begin([0])
    assert sw.success_rate()[0] == 0.5


# ---------------------------------------------------------------- many environments
@pytest.mark.parametrize("make", [lambda: AEC(4, **P), lambda: AECSlidingWindow(4, window=5, **P)])
def test_per_environment_states_with_interleaved_batches(make):
    """Random subsets of environments end/begin together; each follows its own reference."""
    cur = make()
    rng = np.random.default_rng(1)
    p = np.array([0.95, 0.1, 0.6, 0.8])
    outcomes = [[] for _ in range(4)]
    traj = [[] for _ in range(4)]
    ids = np.arange(4)
    for e, eps in zip(ids, cur.begin(ids)):
        traj[e].append(eps)
    for _ in range(150):
        done = np.flatnonzero(rng.random(4) < 0.5)
        ok = rng.random(done.size) < p[done]
        cur.end(done, ok)
        for e, s in zip(done, ok):
            outcomes[e].append(bool(s))
        for e, eps in zip(done, cur.begin(done)):
            traj[e].append(eps)
    ref = ref_aec if isinstance(cur, AEC) else (lambda seq: ref_sw(seq, 5))
    for e in range(4):
        assert np.array_equal(traj[e][:-1], ref(outcomes[e])[: len(traj[e]) - 1])
        assert np.array_equal(traj[e], ref(outcomes[e] + [False]))
    assert cur.epsilon[0] > 0.5 and cur.epsilon[1] == 0.1  # they diverged


def test_two_environments_diverge():
    cur = AEC(2, **P)
    for _ in range(10):
        cur.begin([0, 1])
        cur.end([0, 1], [True, False])
    cur.begin([0, 1])
    assert round(cur.epsilon[0], 10) == 0.9 and cur.epsilon[1] == 0.1
    assert cur.success_rate().tolist() == [1.0, 0.0]


def test_shared_aec_pools_finished_episodes_only():
    cur = AEC(2, shared=True, **P)
    assert cur.begin([0, 1]).tolist() == [0.1, 0.1]
    cur.end([0, 1], [True, True])
    # env 0 begins: SR = 2/2 -> 0.2; env 1 begins: env 0's new episode is running and does not
    # count, SR = 2/2 -> 0.3 (counting it as a failure would give 2/3 and keep 0.2)
    assert np.round(cur.begin([0, 1]), 10).tolist() == [0.2, 0.3]
    cur.end([0], [False])
    assert np.round(cur.begin([0]), 10).tolist() == [0.3]  # SR 2/3: no change
    assert np.allclose(cur.success_rate(), [2 / 3, 2 / 3])
    assert cur.episode_count.tolist() == [5] and cur.finished_count.tolist() == [3]


def test_shared_with_one_env_at_a_time_is_the_single_env_algorithm():
    seq = SEQUENCES["random_90_then_20"]
    for cur, ref in ((AEC(3, shared=True, **P), ref_aec(seq)), (AECSlidingWindow(3, window=5, shared=True, **P), ref_sw(seq, 5))):
        traj = []
        for i, ok in enumerate(seq):  # environments take turns, never overlapping
            traj.append(cur.begin([i % 3])[0])
            cur.end([i % 3], [ok])
        assert np.array_equal(traj, ref)


def test_shared_sliding_window_credits_each_episodes_own_slot():
    cur = AECSlidingWindow(2, window=4, shared=True, **P)
    cur.begin([0, 1])  # env 0 -> slot 0, env 1 -> slot 1
    assert cur.slot.tolist() == [0, 1]
    cur.end([0], [True])
    cur.begin([0])  # slot 1 held by env 1's running episode: SR = 1/3 over slots 0, 2, 3
    assert np.isclose(cur.success_rate()[0], 1 / 3) and cur.slot.tolist() == [2, 1]
    cur.end([1], [True])
    cur.end([0], [True])
    assert cur.window[0].tolist() == [1, 1, 1, 0]
    cur.begin([1])  # mean of all four slots: 0.75
    assert cur.success_rate()[0] == 0.75 and cur.slot[1] == 3
    cur.begin([0])  # slots 0..2 (slot 3 held by env 1): 1.0 -> up
    assert np.round(cur.epsilon, 10).tolist() == [0.2, 0.1] and cur.slot[0] == 0


def test_shared_slot_reuse_drops_the_overwritten_outcome():
    cur = AECSlidingWindow(3, window=2, shared=True, **P)
    cur.begin([0, 1, 2])  # env 2 takes slot 0 from env 0's still running episode
    assert cur.slot.tolist() == [-1, 1, 0]
    cur.end([0], [True])
    assert cur.window[0].tolist() == [0, 0] and cur.success_count[0] == 1
    cur.begin([0])  # both slots held: movingSR keeps its value, no division by zero
    assert cur.success_rate()[0] == 0.0 and cur.epsilon[0] == 0.1
    assert cur.slot.tolist() == [1, -1, 0]  # env 0 now takes slot 1 from env 1
    cur.end([2, 1], [False, True])
    assert cur.window[0].tolist() == [0, 0]  # env 1's success is dropped: its slot was re-issued
    cur.end([0], [True])
    assert cur.window[0].tolist() == [0, 1]
    assert cur.success_count[0] == 3 and cur.finished_count[0] == 4  # cumulative counts keep all


def test_abandoned_episode_counts_as_failure():
    cur = AEC(1, **P)
    cur.begin([0])
    cur.begin([0])  # previous episode never ended
    assert cur.finished_count[0] == 1 and cur.success_count[0] == 0 and cur.success_rate()[0] == 0.0


# ---------------------------------------------------------------- fixed, clipping, checkpoints
def test_fixed_never_moves():
    cur = FixedCurriculum(3, **dict(P, epsilon0=0.37))
    for _ in range(20):
        assert np.all(cur.begin([0, 1, 2]) == 0.37)
        cur.end([0, 1, 2], [True, True, False])
    assert np.allclose(cur.success_rate(), [1.0, 1.0, 0.0])


@pytest.mark.parametrize("kind", ["aec", "aec-sw"])
def test_clipping_never_leaves_bounds(kind):
    rng = np.random.default_rng(2)
    for params in (dict(P, delta=0.3, epsilon_min=0.2, epsilon_max=0.7, epsilon0=0.2),
                   dict(P, delta=1.0, epsilon_min=0.0, epsilon_max=1.0, epsilon0=0.5, sr_high=0.5, sr_low=0.5)):
        cur = AEC(3, **params) if kind == "aec" else AECSlidingWindow(3, window=3, **params)
        seen = [cur.begin([0, 1, 2])]
        for t in range(200):
            cur.end([0, 1, 2], rng.random(3) < (0.9 if (t // 40) % 2 == 0 else 0.1))
            seen.append(cur.begin([0, 1, 2]))
        seen = np.array(seen)
        assert seen.min() >= params["epsilon_min"] and seen.max() <= params["epsilon_max"]
        assert np.isclose(seen.max(), params["epsilon_max"]) and np.isclose(seen.min(), params["epsilon_min"])


@pytest.mark.parametrize("make", [lambda: AEC(3, **P), lambda: AECSlidingWindow(3, window=5, **P),
                                  lambda: AECSlidingWindow(3, window=2, shared=True, **P), lambda: FixedCurriculum(3, **P)])
def test_state_dict_round_trip_continues_identically(make):
    torch = pytest.importorskip("torch")

    rng = np.random.default_rng(3)
    a = make()
    a.begin([0, 1, 2])
    for _ in range(40):
        done = np.flatnonzero(rng.random(3) < 0.6)
        a.end(done, rng.random(done.size) < 0.8)
        a.begin(done)
    sd = a.state_dict()
    buf = io.BytesIO()
    torch.save({"curriculum": sd}, buf)
    buf.seek(0)
    loaded = torch.load(buf, weights_only=True)["curriculum"]  # plain Python values only
    b = make()
    b.load_state_dict(loaded)
    assert b.state_dict() == sd
    for _ in range(60):
        done = np.flatnonzero(rng.random(3) < 0.6)
        ok = rng.random(done.size) < 0.5
        a.end(done, ok); b.end(done, ok)
        assert np.array_equal(a.begin(done), b.begin(done))
        assert np.array_equal(a.success_rate(), b.success_rate())
    assert a.state_dict() == b.state_dict()
    with pytest.raises(ValueError, match="n_envs"):
        AEC(4, **P).load_state_dict(AEC(3, **P).state_dict())
    with pytest.raises(ValueError, match="kind"):
        FixedCurriculum(3, **P).load_state_dict(AEC(3, **P).state_dict())


def test_state_dict_is_a_copy():
    cur = AEC(2, **P)
    sd = cur.state_dict()
    cur.begin([0, 1])
    assert sd["episode_count"] == [0, 0]
    fresh = AEC(2, **P)
    fresh.load_state_dict(copy.deepcopy(cur.state_dict()))
    fresh.end([0, 1], [True, True])
    assert cur.success_count.tolist() == [0, 0]


# ---------------------------------------------------------------- env protocol
class FakeEnv:
    def __init__(self, E):
        self.E = E
        self.epsilon = np.full(E, -1.0)
        self.episode_end_callbacks = []
        self.started = []  # epsilon of each (env, episode) when it starts

    def set_epsilon(self, value, env_ids=None):
        v = np.asarray(value, dtype=np.float64)
        assert np.all((v >= 0) & (v <= 1))
        self.epsilon[slice(None) if env_ids is None else np.asarray(env_ids)] = v

    def reset(self):
        self.started += [(e, self.epsilon[e]) for e in range(self.E)]

    def finish(self, ids, successes):  # like CTSVecEnv.step: callbacks before the next episodes start
        ids = np.asarray(ids, dtype=np.int64)
        for cb in self.episode_end_callbacks:
            cb(ids, np.asarray(successes, dtype=bool))
        self.started += [(int(e), self.epsilon[e]) for e in ids]


def test_attach_drives_env_epsilon():
    env = FakeEnv(2)
    cur = AEC(2, **P)
    cb = cur.attach(env)
    assert env.episode_end_callbacks == [cb] and env.epsilon.tolist() == [0.1, 0.1]
    env.reset()
    seq0 = [True] * 6 + [False] * 10
    for ok in seq0:
        env.finish([0, 1], [ok, False])
    eps0 = [eps for e, eps in env.started if e == 0]
    assert np.array_equal(eps0, ref_aec(seq0 + [False]))
    assert all(eps == 0.1 for e, eps in env.started if e == 1)
    assert np.array_equal(env.epsilon, cur.epsilon)
    with pytest.raises(ValueError, match="environments"):
        AEC(3, **P).attach(FakeEnv(2))


# ---------------------------------------------------------------- validation and factory
def test_input_validation():
    cur = AECSlidingWindow(3, window=5, **P)
    with pytest.raises(IndexError, match=r"\[0, 2\]"):
        cur.begin([3])
    with pytest.raises(IndexError, match=r"\[0, 2\]"):
        cur.begin([-1])
    cur.begin([0, 1])
    with pytest.raises(ValueError, match="successes"):
        cur.end([0, 1], [True])
    with pytest.raises(IndexError):
        cur.end([7], [True])
    with pytest.raises(RuntimeError, match="running"):
        cur.end([2], [True])
    with pytest.raises(TypeError):
        cur.begin([0.5])
    assert cur.begin([]).shape == (0,)
    cur.end(np.array([], dtype=np.int64), [])
    with pytest.raises(ValueError):
        AEC(0)
    with pytest.raises(ValueError):
        AECSlidingWindow(1, window=0)


def test_make_curriculum_picks_class_from_config():
    c = make_curriculum(CurriculumConfig(kind="aec"), 18)
    assert type(c) is AEC and c.E == 18 and not c.shared and c.epsilon.tolist() == [0.1] * 18
    c = make_curriculum(CurriculumConfig(kind="aec-sw", window=7, shared=True, delta=0.2, sr_high=0.9), 4)
    assert type(c) is AECSlidingWindow and c.wl == 7 and c.shared and c.delta == 0.2 and c.sr_high == 0.9
    assert c.window.shape == (1, 7)
    c = make_curriculum(CurriculumConfig(kind="fixed", epsilon0=0.5), 2)
    assert type(c) is FixedCurriculum and c.epsilon.tolist() == [0.5, 0.5]
    assert isinstance(make_curriculum(None, 1), Curriculum)


@pytest.mark.parametrize("epsilon0", [0.1, 0.5, 0.9])
@pytest.mark.parametrize("kind", ["aec", "aec-sw"])
def test_the_tdl_converges_where_the_success_rate_is_in_the_band(kind, epsilon0):
    """Theorem "Convergence Analysis": with a success rate that falls with the TDL (sr = k / eps + c,
    the proof's model) AEC's TDL settles at one eps* from any eps0, with sr(eps*) in [sr_l, sr_h].
    AEC-SW's window of recent episodes keeps moving it, but it stays where sr is in the band."""
    rng = np.random.default_rng(0)

    def sr(e):
        return min(1.0, 0.25 / e + 0.2)  # in (0.40, 0.85) for eps in (0.38, 1.25)

    cur = AEC(1, epsilon0=epsilon0) if kind == "aec" else AECSlidingWindow(1, epsilon0=epsilon0, window=100)
    eps = []
    for _ in range(20000):
        e = float(cur.begin([0])[0])
        eps.append(e)
        cur.end([0], [rng.random() < sr(e)])
    tail = np.array(eps[-5000:])
    in_band = np.mean([0.40 <= sr(e) <= 0.85 for e in tail])
    if kind == "aec":
        assert np.ptp(tail) == 0.0 and in_band == 1.0, (tail.min(), tail.max())  # settled, in the band
    else:
        assert in_band >= 0.9, in_band
