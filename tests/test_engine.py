"""evaluate() equals a plain Gymnasium step loop, exactly, on every path."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import basil_gp.engine as engine
from basil_gp.base.errors import PolicyTaskError, TaskError
from basil_gp.base.tasks import get_task, threshold_sets
from basil_gp.engine import Evaluation, evaluate
from basil_gp.engine.exact import check_exact_math
from basil_gp.engine.generic import rollout_generic
from basil_gp.engine.numba_kernels import jit_ready
from basil_gp.engine.numpy_kernels import native_kernel
from basil_gp.engine.reference import reference_episode, reference_returns
from basil_gp.language.policy import Policy, Predicate, Rule


def policy(rules, fallback):
    return Policy([Rule(tuple(Predicate(*p) for p in preds), a) for preds, a in rules], fallback)


def random_policies(task, n, seed):
    rng = np.random.default_rng(seed)
    spec, sets = get_task(task), threshold_sets(task)
    out = []
    for _ in range(n):
        rules = []
        for _ in range(rng.integers(1, 6)):
            dims = rng.integers(spec.obs_dim, size=rng.integers(1, 4))
            preds = tuple(Predicate(int(d), "<>"[rng.integers(2)], float(rng.choice(sets[d])))
                          for d in dims)
            rules.append(Rule(preds, int(rng.integers(spec.n_actions))))
        out.append(Policy(rules, fallback=int(rng.integers(spec.n_actions))))
    return out


HAND = {
    "CartPole-v1": [
        policy([([(2, ">", -0.02), (3, ">", -0.3)], 1)], 0),  # mostly 500 (truncation)
        policy([([(2, ">", 0.0)], 1)], 0),  # falls after ~40 steps
    ],
    "MountainCar-v0": [
        policy([([(1, ">", 0.0)], 2)], 0),  # reaches the goal
        policy([([(1, ">", 0.0), (0, "<", -0.9)], 2)], 1),  # runs out of time: 200
    ],
    "Acrobot-v1": [
        policy([([(5, ">", 0.0)], 2)], 0),  # swings up
        policy([([(0, "<", 0.5), (4, ">", 0.0)], 0)], 1),  # never does: 500
    ],
}
EPISODES = {"CartPole-v1": 6, "MountainCar-v0": 5, "Acrobot-v1": 3}
BACKENDS = ("numba", "numpy")  # the compiled kernels and the NumPy array kernels


def test_exact_math_holds_on_this_machine():
    assert check_exact_math() == {"pow2": True, "sin": True, "cos": True, "math_cos": True}
    assert jit_ready()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("task", sorted(HAND))
def test_native_equals_gymnasium_hand_written(task, backend):
    assert native_kernel(task) is not None
    seeds = list(range(100, 100 + EPISODES[task]))
    got = evaluate(HAND[task], task, seeds=seeds, details=True, backend=backend)
    want = reference_returns(HAND[task], task, seeds)
    assert np.array_equal(got.returns, want)
    limit = gym.spec(task).max_episode_steps
    # both ends of an episode are covered: termination and truncation
    assert (got.lengths == limit).any() and (got.lengths < limit).any()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("task", sorted(HAND))
def test_a_shorter_time_limit_equals_gymnasiums_time_limit(task, backend):
    limit = {"CartPole-v1": 100, "MountainCar-v0": 150, "Acrobot-v1": 100}[task]
    seeds = list(range(100, 100 + EPISODES[task]))
    got = evaluate(HAND[task], task, seeds=seeds, details=True, backend=backend,
                   max_steps=limit)
    env = gym.make(task, max_episode_steps=limit)
    for i, p in enumerate(HAND[task]):
        for j, s in enumerate(seeds):
            ref = reference_episode(p, env, s)
            assert (got.returns[i, j], got.lengths[i, j]) == (ref.ret, ref.length)
    assert (got.lengths == limit).any() and (got.lengths < limit).any()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("task", sorted(HAND))
def test_native_equals_gymnasium_random_policies_in_detail(task, backend):
    policies = random_policies(task, 12, seed=4)
    seeds = [7, 1_000_003]
    got = evaluate(policies, task, seeds=seeds, details=True, max_batch=5, backend=backend)
    env = gym.make(task)
    for i, p in enumerate(policies):
        counts = np.zeros(len(p) + 1, dtype=np.int64)
        for j, s in enumerate(seeds):
            ref = reference_episode(p, env, s)
            counts += ref.rule_counts
            assert got.returns[i, j] == ref.ret and got.lengths[i, j] == ref.length
            assert np.array_equal(got.state_mean[i, j], ref.state_mean)
            assert np.array_equal(got.state_min[i, j], ref.state_min)
            assert np.array_equal(got.state_max[i, j], ref.state_max)
        assert got.rule_counts[i, : len(p)].tolist() == counts[:-1].tolist()
        assert got.rule_counts[i, -1] == counts[-1]
        assert not got.rule_counts[i, len(p) : -1].any()


@pytest.mark.parametrize("task", sorted(HAND))
def test_compiled_kernels_equal_numpy_kernels(task):
    policies = random_policies(task, 40, seed=11) + HAND[task]
    seeds = list(range(500, 512))
    compiled = evaluate(policies, task, seeds=seeds, details=True, backend="numba")
    arrays = evaluate(policies, task, seeds=seeds, details=True, backend="numpy")
    for name in ("returns", "lengths", "state_mean", "state_min", "state_max", "rule_counts"):
        assert np.array_equal(getattr(compiled, name), getattr(arrays, name)), name


def parents_and_children(task, n_parents, n_children, seed):
    """Random parents, then copies and mutants of them (the search's own operators), and
    each one's parent index (-1 for a parent)."""
    from basil_gp import make_toolbox

    tb = make_toolbox(task, seed=seed)
    rng = np.random.default_rng(seed)
    parents = random_policies(task, n_parents, seed) + HAND[task]
    policies, references = list(parents), [-1] * len(parents)
    for _ in range(n_children):
        j = int(rng.integers(len(parents)))
        child = tb.clone(parents[j])
        if rng.random() < 0.6:
            (child,) = tb.mutate(child)
        policies.append(child)
        references.append(j)
    return policies, references


@pytest.mark.parametrize("backend", ("numba", "gymnasium"))
@pytest.mark.parametrize("task", sorted(HAND))
def test_children_following_their_parents_paths_get_the_same_results(task, backend):
    policies, references = parents_and_children(task, 8, 60, seed=5)
    seeds = list(range(300, 306))
    run = dict(seeds=seeds, details=True, backend=backend)
    plain = evaluate(policies, task, **run)
    shared = evaluate(policies, task, **run, references=references)
    for name in ("returns", "lengths", "state_mean", "state_min", "state_max", "rule_counts"):
        assert np.array_equal(getattr(plain, name), getattr(shared, name)), name
    assert np.array_equal(evaluate(policies, task, seeds=seeds, backend=backend,
                                   references=references), plain.returns)
    # both cases occur: a child's episode that is its parent's, and one that turns away
    child, parent = np.arange(len(references)), np.array(references)
    kids = child[parent >= 0]
    same = (plain.lengths[kids] == plain.lengths[parent[kids]]) & (
        plain.state_mean[kids] == plain.state_mean[parent[kids]]).all(axis=2)
    assert same.any() and not same.all()


@pytest.mark.parametrize("task", sorted(HAND))
def test_a_policy_run_alone_after_another_gets_its_own_returns(task, monkeypatch):
    """A validation follows the last lone policy's paths on the same episodes: one policy
    after another on one episode list and time limit, then on the next, each gets
    exactly what the whole population's run gives it (every kernel, though only
    Acrobot-v1's keeps the paths by default)."""
    from basil_gp.engine import numba_kernels

    monkeypatch.setattr(numba_kernels, "FOLLOW_ALONE", frozenset(numba_kernels.TASK_CODES))
    policies, _ = parents_and_children(task, 4, 16, seed=8)
    engine.starts.forget()
    n = numba_kernels.LONE_EPISODES
    for seeds, limit in ((range(900, 900 + n), None), (range(50, 50 + n), 120),
                         (range(900, 900 + n), 120)):
        want = evaluate(policies, task, seeds=list(seeds), max_steps=limit)
        for i, p in enumerate(policies):
            got = evaluate([p], task, seeds=list(seeds), max_steps=limit)
            assert np.array_equal(got[0], want[i]), i
        again = evaluate([p], task, seeds=list(seeds), max_steps=limit)  # its own paths
        assert np.array_equal(again[0], want[-1])
    assert numba_kernels._alone_paths.last is not None  # the paths were kept


def test_references_that_cannot_be_followed_are_ignored():
    policies = HAND["CartPole-v1"] * 2
    want = evaluate(policies, "CartPole-v1", seeds=[1, 2])
    for refs in ([-1, 3, 0, 1], [0, 0, 0, 0], [-1, 0, 1, 2]):  # later, itself, chained
        got = evaluate(policies, "CartPole-v1", seeds=[1, 2], references=refs)
        assert np.array_equal(got, want)
    with pytest.raises(ValueError, match="one entry per policy"):
        evaluate(policies, "CartPole-v1", seeds=[1], references=[-1])


def test_compiled_square_is_the_c_library_pow():
    from basil_gp.engine.numba_kernels import TWO, _math_sample

    rng = np.random.default_rng(3)
    x = np.concatenate([
        rng.uniform(-30, 30, 300_000), rng.normal(0, 1, 300_000), rng.uniform(1, 2, 300_000),
        2.0 ** rng.integers(-600, 600, 1000), [0.0, -0.0, 1e-300, 1e300, np.inf, -np.inf],
    ])
    out = np.empty((3, len(x)))
    _math_sample(x, TWO, out)
    with np.errstate(over="ignore"):
        want, product = np.float_power(x, 2.0), x * x
    assert np.array_equal(out[2], want)
    assert (want != product).sum() > 100  # the sample does hit pow's own roundings


def test_the_unit_in_the_last_place_is_two_additions_away():
    from basil_gp.engine.numba_kernels import ULP_PROBE

    rng = np.random.default_rng(4)
    powers = 2.0 ** np.arange(-900, 900)
    p = np.concatenate([
        rng.uniform(0.5, 1.0, 100_000) * 10.0 ** rng.integers(-280, 280, 100_000),
        powers, np.nextafter(powers, 0), np.nextafter(powers, np.inf),
    ])
    assert np.array_equal((p + p * ULP_PROBE) - p, np.spacing(p))


@pytest.mark.parametrize("task", ["CartPole-v1", "MountainCar-v0", "Acrobot-v1"])
def test_start_states_are_those_of_gym_make_reset(task):
    from basil_gp.engine.starts import start_states

    seeds = [0, 1, 7, 123_456, 1_000_000]
    state, obs = start_states(task, seeds)
    env = gym.make(task)  # with its wrappers, as a user resets it
    for i, seed in enumerate(seeds):
        want_obs, _ = env.reset(seed=seed)
        assert np.array_equal(obs[:, i], want_obs) and obs.dtype == want_obs.dtype
        assert np.array_equal(state[:, i], np.asarray(env.unwrapped.state, np.float64))


def test_default_seed_convention_and_single_policy():
    p = HAND["CartPole-v1"][1]
    got = evaluate(p, "CartPole-v1", episodes=4, seed=10)
    assert got.shape == (1, 4) and got.dtype == np.float64
    assert np.array_equal(got, evaluate([p], "CartPole-v1", seeds=[10, 11, 12, 13]))
    assert np.array_equal(got, reference_returns([p], "CartPole-v1", range(10, 14)))
    assert evaluate([p], get_task("CartPole-v1"), episodes=2).shape == (1, 2)
    assert evaluate([], "CartPole-v1", episodes=3).shape == (0, 3)
    assert evaluate([p], "CartPole-v1", episodes=0).shape == (1, 0)
    empty = evaluate(HAND["MountainCar-v0"][:1], "MountainCar-v0", episodes=0, details=True)
    assert empty.state_mean.shape == (1, 0, 2) and empty.rule_counts.tolist() == [[0, 0]]
    assert evaluate([], "BasilTestDrift-v0", episodes=2, details=True).returns.shape == (0, 2)


@pytest.mark.parametrize(
    "task, batches", [("CartPole-v1", (1, 4, 13)), ("Acrobot-v1", (5, 13))]
)
def test_max_batch_chunking_gives_identical_results(task, batches):
    policies = random_policies(task, 7, seed=9) + HAND[task]
    full = evaluate(policies, task, episodes=3, details=True, backend="numpy")
    for max_batch in batches:
        part = evaluate(
            policies, task, episodes=3, details=True, max_batch=max_batch, backend="numpy"
        )
        for name in ("returns", "lengths", "state_mean", "state_min", "state_max", "rule_counts"):
            assert np.array_equal(getattr(full, name), getattr(part, name)), name


def test_details_shapes_and_counts():
    policies = random_policies("MountainCar-v0", 5, seed=2) + HAND["MountainCar-v0"]
    ev = evaluate(policies, "MountainCar-v0", episodes=3, details=True)
    assert isinstance(ev, Evaluation)
    r_max = max(len(p) for p in policies)
    assert ev.returns.shape == ev.lengths.shape == (7, 3)
    assert ev.state_mean.shape == ev.state_min.shape == ev.state_max.shape == (7, 3, 2)
    assert ev.rule_counts.shape == (7, r_max + 1)
    assert ev.rule_counts.sum(axis=1).tolist() == ev.lengths.sum(axis=1).tolist()
    assert np.array_equal(ev.returns, -ev.lengths.astype(float))
    assert (ev.state_min <= ev.state_mean).all() and (ev.state_mean <= ev.state_max).all()
    with pytest.raises(AttributeError):
        ev.returns = None  # frozen


# --- the generic path ------------------------------------------------------------------


class Drift(gym.Env):
    """A tiny Box/Discrete task: push a float64 point left or right until it leaves [-1, 1]."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(2,), dtype=np.float64)
        self.action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.uniform(-0.5, 0.5)
        self.v = self.np_random.uniform(-0.05, 0.05)
        return np.array([self.x, self.v]), {}

    def step(self, action):
        self.v += 0.01 * (int(action) - 1) + self.np_random.normal(0, 0.02)
        self.x += self.v
        terminated = abs(self.x) > 1.0
        return np.array([self.x, self.v]), float(self.x**2) + 0.1, terminated, False, {}


gym.register("BasilTestDrift-v0", entry_point=Drift, max_episode_steps=40)
DRIFT = [
    policy([([(1, ">", 0.0)], 0), ([(1, "<", 0.0)], 2)], 1),  # brakes: runs to the limit
    policy([([(0, ">", 0.0)], 2)], 0),  # pushes away: ends early
    policy([([(0, ">", 0.25), (1, "<", 0.01)], 1)], 2),
]


def test_generic_path_on_a_registered_test_env():
    spec = get_task("BasilTestDrift-v0")
    assert native_kernel(spec.id) is None
    seeds = list(range(20, 29))
    got = evaluate(DRIFT, spec, seeds=seeds, details=True, max_batch=4)
    assert np.array_equal(got.returns, reference_returns(DRIFT, spec.id, seeds))
    assert (got.lengths == 40).any() and (got.lengths < 40).any()
    env = gym.make(spec.id)
    for i, p in enumerate(DRIFT):
        for j, s in enumerate(seeds):
            ref = reference_episode(p, env, s)
            assert got.lengths[i, j] == ref.length
            assert np.array_equal(got.state_mean[i, j], ref.state_mean)
            assert np.array_equal(got.state_max[i, j], ref.state_max)
    assert got.rule_counts.sum(axis=1).tolist() == got.lengths.sum(axis=1).tolist()
    again = evaluate(DRIFT, "BasilTestDrift-v0", seeds=seeds, max_batch=1)
    assert np.array_equal(again, got.returns)


def test_generic_path_equals_native_on_a_classic_task():
    policies = random_policies("CartPole-v1", 6, seed=5) + HAND["CartPole-v1"]
    compiled = engine.compile_policies(policies)
    seeds = [3, 4, 5]
    generic = rollout_generic(compiled, "CartPole-v1", seeds, 500, n_envs=5, details=True)
    native = evaluate(policies, "CartPole-v1", seeds=seeds, details=True)
    assert np.array_equal(generic.returns, native.returns)
    assert np.array_equal(generic.lengths, native.lengths)
    assert np.array_equal(generic.rule_counts, native.rule_counts)
    assert np.array_equal(generic.state_max, native.state_max)


# --- errors ----------------------------------------------------------------------------


def test_unsupported_spaces_raise_task_error():
    p = policy([([(0, ">", 0.0)], 0)], 0)
    with pytest.raises(TaskError, match="Discrete action space"):
        evaluate([p], "Pendulum-v1", episodes=1)


def test_unknown_id_raises_task_error_with_suggestion():
    with pytest.raises(TaskError, match="unknown task id.*CartPole-v1"):
        evaluate([], "CartPol-v1", episodes=1)


def test_policy_that_does_not_fit_raises():
    good, bad = HAND["CartPole-v1"][0], policy([([(7, ">", 0.0)], 1)], 0)
    with pytest.raises(PolicyTaskError, match=r"policy 1: rule 1 uses s\[7\].*s\[0\] to s\[3\]"):
        evaluate([good, bad], "CartPole-v1", episodes=1)
    with pytest.raises(PolicyTaskError, match="action 2"):
        evaluate(policy([([(0, ">", 0.0)], 2)], 0), "CartPole-v1", episodes=1)


def test_bad_arguments():
    p = HAND["CartPole-v1"][0]
    with pytest.raises(ValueError, match="3 seeds"):
        evaluate(p, "CartPole-v1", episodes=2, seeds=[1, 2, 3])
    with pytest.raises(ValueError, match="max_batch"):
        evaluate(p, "CartPole-v1", episodes=2, max_batch=0)
    for steps in (0, True, 2.5):
        with pytest.raises(ValueError, match="max_steps must be an integer >= 1"):
            evaluate(p, "CartPole-v1", episodes=2, max_steps=steps)
    with pytest.raises(TypeError, match="Policy"):
        evaluate(["if s[0] > 0 then 1 else 0"], "CartPole-v1", episodes=1)
    with pytest.raises(ValueError, match="backend must be one of auto, numba, numpy"):
        evaluate(p, "CartPole-v1", episodes=1, backend="cuda")
