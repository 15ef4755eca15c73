"""Tests of lavp_bench.rl.env: Gymnasium contract, every case of eq. (20), truncation, instance
switching, the vector env against the scalar env, and the exact cost-to-go."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lavp_bench.model.grid import MOVES, SQRT2
from lavp_bench.model.instance import parse_instance
from lavp_bench.model.route import check_route
from lavp_bench.rl.env import (
    ENV_ID,
    LAVPEnv,
    VectorLAVPEnv,
    cost_to_go,
    exact_optimum,
    paper_instance,
    register_envs,
    start_code,
)

UP, DOWN, LEFT, RIGHT, TL, TR, BL, BR = range(8)
P = 10.0


def make(rows, users, start=(0, 0), car_park=None, corner_cutting=True, name="t"):
    rows = [rows] * rows if isinstance(rows, int) else rows
    rows = ["." * r if isinstance(r, int) else r for r in rows]
    car_park = car_park or (len(rows) - 1, len(rows[0]) - 1)
    return parse_instance({"format": "lavp-instance/1", "name": name, "grid": {"cells": rows},
                           "corner_cutting": corner_cutting, "start": list(start), "car_park": list(car_park),
                           "users": [{"pickup": list(p), "dropoff": list(d)} for p, d in users]})


def test_registered_and_default_is_fig5a():
    register_envs()
    register_envs()  # idempotent
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=1)
    inst = env.unwrapped.instance
    assert inst.shape == (20, 20) and not inst.blocked.any()
    assert inst.start == (0, 0) and inst.car_park == (19, 19)
    assert [u.pickup for u in inst.users] == [(3, 4), (7, 9), (10, 5)]
    assert [u.dropoff for u in inst.users] == [(14, 7), (17, 16), (15, 12)]
    assert obs.shape == (19,) and obs.dtype == np.float32
    assert np.allclose(obs[2:4], [3 / 19, 4 / 19])
    assert info["action_mask"].tolist() == [False, True, False, True, False, False, False, True]


def test_check_env_and_make_with_instance(tmp_path):
    register_envs()
    check_env(gym.make(ENV_ID).unwrapped)
    inst = make(5, [((0, 4), (4, 0))])
    path = inst.save(tmp_path / "i.json")
    register_envs()
    for arg in (inst, str(path)):
        env = gym.make(ENV_ID, instance=arg)
        check_env(env.unwrapped)
        assert env.unwrapped.instance.content_hash == inst.content_hash


# grid: 4x4, obstacle at (1, 2); user 1 P (0, 2) D (2, 2); user 2 P (2, 2) D (3, 0); CP (3, 3).
WALLS = ["....", "..#.", "....", "...."]
CASE_USERS = [((0, 2), (2, 2)), ((2, 2), (3, 0))]


def _run(actions, *, rows=WALLS, users=CASE_USERS, start=(0, 0), car_park=(3, 3), **kw):
    env = LAVPEnv(make(rows, users, start=start, car_park=car_park), **kw)
    env.reset(seed=0)
    out = [env.step(a) for a in actions]
    return env, out


@pytest.mark.parametrize("name, actions, rewards, last_cell, terminated", [
    ("off the grid (up from row 0)", [UP], [-P], (0, 0), False),
    ("off the grid (left, diagonal)", [LEFT, BL], [-P, -P], (0, 0), False),
    ("onto an obstacle", [RIGHT, BR], [-1, -P], (0, 1), False),
    ("plain straight step", [DOWN], [-1], (1, 0), False),
    ("plain diagonal step", [BR], [-SQRT2], (1, 1), False),
    ("first pick-up", [RIGHT, RIGHT], [-1, 2 * P], (0, 2), False),
    ("pick-up again: no bonus", [RIGHT, RIGHT, LEFT, RIGHT], [-1, 2 * P, -1, -1], (0, 2), False),
    ("drop-off before pick-up: no bonus", [DOWN, DOWN, DOWN], [-1, -1, -1], (3, 0), False),
    ("first drop-off after pick-up, D1 == P2 on one visit", [RIGHT, RIGHT, RIGHT, DOWN, BL],
     [-1, 2 * P, -1, -1, 4 * P + 2 * P], (2, 2), False),
    ("CP with someone unserved", [BR, BR, BR], [-SQRT2, 2 * P, -SQRT2], (3, 3), False),
    ("CP with all served", [RIGHT, RIGHT, RIGHT, DOWN, BL, BL, LEFT, RIGHT, RIGHT, RIGHT],
     [-1, 2 * P, -1, -1, 6 * P, -SQRT2, 4 * P, -1, -1, 10 * P], (3, 3), True),
])
def test_eq20_cases(name, actions, rewards, last_cell, terminated):
    env, out = _run(actions)
    assert [r for _, r, *_ in out] == pytest.approx(rewards), name
    assert env.cell == last_cell
    assert out[-1][2] is terminated
    assert not any(o[3] for o in out)


def test_d1_p2_same_visit_events_and_status():
    env, out = _run([RIGHT, RIGHT, RIGHT, DOWN, BL])
    assert out[-1][4]["events"] == ["D1", "P2"]
    assert env.status == [2, 1]
    assert out[-1][4]["status"].tolist() == [2, 1]


def test_charge_bonus_steps_option():
    _, out = _run([RIGHT, RIGHT, RIGHT, DOWN, BL], charge_bonus_steps=True)
    assert [r for _, r, *_ in out] == pytest.approx([-1, 2 * P - 1, -1, -1, 6 * P - SQRT2])


def test_corner_cutting_false_blocks_diagonal():
    rows = ["...", ".#.", "..."]
    inst_cc = make(rows, [((0, 2), (2, 0))], corner_cutting=True)
    inst_no = make(rows, [((0, 2), (2, 0))], corner_cutting=False)
    # from (0, 1) BOTTOM-RIGHT to (1, 2) squeezes past the obstacle (1, 1)
    for inst, legal in ((inst_cc, True), (inst_no, False)):
        env = LAVPEnv(inst)
        env.reset()
        env.step(RIGHT)
        _, r, *_ = env.step(BR)
        assert (r == -P) is (not legal)
        assert (env.cell == (1, 2)) is legal


def test_start_cell_counts_at_t0():
    env = LAVPEnv(make(4, [((0, 0), (0, 2))]))
    obs, info = env.reset()
    assert env.status == [1] and info["status"].tolist() == [1]
    assert obs[-1] == pytest.approx(0.5)
    _, r, *_ = env.step(RIGHT)
    assert r == -1  # no pick-up bonus later: it happened at t=0
    _, r, *_ = env.step(RIGHT)
    assert r == 4 * P


def test_truncation_and_distance():
    env = LAVPEnv(make(4, [((0, 3), (3, 0))]), t_max=3)
    env.reset()
    outs = [env.step(a) for a in (RIGHT, BR, UP)]
    assert [o[3] for o in outs] == [False, False, True]
    assert not any(o[2] for o in outs)
    assert outs[-1][4]["distance"] == pytest.approx(1 + SQRT2 + 1)
    assert outs[-1][4]["t"] == 3


def test_reset_switches_instance():
    env = LAVPEnv()
    b = paper_instance("b")
    obs, _ = env.reset(options={"instance": b})
    assert env.instance is b
    assert np.allclose(obs[2:4], [0, 6 / 19])
    obs2, _ = env.reset()
    assert env.instance is b and np.array_equal(obs, obs2)
    with pytest.raises(ValueError, match="users"):
        env.reset(options={"instance": make(20, [((0, 1), (1, 1))] * 4)})
    padded = LAVPEnv(make(5, [((0, 4), (4, 0))]), max_users=3)
    obs, _ = padded.reset()
    assert obs.shape == (19,) and obs[-2:].tolist() == [1.0, 1.0]  # dummy users count as served


def _lockstep(instances, n_steps, seed, **kw):
    rng = np.random.default_rng(seed)
    B = len(instances)
    vec = VectorLAVPEnv(instances, B, resample=False, autoreset_mode="same_step", **kw)
    scal = [LAVPEnv(i, max_users=max(j.n_users for j in instances), **kw) for i in instances]
    vobs, vinfo = vec.reset(seed=seed)
    sobs = [e.reset()[0] for e in scal]
    assert np.allclose(vobs, np.stack(sobs))
    for _ in range(n_steps):
        acts = rng.integers(8, size=B)
        vobs, vr, vte, vtr, vinfo = vec.step(acts)
        for b, e in enumerate(scal):
            o, r, te, tr, info = e.step(acts[b])
            assert vr[b] == pytest.approx(r) and vte[b] == te and vtr[b] == tr
            if te or tr:
                assert np.allclose(vinfo["final_obs"][b], o)
                assert vinfo["final_distance"][b] == pytest.approx(info["distance"])
                o, info = e.reset()
            assert np.allclose(vobs[b], o)
            assert np.array_equal(vinfo["action_mask"][b], info["action_mask"])
            assert vinfo["distance"][b] == pytest.approx(info["distance"])


def test_vector_env_matches_scalar_in_lockstep():
    insts = [make(WALLS, CASE_USERS, car_park=(3, 3)), make(4, [((0, 3), (3, 0))], corner_cutting=False),
             make(["....", ".##.", "....", "...."], [((0, 3), (2, 1)), ((2, 1), (0, 3))], corner_cutting=False)]
    _lockstep(insts, 400, seed=3, t_max=25)
    _lockstep(insts, 200, seed=4, t_max=12, charge_bonus_steps=True)


def test_vector_env_greedy_walk_terminates_and_checks():
    inst = paper_instance("a")
    V = cost_to_go(inst)
    vec = VectorLAVPEnv(inst, 1, t_max=200, charge_bonus_steps=True, autoreset_mode="same_step")
    vec.reset(seed=0)
    walk, ret = [inst.start], 0.0
    from lavp_bench.rl.env import arrival_table, encode_status, legal_moves
    arr, legal = arrival_table(inst), legal_moves(inst)
    for _ in range(200):
        x, y = vec.cell[0]
        code = encode_status(vec.status[0])
        cands = []
        for a, (dx, dy) in enumerate(MOVES):
            if legal[x, y, a]:
                cands.append(((1 if a < 4 else SQRT2) + V[x + dx, y + dy, arr[x + dx, y + dy, code]], a))
        _, r, te, _, info = vec.step([min(cands)[1]])
        ret += r[0]
        walk.append(tuple(info["final_cell"][0]) if te[0] else tuple(vec.cell[0]))
        if te[0]:
            break
    chk = check_route(inst, walk)
    assert chk.valid and chk.distance == pytest.approx(exact_optimum(inst))
    assert info["final_distance"][0] == pytest.approx(chk.distance)
    assert ret == pytest.approx(3 * 2 * P + 3 * 4 * P + 10 * P - chk.distance)  # charged: bonuses - distance


def test_exploring_starts_and_reset_options():
    vec = VectorLAVPEnv(paper_instance("a"), 64, random_start=1.0)
    vec.reset(seed=0)
    assert len({tuple(c) for c in vec.cell}) > 20
    assert not ((vec.cell == 19).all(1) & (vec.status == 2).all(1)).any()
    vec.reset(options={"instance": paper_instance("c")})
    assert vec.table.instances[0].name == "paper-fig5c"


def test_exact_optimum_matches_brute_force():
    import itertools

    for which in "abc":
        inst = paper_instance(which)
        spots = inst.spots
        # octile distance is the exact shortest distance on an empty grid
        d = lambda a, b: max(abs(a[0] - b[0]), abs(a[1] - b[1])) + (SQRT2 - 1) * min(abs(a[0] - b[0]), abs(a[1] - b[1]))  # noqa: E731
        best = math.inf
        for perm in itertools.permutations(range(1, 7)):
            pos = {s: i for i, s in enumerate(perm)}
            if all(pos[n] < pos[n + 3] for n in (1, 2, 3)):
                seq = [0, *perm, 7]
                best = min(best, sum(d(spots[a], spots[b]) for a, b in zip(seq, seq[1:])))
        assert exact_optimum(inst) == pytest.approx(best)
        assert start_code(inst) == 0


def test_render_ansi():
    env = LAVPEnv(render_mode="ansi")
    env.reset()
    text = env.render()
    assert text.splitlines()[0].startswith("A") and "C" in text


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_cost_to_go_matches_exact_layers(corner_cutting):
    from lavp_bench.algorithms.paths import shortest_paths
    from lavp_bench.algorithms.sequencing import solve_sequence_dp

    rows = ["......", "..##..", "..#...", "......", ".##...", "......"]
    inst = make(rows, [((0, 5), (3, 1)), ((3, 1), (2, 5)), ((5, 0), (0, 3))], car_park=(5, 5),
                corner_cutting=corner_cutting)
    cost, _ = solve_sequence_dp(shortest_paths(inst).dist, inst.n_users)
    assert exact_optimum(inst) == pytest.approx(cost)
    for which in "abc":
        fig = paper_instance(which)
        assert exact_optimum(fig) == pytest.approx(solve_sequence_dp(shortest_paths(fig).dist, 3)[0])
