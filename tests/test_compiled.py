"""Compiled (batched) decisions equal the interpreted Policy.act, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from basil_gp.base.errors import PolicyTaskError
from basil_gp.engine import PolicyBatch, compile_policies
from basil_gp.engine.arrays import extend_observations
from basil_gp.language.policy import Policy, Predicate, Rule

D = 4
f32 = st.floats(width=32, allow_nan=False)  # observations: infinities too
finite32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
edge_values = [0.0, -0.0, 0.1, -0.02, 1e-45, -1e-45, 3.4e38, 1.0000001, 0.30000001192092896]
edge_values32 = [float(np.float32(v)) for v in edge_values]


def interpreted(policies, obs, pidx):
    actions = [policies[p].act(o) for o, p in zip(obs, pidx)]
    r_max = max((len(p) for p in policies), default=0)
    rules = []
    for o, p in zip(obs, pidx):
        rule = policies[p].firing_rule(o)
        rules.append(r_max if rule is None else rule)
    return actions, rules


@st.composite
def thresholds(draw, pool):
    kind = draw(st.integers(0, 3))
    if kind == 0 and pool:  # exactly an observed float32 value: the == edge
        return float(draw(st.sampled_from(pool)))
    if kind == 1:
        return draw(st.sampled_from(edge_values))
    if kind == 2:  # just next to a float32 value, so the float64 comparison matters
        v = np.float32(draw(finite32))
        return float(np.nextafter(np.float64(v), draw(st.sampled_from([np.inf, -np.inf]))))
    return draw(st.floats(-10, 10))


@st.composite
def batches(draw, max_rules=5):
    n = draw(st.integers(1, 30))
    # as float32 values (Hypothesis refuses elements a float32 array cannot hold exactly)
    values = st.one_of(f32, st.sampled_from(edge_values32))
    obs = draw(hnp.arrays(np.float32, (n, D), elements=values))
    pool = [float(v) for v in obs.ravel() if np.isfinite(v)]
    policies = []
    for _ in range(draw(st.integers(1, 6))):
        rules = []
        for _ in range(draw(st.integers(0, max_rules))):
            preds = tuple(
                Predicate(draw(st.integers(0, D - 1)), draw(st.sampled_from("<>")),
                          draw(thresholds(pool)))
                for _ in range(draw(st.integers(1, 4)))
            )
            rules.append(Rule(preds, draw(st.integers(0, 2))))
        policies.append(Policy(rules, fallback=draw(st.integers(0, 2))))
    pidx = np.array(draw(st.lists(st.integers(0, len(policies) - 1), min_size=n, max_size=n)))
    return policies, obs, pidx


@settings(deadline=None, max_examples=150)
@given(batches())
def test_compiled_equals_interpreted_float32(batch):
    policies, obs, pidx = batch
    actions, rules = compile_policies(policies).act(obs, pidx)
    want_actions, want_rules = interpreted(policies, obs, pidx)
    assert actions.tolist() == want_actions
    assert rules.tolist() == want_rules


@settings(deadline=None, max_examples=60)
@given(batches())
def test_compiled_equals_interpreted_float64(batch):
    policies, obs, pidx = batch
    obs = obs.astype(np.float64) * 1.0000000001  # values between float32 numbers
    actions, rules = compile_policies(policies).act(obs, pidx)
    assert (actions.tolist(), rules.tolist()) == interpreted(policies, obs, pidx)


@settings(deadline=None, max_examples=20)
@given(batches(max_rules=40))
def test_many_rules_use_several_words(batch):
    policies, obs, pidx = batch
    actions, rules = compile_policies(policies).act(obs, pidx)
    assert (actions.tolist(), rules.tolist()) == interpreted(policies, obs, pidx)


def test_observation_equal_to_threshold_is_false_for_both_ops():
    v = float(np.float32(0.1))  # a float32 value, as a float64 threshold
    gt = Policy([Rule((Predicate(0, ">", v),), 1)], fallback=0)
    lt = Policy([Rule((Predicate(0, "<", v),), 1)], fallback=0)
    obs = np.array([[0.1], [np.nextafter(np.float32(0.1), 1)], [np.nextafter(np.float32(0.1), 0)]],
                   dtype=np.float32)
    actions, _ = compile_policies([gt, lt]).act(np.repeat(obs, 2, 0), [0, 1] * 3)
    assert actions.tolist() == [0, 0, 1, 0, 0, 1]
    assert [gt.act(o) for o in obs] == [0, 1, 0] and [lt.act(o) for o in obs] == [0, 0, 1]


def test_threshold_between_float32_values_compares_exactly():
    t = 0.1  # not a float32: float32(0.1) > 0.1 > its predecessor
    below = np.nextafter(np.float32(0.1), np.float32(0))
    obs = np.array([[np.float32(0.1)], [below]], dtype=np.float32)
    p = Policy([Rule((Predicate(0, ">", t),), 1)], fallback=0)
    q = Policy([Rule((Predicate(0, "<", t),), 1)], fallback=0)
    a, _ = compile_policies([p, q]).act(np.repeat(obs, 2, 0), [0, 1, 0, 1])
    want = [p.act(obs[0]), q.act(obs[0]), p.act(obs[1]), q.act(obs[1])]
    assert a.tolist() == [1, 0, 0, 1] == want


def test_nan_observation_fails_every_predicate():
    p = Policy([Rule((Predicate(0, ">", 0.0),), 1), Rule((Predicate(0, "<", 0.0),), 2)], 0)
    a, r = compile_policies([p]).act(np.array([[np.nan]], dtype=np.float32), [0])
    assert a.tolist() == [p.act([np.nan])] == [0] and r.tolist() == [2]


def test_compile_shapes_and_masks():
    p = Policy([Rule((Predicate(0, ">", 0.3),), 2), Rule((Predicate(1, "<", 0.0),
                                                       Predicate(3, ">", 1.5)), 0)], 1)
    c = compile_policies([p, Policy([], fallback=2)])
    assert c.dims.shape == c.is_greater.shape == c.thresholds.shape == (2, 2, 2)
    assert c.predicate_mask.tolist() == [[[True, False], [True, True]], [[False] * 2] * 2]
    assert c.rule_mask.tolist() == [[True, True], [False, False]]
    assert c.actions.tolist() == [[2, 0], [2, 2]] and c.fallback.tolist() == [1, 2]
    assert c.thresholds[0, 1].tolist() == [0.0, 1.5]
    assert c.is_greater[0, 1].tolist() == [False, True]
    assert c.action_table().tolist() == [[2, 0, 1], [2, 2, 2]]
    assert c.min_obs_dim == 4 and c.max_rules == 2 and c.max_slots == 3
    with pytest.raises(ValueError):
        c.dims[0, 0, 0] = 5  # read-only


def test_empty_population_and_rule_free_policies():
    c = compile_policies([])
    assert c.n_policies == 0 and c.max_rules == 0
    a, r = compile_policies([Policy([], 1)]).act(np.zeros((3, 2), np.float32), [0, 0, 0])
    assert a.tolist() == [1, 1, 1] and r.tolist() == [0, 0, 0]


def test_observations_too_small_raise():
    c = compile_policies([Policy([Rule((Predicate(5, ">", 0.0),), 1)], 0)])
    with pytest.raises(PolicyTaskError, match="s\\[5\\]"):
        c.act(np.zeros((2, 3), np.float32), [0, 0])


def test_batch_decide_reuses_layout_and_matches_act():
    rng = np.random.default_rng(3)
    policies = [
        Policy([Rule((Predicate(int(rng.integers(D)), "<>"[rng.integers(2)],
                                float(rng.normal())),), int(rng.integers(2)))
                for _ in range(rng.integers(1, 4))], fallback=1)
        for _ in range(20)
    ]
    c = compile_policies(policies)
    obs = rng.normal(size=(500, D)).astype(np.float32)
    pidx = rng.integers(0, 20, 500)
    batch = PolicyBatch(c, pidx, D)
    rules = batch.decide(extend_observations(np.ascontiguousarray(obs.T)))
    assert rules.tolist() == interpreted(policies, obs, pidx)[1]
    assert PolicyBatch(c, pidx[:7], D).decide(extend_observations(obs[:7].T.copy())).tolist() == \
        rules[:7].tolist()
