"""The scripted search teacher: its planner's pieces by hand, and that it finds targets in the room."""

import numpy as np
import pytest

import acemsl
from acemsl.teacher import SearchTeacher, _NextVoxel, distance_field, distance_fields, segments_hit_boxes


def test_distance_field_goes_around_a_wall():
    free = np.ones((7, 7, 1), dtype=bool)
    free[3, 0:6, 0] = False  # a wall with a gap at y = 6
    d = distance_field(free, (0, 0, 0))
    assert d[0, 0, 0] == 0.0
    assert d[2, 0, 0] == pytest.approx(2.0)
    assert np.isinf(d[3, 0, 0])
    # (6, 0) lies behind the wall: through the gap at (3, 6), each leg 3 diagonal and 3 straight moves
    leg = 3 * np.sqrt(2) + 3
    assert d[3, 6, 0] == pytest.approx(leg)
    assert d[6, 0, 0] == pytest.approx(2 * leg)
    closed = free.copy()
    closed[3, 6, 0] = False
    assert np.isinf(distance_field(closed, (0, 0, 0))[6, 0, 0])
    with pytest.raises(ValueError, match="goal voxel"):
        distance_field(closed, (3, 6, 0))


def test_next_voxel_steps_down_the_distance_field():
    """Every pointer leads to the neighbour with the least (path so far + field), ties to the first
    move in itertools.product order, the goal and cut-off voxels to themselves: checked by hand in
    pure Python on a small grid with walls, for two goals asked in any order."""
    import itertools

    rng = np.random.default_rng(3)
    free = rng.random((6, 5, 4)) > 0.3
    free[0, 0, 0] = free[5, 4, 3] = True
    fields = distance_fields(free, [(0, 0, 0), (5, 4, 3)])
    nv = _NextVoxel(fields)
    X, Y, Z = free.shape
    moves = [o for o in itertools.product((-1, 0, 1), repeat=3) if o != (0, 0, 0)]
    goals, flats, expect = [], [], []
    for g in (1, 0):
        for i, j, k in itertools.product(range(X), range(Y), range(Z)):
            here = (i * Y + j) * Z + k
            best, out = np.inf, here
            if fields[g, i, j, k] != 0:
                for a, b, c in moves:
                    n = (i + a, j + b, k + c)
                    if all(0 <= n[d] < free.shape[d] for d in range(3)):
                        cand = fields[(g, *n)] + np.sqrt(a * a + b * b + c * c)
                        if cand < best - 1e-9:
                            best, out = cand, (n[0] * Y + n[1]) * Z + n[2]
            goals.append(g), flats.append(here), expect.append(out)
    got = nv[np.array(goals), np.array(flats)]
    assert got.tolist() == expect
    # following the pointers from a voxel that reaches the goal gets there in the field's length
    start = np.ravel_multi_index(tuple(np.argwhere(np.isfinite(fields[0]) & (fields[0] > 3))[0]), free.shape)
    at, length = start, 0.0
    for _ in range(50):
        nxt = int(nv[0, at])
        if nxt == at:
            break
        length += float(np.linalg.norm(np.subtract(np.unravel_index(nxt, free.shape), np.unravel_index(at, free.shape))))
        at = nxt
    assert at == 0 and length == pytest.approx(fields[(0, *np.unravel_index(start, free.shape))])


def test_segments_hit_boxes():
    centers = np.array([[0.0, 0.0, 0.5]])
    halves = np.array([[0.5, 0.1, 0.5]])
    p0 = np.array([[0.0, -1.0, 0.5], [0.0, -1.0, 0.5], [2.0, -1.0, 0.5], [0.0, -1.0, 0.5]])
    p1 = np.array([[0.0, 1.0, 0.5], [0.0, -0.2, 0.5], [2.0, 1.0, 0.5], [0.0, 1.0, 1.2]])
    hit = segments_hit_boxes(p0, p1, centers, halves, np.zeros(1))
    assert hit.tolist() == [True, False, False, True]
    # turned by 90 degrees the box is 0.2 m wide in x and 1 m long in y: the segment at x = 0.3 misses it
    hit = segments_hit_boxes(np.array([[0.3, -1.0, 0.5]]), np.array([[0.3, 1.0, 0.5]]), centers, halves, np.array([np.pi / 2]))
    assert hit.tolist() == [False]


