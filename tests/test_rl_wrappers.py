"""Tests of lavp_bench.rl: the masking and shaping wrappers (Gymnasium's env checker, masks never
allow an illegal move, shaping telescopes), SB3's masked DQN acting only legally, the render modes
and ``gym.make_vec`` with the vector entry point and Gymnasium's NEXT_STEP autoreset."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from helpers import make_grid
from hypothesis import given, settings
from hypothesis import strategies as st

from lavp_bench.model.grid import MOVES, is_legal_move
from lavp_bench.rl.env import ENV_ID, LAVPEnv, VectorLAVPEnv, paper_instance
from lavp_bench.rl.render import COLOURS
from lavp_bench.rl.wrappers import MASK_SIZE, ActionMaskWrapper, PotentialShapingWrapper

ROWS = ["....", ".##.", "...#", "...."]


def tiny(corner_cutting: bool = False):
    return make_grid(ROWS, (0, 0), (3, 3), [((0, 3), (3, 0)), ((2, 1), (0, 2))], corner_cutting=corner_cutting)


def test_wrappers_pass_the_env_checker():
    check_env(ActionMaskWrapper(LAVPEnv(tiny()), in_observation=True), skip_render_check=True)
    check_env(PotentialShapingWrapper(LAVPEnv(tiny())), skip_render_check=True)
    check_env(ActionMaskWrapper(PotentialShapingWrapper(LAVPEnv()), in_observation=True), skip_render_check=True)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), corner_cutting=st.booleans())
def test_masked_actions_are_exactly_the_legal_moves(seed, corner_cutting):
    inst = tiny(corner_cutting)
    env = ActionMaskWrapper(LAVPEnv(inst, t_max=40), in_observation=True, illegal="raise")
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    for _ in range(40):
        cell = env.unwrapped.cell
        mask = env.action_masks()
        legal = [is_legal_move(inst.blocked, cell, (cell[0] + dx, cell[1] + dy), corner_cutting) for dx, dy in MOVES]
        assert mask.tolist() == legal and obs[-MASK_SIZE:].tolist() == [float(v) for v in legal]
        for a in np.flatnonzero(~mask):
            with pytest.raises(ValueError, match="illegal"):
                env.step(a)
        obs, reward, term, trunc, info = env.step(rng.choice(np.flatnonzero(mask)))
        assert reward != -env.unwrapped.p  # a masked move is never the invalid-move penalty
        if term or trunc:
            break


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_shaping_telescopes_to_minus_the_first_potential(seed):
    env = PotentialShapingWrapper(LAVPEnv(tiny(), t_max=60, charge_bonus_steps=True), scale=0.5)
    env.reset(seed=seed)
    phi0 = env.potential()
    rng = np.random.default_rng(seed)
    shaped = raw = 0.0
    for _ in range(60):
        _, r, term, trunc, info = env.step(rng.choice(np.flatnonzero(env.unwrapped.action_masks())))
        shaped, raw = shaped + r, raw + info["raw_reward"]
        if term or trunc:
            break
    end = 0.0 if term else env.potential()
    assert shaped == pytest.approx(0.5 * (raw + end - phi0))


def test_sb3_masked_dqn_acts_only_legally():
    pytest.importorskip("stable_baselines3")
    from lavp_bench.rl.sb3_masked import MaskedDQN

    env = ActionMaskWrapper(LAVPEnv(tiny()), in_observation=True, illegal="raise")
    model = MaskedDQN("MlpPolicy", env, learning_starts=20, buffer_size=500, batch_size=8, exploration_initial_eps=1.0,
                      seed=0, device="cpu", policy_kwargs={"net_arch": [8]})
    model.learn(total_timesteps=60)  # illegal="raise": one illegal exploratory or greedy move would fail here
    obs, _ = env.reset(seed=1)
    for deterministic in (True, False):
        for _ in range(20):
            a, _ = model.predict(obs, deterministic=deterministic)
            assert env.action_masks()[int(a)]


def test_render_modes():
    inst = paper_instance("a")
    env = LAVPEnv(inst, render_mode="rgb_array", render_cell_px=4)
    env.reset()
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (80, 80, 3)
    assert tuple(frame[1, 1]) == COLOURS["av"] and tuple(frame[19 * 4 + 1, 19 * 4 + 1]) == COLOURS["car_park"]
    p = inst.users[0].pickup
    assert tuple(frame[p[0] * 4, p[1] * 4]) == COLOURS["pickup"]
    city = LAVPEnv("instances/paper/fig5/fig5a-city.json", render_mode="rgb_array", render_cell_px=2)
    city.reset()
    x, y = np.argwhere(city.instance.blocked)[0]
    assert tuple(city.render()[2 * x, 2 * y]) == COLOURS["obstacle"]
    text = gym.make(ENV_ID, render_mode="ansi")
    text.reset()
    assert text.render().splitlines()[0][0] == "A"
    with pytest.raises(ValueError, match="render_mode"):
        LAVPEnv(render_mode="human")


def test_make_vec_vector_entry_point_next_step_autoreset_matches_sync():
    kw = dict(instance=tiny(), t_max=9)
    vec = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="sync", **kw)
    assert isinstance(vec, VectorLAVPEnv) and vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    o1, _ = vec.reset(seed=0)
    o2, _ = sync.reset(seed=0)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(120):
        acts = rng.integers(8, size=4)
        a, b = vec.step(acts), sync.step(acts)
        for x, y in zip(a[:4], b[:4]):
            assert np.allclose(x, y)
        ends += int((a[2] | a[3]).sum())
    assert ends > 4  # several episodes ended and were reset on the next step


def test_same_step_mode_and_bad_modes():
    vec = VectorLAVPEnv(tiny(), 2, t_max=1, autoreset_mode="same_step")
    vec.reset(seed=0)
    obs, r, term, trunc, info = vec.step([3, 3])
    assert trunc.all() and info["_final_obs"].all() and (vec.t == 0).all()
    with pytest.raises(ValueError, match="autoreset_mode"):
        VectorLAVPEnv(tiny(), 2, autoreset_mode="disabled")
