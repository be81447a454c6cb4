"""The engine's LunarLander steps exactly as Gymnasium's: every observation, reward and
ending of landings, crashes, time-outs and unseeded resets, bit for bit."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import basil_gp as bg
from basil_gp.engine.generic import engine_env

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("Box2D") is None,
    reason='needs the box2d extra: pip install "basil-gp[box2d]"',
)


def _pair(max_steps=None, **env_kwargs):
    import gymnasium as gym

    spec = bg.get_task("LunarLander-v3", env_kwargs=env_kwargs or None)
    fast = engine_env(spec, max_steps)
    limit = {} if max_steps is None else {"max_episode_steps": max_steps}
    return gym.make("LunarLander-v3", **env_kwargs, **limit), fast


def _same(a, b) -> bool:
    obs_a, reward_a, *end_a = a[:4]
    obs_b, reward_b, *end_b = b[:4]
    return (obs_a.tobytes() == obs_b.tobytes() and obs_a.dtype == obs_b.dtype
            and np.float64(reward_a).tobytes() == np.float64(reward_b).tobytes()
            and end_a == end_b)


def _play(ref, fast, seeds, choose, *, seeded=True) -> dict[str, int]:
    """Step both envs with the same actions; count the endings and the steps."""
    seen = {"landed": 0, "crashed": 0, "timed out": 0, "steps": 0}
    for seed in seeds:
        rng = np.random.default_rng(seed)
        a = ref.reset(seed=seed if seeded else None)
        b = fast.reset(seed=seed if seeded else None)
        assert a[0].tobytes() == b[0].tobytes()
        obs = a[0]
        while True:
            action = choose(rng, obs)
            step_a, step_b = ref.step(action), fast.step(action)
            assert _same(step_a, step_b), (seed, seen["steps"])
            seen["steps"] += 1
            obs, reward, terminated, truncated = step_a[:4]
            if terminated or truncated:
                seen["timed out" if truncated else "landed" if reward == 100 else "crashed"] += 1
                break
    return seen


def _heuristic(env, obs) -> int:
    from gymnasium.envs.box2d.lunar_lander import heuristic

    return int(heuristic(env.unwrapped, obs))


def test_the_engine_makes_its_lander_copies_fast_and_with_the_task_time_limit():
    _, fast = _pair()
    assert type(fast.unwrapped).__name__ == "FastLunarLander"
    assert fast.spec.max_episode_steps == 1000
    assert engine_env(bg.get_task("LunarLander-v3"), 50).spec.max_episode_steps == 50
    assert type(engine_env(bg.get_task("CartPole-v1"), None).unwrapped).__name__ == "CartPoleEnv"


def test_landings_crashes_and_random_actions_are_gymnasium_s_bit_for_bit():
    ref, fast = _pair()

    def choose(rng, obs):  # Gymnasium's heuristic lander, now and then another action
        return int(rng.integers(4)) if rng.random() < 0.2 else _heuristic(ref, obs)

    seen = _play(ref, fast, range(40), choose)
    assert seen["landed"] >= 10 and seen["crashed"] >= 5, seen
    seen = _play(ref, fast, range(40, 60), lambda rng, obs: rng.integers(4))  # np.int64
    assert seen["crashed"] >= 10, seen


def test_time_outs_and_unseeded_resets_continue_gymnasium_s_random_stream():
    ref, fast = _pair(max_steps=300)  # a hover runs to the time limit

    def hover(rng, obs):  # the heuristic's attitude control, the main engine below 0.5
        return 2 if obs[1] < 0.5 and obs[3] < 0.05 else _heuristic(ref, obs)

    seen = _play(ref, fast, [5, 6], hover)
    assert seen["timed out"] == 2, seen
    # after a time-out the block of draws is part used: an unseeded reset must still
    # make the terrain and the push Gymnasium's would
    seen = _play(ref, fast, [7, 8, 9], lambda rng, obs: _heuristic(ref, obs), seeded=False)
    assert seen["landed"] + seen["crashed"] + seen["timed out"] == 3, seen


def test_a_continuous_or_windy_lander_takes_gymnasium_s_own_step():
    import gymnasium as gym

    from basil_gp.engine.fast_lander import FastLunarLander

    for kwargs in ({"enable_wind": True}, {"continuous": True}):
        ref = gym.make("LunarLander-v3", **kwargs).unwrapped
        fast = FastLunarLander(**kwargs)
        a, b = ref.reset(seed=3), fast.reset(seed=3)
        assert a[0].tobytes() == b[0].tobytes()
        action = np.array([0.6, -0.8], np.float32) if kwargs.get("continuous") else 2
        for _ in range(30):
            assert _same(ref.step(action), fast.step(action))


def test_the_copy_is_used_only_while_gymnasium_s_step_is_the_code_it_copies():
    from gymnasium.envs.box2d.lunar_lander import LunarLander

    from basil_gp.engine import fast_lander

    assert fast_lander.copied()
    assert fast_lander.step_digest(LunarLander) == fast_lander.STEP_DIGEST

    class Changed(LunarLander):
        def step(self, action):
            return super().step(3 - action)

    assert fast_lander.step_digest(Changed) != fast_lander.STEP_DIGEST