@pytest.fixture(scope="module")
def teacher_env():
    env = acemsl.make_env({"sim": {"n_envs": 6, "n_drones": 2, "image_size": 16}, "t_max": 400, "epsilon": 0.0}, seed=4)
    env.reset(seed=4)
    teacher = SearchTeacher(env, voxel=0.1, margin=0.03)  # a coarse grid: seconds, not half a minute
    yield env, teacher
    env.close()


def _fly(env, teacher, episodes):
    out = []
    while len(out) < episodes:
        obs, r, te, tr, info = env.step(teacher.act())
        teacher.observe_step(te, tr, info)
        out += info["episodes"]
    return out[:episodes]


@pytest.mark.slow
def test_teacher_routes_and_plain_targets(teacher_env):
    env, teacher = teacher_env
    # every drone's route passes through B first, visits every reachable spot once, and comes back
    K = len(teacher.spot_numbers)
    assert K + len(teacher.skipped) == len(env.world.layout.hidden)
    for n, route in enumerate(teacher.routes):
        assert route[0] == n and route[-1] == n
        assert sorted(route[1:-1]) == list(range(env.N, env.N + K))
    assert np.all(np.linalg.norm(teacher.goal_points[env.N:] - teacher.spot_centres, axis=1) < env.cfg.reach_distance - 0.05)
    env.set_epsilon(0.0)
    env.reset(seed=5)
    teacher.reset_envs(np.arange(env.E))
    eps = _fly(env, teacher, 12)
    assert sum(e["success"] for e in eps) >= 11
    assert np.mean([e["ttr_steps"] for e in eps if e["success"]]) < 80


@pytest.mark.slow
def test_teacher_finds_hidden_targets(teacher_env):
    env, teacher = teacher_env
    env.set_epsilon(1.0)
    env.reset(seed=6)
    teacher.reset_envs(np.arange(env.E))
    eps = _fly(env, teacher, 12)
    reachable = [e for e in eps if e["spot"] in set(teacher.spot_numbers.tolist())]
    assert len(reachable) >= 6
    assert sum(e["success"] for e in reachable) >= len(reachable) - 2


@pytest.mark.slow
def test_teammate_clearance_pushes_close_drones_apart(teacher_env):
    env, teacher = teacher_env
    env.reset(seed=7)
    pos = np.zeros((env.E, 2, 3))
    pos[:, :, 2] = 1.0
    pos[:, 1, 0] = np.linspace(0.1, 0.9, env.E)  # drone 1 at 0.1 ... 0.9 m ahead of drone 0 in x
    try:
        assert not teacher._away_from_teammates(pos).any()  # clearance 0: off
        teacher.teammate_clearance = 0.6
        push = teacher._away_from_teammates(pos)
    finally:
        teacher.teammate_clearance = 0.0
    want = np.clip(1.0 - pos[:, 1, 0] / 0.6, 0.0, None) * teacher.speed
    np.testing.assert_allclose(push[:, 1, 0], want)
    np.testing.assert_allclose(push[:, 0, 0], -want)
    assert not push[..., 1:].any()


@pytest.mark.slow
def test_a_faster_teacher_reaches_plain_targets_sooner(teacher_env):
    env, teacher = teacher_env
    env.set_epsilon(0.0)
    ttr = {}
    try:
        for speed, lookahead, clearance in ((0.6, 6, 0.0), (1.0, 12, 0.6)):
            teacher.speed, teacher.lookahead, teacher.teammate_clearance = speed, lookahead, clearance
            env.reset(seed=8)
            teacher.reset_envs(np.arange(env.E))
            eps = _fly(env, teacher, 12)
            assert sum(e["success"] for e in eps) >= 11, speed
            ttr[speed] = np.mean([e["ttr_steps"] for e in eps if e["success"]])
    finally:  # the module's teacher goes back to its defaults for the other tests
        teacher.speed, teacher.lookahead, teacher.teammate_clearance = 0.6, 6, 0.0
    assert ttr[1.0] < 0.8 * ttr[0.6], ttr


