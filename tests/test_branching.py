"""Action values by replay on Gymnasium's own envs, against brute force, and the
generic path against the native kernels."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

from basil_gp import evaluate, get_task, make_toolbox, parse
from basil_gp.engine import branch_values
from basil_gp.engine.branching import NotDeterministicWarning
from basil_gp.search.algorithms import basil
from basil_gp.search.surrogate import Surrogate


class NoisyWalk(gym.Env):
    """A walker pushed by noise from ``self.np_random`` (seeded by reset): stochastic
    steps, yet deterministic once reset. Reward: minus the distance from 0."""

    def __init__(self, shared_noise: bool = False):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.action_space = gym.spaces.Discrete(3)
        self.shared_noise = shared_noise

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.v = float(self.np_random.uniform(-1, 1)), 0.0
        return np.array([self.x, self.v]), {}

    def step(self, action):
        # shared_noise draws from a generator no reset seeds: not deterministic
        noise = _UNSEEDED.normal() if self.shared_noise else self.np_random.normal()
        self.v = 0.8 * self.v + 0.05 * (int(action) - 1) + 0.02 * noise
        self.x += self.v
        done = abs(self.x) > 3.0
        return np.array([self.x, self.v]), -abs(self.x), done, False, {}


_UNSEEDED = np.random.default_rng()


def noisy_walk():
    return gym.wrappers.TimeLimit(NoisyWalk(), max_episode_steps=40)


def shared_noise_walk():
    return gym.wrappers.TimeLimit(NoisyWalk(shared_noise=True), max_episode_steps=40)


POLICY = parse("if s[0] > 0.2 then 0 elif s[0] < -0.2 then 2 else 1")


def brute_force(policy, make_env, seed: int, step: int, action: int, hold: int) -> float:
    """The return of ``policy`` from ``reset(seed)``, with ``action`` held ``hold`` steps
    from ``step`` on: a plain step loop."""
    env = make_env()
    obs, _ = env.reset(seed=seed)
    total, t, done = 0.0, 0, False
    while not done:
        a = action if step <= t < step + hold else policy.act(obs)
        obs, reward, terminated, truncated, _ = env.step(a)
        total += float(reward)
        done = terminated or truncated
        t += 1
    return total


@pytest.mark.parametrize("hold", [1, 4])
def test_branch_values_by_replay_are_brute_forces_returns(hold):
    task = get_task(noisy_walk)
    data = branch_values(POLICY, task, [0, 1, 2], hold=hold)
    assert data.exact and data.hold == hold
    assert data.returns.shape == (3 * 40, 3)  # no episode ends early: every step branched
    own = np.array([POLICY.act(o) for o in data.obs])
    episode_returns = evaluate(POLICY, task, seeds=[0, 1, 2])[0]
    # the policy's own action is its episode's return, the policy followed, not held
    assert np.array_equal(data.returns[np.arange(len(own)), own], episode_returns[data.episode])
    for n in range(0, len(data.obs), 7):
        for action in range(3):
            expected = brute_force(POLICY, noisy_walk, int(data.episode[n]), int(data.step[n]),
                                   action, 1 if action == own[n] else hold)
            assert data.returns[n, action] == pytest.approx(expected, rel=0, abs=1e-9)


def truncated_return(policy, make_env, seed: int, stop: int) -> float:
    """The return of ``policy``'s own episode over its first ``stop`` steps."""
    env = make_env()
    obs, _ = env.reset(seed=seed)
    total, t, done = 0.0, 0, False
    while not done and t < stop:
        obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
        total += float(reward)
        done = terminated or truncated
        t += 1
    return total


@pytest.mark.parametrize("hold, horizon", [(1, None), (4, None), (4, 6)])
def test_follow_is_the_return_of_following_the_policy_to_where_branches_stop(hold, horizon):
    data = branch_values(POLICY, get_task(noisy_walk), [0, 1], hold=hold, horizon=horizon)
    own = np.array([POLICY.act(o) for o in data.obs])
    assert np.array_equal(data.follow, data.returns[np.arange(len(own)), own])
    for n in range(0, len(data.obs), 5):
        stop = 40 if horizon is None else int(data.step[n]) + hold + horizon
        expected = truncated_return(POLICY, noisy_walk, int(data.episode[n]), stop)
        assert data.follow[n] == pytest.approx(expected, rel=0, abs=1e-9)


def test_with_held_actions_the_baseline_is_the_policy_followed():
    data = branch_values(POLICY, noisy_walk, [0, 1], hold=4, horizon=6)
    s = Surrogate(data, POLICY, lam=0.0)
    assert s.gain(POLICY) == 0.0
    own = np.array([POLICY.act(o) for o in data.obs])
    assert np.array_equal(s.q[np.arange(len(own)), own], data.follow)


def test_long_episodes_are_sampled_and_weighted():
    data = branch_values(POLICY, noisy_walk, [0, 1], max_points=5)
    assert len(data.obs) == 10
    assert data.step[:5].tolist() == [0, 10, 20, 29, 39]
    assert np.allclose(data.weights(), 40 / 5)


def test_an_env_that_is_not_deterministic_once_reset_is_detected():
    with pytest.warns(NotDeterministicWarning, match="not deterministic"):
        data = branch_values(POLICY, shared_noise_walk, [0])
    assert not data.exact


def test_a_deterministic_env_gives_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert branch_values(POLICY, noisy_walk, [3], stride=5).exact


@pytest.mark.parametrize(
    "task, text, stride",
    [
        ("CartPole-v1", "if s[2] > 0.0 then 1 elif s[3] > 0.5 then 1 else 0", 4),
        ("MountainCar-v0", "if s[1] > 0.0 then 2 else 0", 9),
        ("Acrobot-v1", "if s[4] < 0.0 then 2 else 0", 60),
    ],
)
def test_gymnasiums_branches_are_the_native_kernels(task, text, stride):
    policy = parse(text)
    native = branch_values(policy, task, [5, 6], stride=stride)
    generic = branch_values(policy, task, [5, 6], stride=stride, backend="gymnasium")
    assert generic.exact
    for field in ("obs", "returns", "episode", "step"):
        assert np.array_equal(getattr(native, field), getattr(generic, field)), field
    assert np.array_equal(native.weights(), generic.weights())


def test_forced_through_gymnasium_a_native_task_evolves_the_same_archive():
    archives = []
    for backend in ("auto", "gymnasium"):
        tb = make_toolbox("MountainCar-v0", seed=3, backend=backend, episodes=2,
                          confirm=0, validation_episodes=5)
        archive, logbook = basil(tb.population(n=12), tb, ngen=2, cxpb=0.5,
                                 mutpb=0.9, n_elites=4)
        archives.append(
            sorted((cell, str(e), e.fitness.values) for cell, e in archive.items())
        )
    assert archives[0] == archives[1]