def test_the_teacher_of_a_layout_pool_flies_each_environment_by_its_own_rooms_map():
    """In a world of several layouts, the teacher's action in each environment is the one the
    teacher of that layout alone gives in the same state."""
    from acemsl.config import EnvConfig, validate
    from acemsl.env.cts import CTSVecEnv

    def env_of(E, **sim):
        cfg = validate(EnvConfig, {"sim": {"n_envs": E, "n_drones": 2, "image_size": 32, **sim}, "epsilon": 1.0})
        return CTSVecEnv(cfg, seed=0)

    pool = env_of(4, layout_pool=[3, 5])
    pool.reset(seed=1)
    teacher = SearchTeacher(pool, voxel=0.1)
    assert len(teacher.maps) == 3
    for _ in range(15):
        _, _, te, tr, info = pool.step(teacher.act())
        teacher.observe_step(te, tr, info)
    w = pool.world
    step_i, diverted = teacher.step_i.copy(), teacher.diverted.copy()
    acts = teacher.act()
    assert len(set(w.layout_seeds.tolist())) > 1
    for e in range(4):
        one = env_of(1, layout_seed=int(w.layout_seeds[e]))
        one.reset(seed=0)
        ow = one.world
        ow.set_target(0, w.target_pos[e], float(w.target_yaw[e]), float(w.target_edge[e]), int(w.target_spot[e]))
        ow.place_drones(w.dynamics.pos[e][None], w.dynamics.yaw[e][None], [0])
        ow.active[0] = w.active[e]
        ow._sync([0])
        alone = SearchTeacher(one, voxel=0.1)
        alone.step_i[0], alone.diverted[0] = step_i[e], diverted[e]
        np.testing.assert_allclose(alone.act()[0], acts[e], atol=1e-6)
        one.close()
    pool.close()


@pytest.mark.slow
def test_the_sweep_route_is_the_rooms_grid_in_every_room_and_finds_hidden_targets():
    """route="sweep": every drone's route is the same lawnmower through the room's grid in every
    layout (a viewpoint moves only where furniture stands on it), and it finds the hidden targets of
    a room whose hiding places it was never told about."""
    rooms = {}
    for seed in (1003, 1005):
        env = acemsl.make_env({"sim": {"n_envs": 6, "n_drones": 2, "image_size": 16, "layout_seed": seed},
                               "t_max": 1000, "epsilon": 1.0}, seed=seed)
        env.reset(seed=seed)
        rooms[seed] = (env, SearchTeacher(env, voxel=0.1, margin=0.03, route="sweep"))
    env, teacher = rooms[1003]
    nominal = teacher._sweep_points(env.world.layout)
    assert nominal.shape == (32, 3)  # 4 x 4 points at 1.25 m, two heights
    step = np.abs(np.diff(nominal, axis=0))
    # the lawnmower moves one grid step in x or y, or changes height, at every step
    assert np.all((np.isclose(step, [1.25, 0, 0]) | np.isclose(step, [0, 1.25, 0]) | np.isclose(step, [0, 0, 0.8])).all(1)
                  | np.isclose(step[:, :2], 0).all(1))
    N, K = env.N, len(teacher.spot_numbers)
    for n, route in enumerate(teacher.routes):
        assert route[0] == n and route[-1] == n
        assert sorted(route[1:-1]) == list(range(N + K, N + K + len(nominal)))
        own = nominal[route[1:1 + len(nominal) // 2] - N - K]
        assert np.all(np.sign(own[:, 1]) == np.sign(own[0, 1]))  # its own half of the room first
    other_env, other = rooms[1005]
    a = teacher.goal_points[N + K:]
    b = other.goal_points[N + len(other.spot_numbers):]
    moved = (np.linalg.norm(a - nominal, axis=1) > 0.15) | (np.linalg.norm(b - nominal, axis=1) > 0.15)
    assert moved.sum() < len(nominal) // 2
    np.testing.assert_allclose(a[~moved], b[~moved], atol=0.1 + 1e-9)  # the same point, up to a voxel's tie
    teacher.reset_envs(np.arange(env.E))
    eps = _fly(env, teacher, 12)
    assert all(e["spot"] > 0 for e in eps)
    assert sum(e["success"] for e in eps) >= 10, [(e["spot"], e["success"]) for e in eps]
    for e, _ in rooms.values():
        e.close()


def test_the_teachers_route_is_checked():
    from acemsl.config import CloneConfig, ConfigError, TeacherConfig, validate

    with pytest.raises(ConfigError, match="imitate.route"):
        CloneConfig(route="frontier")
    with pytest.raises(ConfigError, match="imitate.spin"):
        CloneConfig(route="sweep", spin=2.0)
    with pytest.raises(Exception, match="route"):
        validate(TeacherConfig, {"weight": 1.0, "route": "frontier"})
    env = acemsl.make_env({"sim": {"n_envs": 1, "n_drones": 1, "image_size": 16}}, seed=0)
    with pytest.raises(ValueError, match="teacher route"):
        SearchTeacher(env, route="frontier")
    env.close()
