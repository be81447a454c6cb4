"""Tests of basil_gp.language.verify: round trip, task checks, lints and simplify."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import itertools
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from basil_gp.base.errors import PolicySyntaxError, TaskError
from basil_gp.base.tasks import get_task
from basil_gp.language.policy import Policy, Predicate, Rule
from basil_gp.language.syntax import parse, unparse
from basil_gp.language.verify import KINDS, Lint, VerifyReport, lints, simplify, verify

CARTPOLE = "if s[2] > -0.02 and s[3] > -0.30 then 1 else 0"
MOUNTAINCAR = (
    "if s[1] > 0.00 then 2\n"
    "elif s[0] > 0.30 and s[0] < 0.60 and s[1] > -0.07 then 0\n"
    "elif s[0] > 0.30 then 2\n"
    "elif s[0] < 0.60 then 0\n"
    "elif s[1] > -0.03 then 2\n"
    "else 0"
)
ACROBOT = (
    "if s[3] < -4.00 and s[5] > -4.00 then 2\n"
    "elif s[5] > 0.00 and s[4] < 0.50 and s[5] > 0.00 then 2\n"
    "elif s[4] > -0.50 and s[3] > 0.00 then 0\n"
    "else 0"
)

# Few thresholds, so that duplicates, implications and containment happen often, plus
# awkward floats: signed zero, a tiny and a large one.
THRESHOLDS = (-0.5, -0.0, 0.0, 1e-12, 0.5, 123456.789)
AWKWARD_VALUES = (-1.0, -0.25, 5e-13, 0.25, 1.0, 1e6, -1e6, math.inf, -math.inf, math.nan)
GRID = sorted(set(THRESHOLDS) | set(AWKWARD_VALUES) - {math.nan}) + [math.nan]


def kinds(policy_or_text) -> list[tuple[int, str]]:
    report = verify(policy_or_text)
    return [(lint.rule, lint.kind) for lint in report.lints]


def never_holds(rule: Rule) -> bool:
    """Independent of the module: some variable has lower bound >= upper bound."""
    for dim in {p.dim for p in rule.predicates}:
        lows = [p.threshold for p in rule.predicates if p.dim == dim and p.op == ">"]
        highs = [p.threshold for p in rule.predicates if p.dim == dim and p.op == "<"]
        if lows and highs and max(lows) >= min(highs):
            return True
    return False


def policies(max_dim: int = 5):
    predicate = st.builds(
        Predicate,
        st.integers(0, max_dim),
        st.sampled_from(["<", ">"]),
        st.sampled_from(THRESHOLDS),
    )
    condition = st.lists(predicate, min_size=1, max_size=4).map(tuple)
    rule = st.builds(Rule, condition, st.integers(0, 2))
    return st.builds(Policy, st.lists(rule, min_size=1, max_size=6), st.integers(0, 2))


value = st.one_of(
    st.sampled_from(THRESHOLDS + AWKWARD_VALUES),
    st.floats(allow_nan=True, allow_infinity=True),
)
states = st.lists(st.lists(value, min_size=6, max_size=6), min_size=1, max_size=30)


# --- properties --------------------------------------------------------------------------


@settings(deadline=None, max_examples=300)
@given(policies(), states)
def test_simplify_picks_the_same_action_on_every_state(policy, sample):
    simple = simplify(policy)
    for state in sample:
        assert simple.act(state) == policy.act(state), (unparse(policy), state)


@settings(deadline=None, max_examples=150)
@given(policies(max_dim=1))
def test_simplify_is_equivalent_on_a_grid_of_boundary_values(policy):
    simple = simplify(policy)
    for state in itertools.product(GRID, repeat=2):
        assert simple.act(state) == policy.act(state), (unparse(policy), state)


@settings(deadline=None, max_examples=300)
@given(policies())
def test_simplify_is_idempotent_and_leaves_no_lints(policy):
    simple = simplify(policy)
    assert simplify(simple) == simple
    assert simple.fallback == policy.fallback
    assert 1 <= len(simple) <= len(policy)
    assert simple.complexity <= policy.complexity
    remaining = verify(simple).lints
    if all(never_holds(rule) for rule in policy):
        # The one degenerate case: no rule can fire, one must stay, and it never holds.
        assert len(simple) == 1
        assert [lint.kind for lint in remaining] == ["never-holds"]
    else:
        assert remaining == []


@settings(deadline=None, max_examples=300)
@given(policies())
def test_simplify_removes_exactly_what_the_lints_report(policy):
    found = lints(policy)
    removed_predicates = sum(1 for lint in found if lint.predicate is not None)
    removed_rules = {lint.rule for lint in found if lint.predicate is None}
    simple = simplify(policy)
    if len(removed_rules) < len(policy):
        assert len(simple) == len(policy) - len(removed_rules)
        kept = [rule for i, rule in enumerate(policy, 1) if i not in removed_rules]
        dropped = sum(
            1 for lint in found if lint.predicate is not None and lint.rule not in removed_rules
        )
        assert simple.complexity == sum(len(r.predicates) for r in kept) - dropped
    else:
        assert len(simple) == 1
    assert removed_predicates <= policy.complexity


@settings(deadline=None, max_examples=200)
@given(policies())
def test_verify_round_trip_is_ok(policy):
    report = verify(policy)
    assert report.valid and report.ok and report.errors == []
    assert report.text == unparse(policy)
    again = verify(report.text)
    assert again.valid
    assert again.text == report.text
    assert again.lints == report.lints
    assert again.policy == policy


def test_states_may_be_ints_and_numpy_values():
    np = pytest.importorskip("numpy")
    policy = parse(ACROBOT)
    simple = simplify(policy)
    for state in (
        [0, 0, 0, 1, 0, 1],
        np.array([0.0, 0.0, 0.0, 0.5, -0.2, 0.1], dtype=np.float32),
        np.array([0.0, 0.0, 0.0, -5.0, 1.0, -3.0]),
    ):
        assert simple.act(state) == policy.act(state)


# --- the paper's printed policies --------------------------------------------------------


def test_cartpole_paper_policy_has_nothing_to_report():
    report = verify(CARTPOLE, task="CartPole-v1")
    assert report.clean
    assert report.text == "if s[2] > -0.02 and s[3] > -0.3 then 1\nelse 0\n"
    assert simplify(parse(CARTPOLE)) == parse(CARTPOLE)


def test_mountaincar_paper_policy_is_three_rules_on_finite_states():
    assert verify(MOUNTAINCAR).lints == []  # NaN positions reach rule 5 (below)
    report = verify(MOUNTAINCAR, task="MountainCar-v0")
    assert report.valid
    assert [(lint.rule, lint.kind) for lint in report.lints] == [
        (4, "implied-by-earlier"),
        (4, "always-fires"),
        (5, "unreachable-rule"),
    ]
    assert report.text == (
        "if s[1] > 0.0 then 2\n"
        "elif s[0] > 0.3 and s[0] < 0.6 and s[1] > -0.07 then 0\n"
        "elif s[0] > 0.3 then 2\n"
        "elif s[0] < 0.6 then 0\n"
        "elif s[1] > -0.03 then 2\n"
        "else 0\n"
    )
    policy = parse(MOUNTAINCAR)
    assert simplify(policy) == policy
    assert unparse(simplify(policy, "MountainCar-v0")).splitlines()[2:] == [
        "elif s[0] > 0.3 then 2",
        "else 0",
    ]


def test_mountaincar_last_rule_is_reachable_only_on_nan_and_is_kept():
    # Rules 3 and 4 together cover every number s[0] (s[0] > 0.3 or s[0] < 0.6), so over
    # the reals rule 5 never fires; but on a NaN position it does, so it is not a lint.
    policy = parse(MOUNTAINCAR)
    for position in (-1.2, 0.0, 0.3, 0.45, 0.6, math.inf, -math.inf):
        assert policy.firing_rule([position, -0.01]) != 4
    assert policy.firing_rule([math.nan, -0.01]) == 4
    assert policy.act([math.nan, -0.01]) == 2
    assert simplify(policy).act([math.nan, -0.01]) == 2
    # Rule 4 picks the fallback's action 0 but is not trailing: rule 5 picks 2.
    assert (4, "repeats-fallback") not in kinds(policy)


def test_acrobot_paper_policy_duplicate_and_trailing_rule():
    report = verify(ACROBOT, task="Acrobot-v1")
    assert report.valid
    assert [(lint.rule, lint.kind, lint.predicate) for lint in report.lints] == [
        (2, "duplicate-predicate", 3),
        (3, "repeats-fallback", None),
    ]
    assert str(report.lints[0]) == "rule 2: duplicate predicate s[5] > 0.0 (warning)"
    assert str(report.lints[1]) == (
        "rule 3: only repeats the fallback action 0 at the end of the policy (warning)"
    )
    # Rule 1 (s[3] = sin(theta2) < -4) cannot hold on Acrobot's real states, but the
    # lints do not use observation bounds: over the reals it can, so it stays.
    simple = simplify(parse(ACROBOT))
    assert unparse(simple) == (
        "if s[3] < -4.0 and s[5] > -4.0 then 2\n"
        "elif s[5] > 0.0 and s[4] < 0.5 then 2\n"
        "else 0\n"
    )
    assert verify(simple, task="Acrobot-v1").clean


def test_acrobot_report_format():
    assert verify(ACROBOT, task="Acrobot-v1").format() == (
        "syntax: ok\n"
        "round trip: ok\n"
        "fixed point: ok\n"
        "task Acrobot-v1: ok\n"
        "rule 2: duplicate predicate s[5] > 0.0 (warning)\n"
        "rule 3: only repeats the fallback action 0 at the end of the policy (warning)\n"
        "valid: 0 errors, 2 warnings"
    )


# --- one test per lint kind --------------------------------------------------------------


def test_duplicate_predicate():
    text = "if s[0] > 0.5 then 1\nelif s[5] > 0 and s[1] < 2 and s[5] > 0.0 then 2\nelse 0"
    (lint,) = verify(text).lints
    assert (lint.rule, lint.kind, lint.predicate) == (2, "duplicate-predicate", 3)
    assert str(lint) == "rule 2: duplicate predicate s[5] > 0.0 (warning)"
    assert unparse(simplify(parse(text))).splitlines()[1] == "elif s[5] > 0.0 and s[1] < 2.0 then 2"


def test_signed_zero_thresholds_are_duplicates():
    text = "if s[0] > -0.0 and s[0] > 0.0 then 1 else 0"
    assert kinds(text) == [(1, "duplicate-predicate")]
    assert unparse(simplify(parse(text))) == "if s[0] > -0.0 then 1\nelse 0\n"


def test_implied_predicate_both_operators():
    report = verify(
        "if s[0] > 0.3 and s[0] > 0.5 then 1\nelif s[1] < 0.2 and s[1] < 0.1 then 2\nelse 0"
    )
    assert [(lint.rule, lint.kind, lint.predicate) for lint in report.lints] == [
        (1, "implied-predicate", 1),
        (2, "implied-predicate", 1),
    ]
    assert str(report.lints[0]) == "rule 1: predicate s[0] > 0.3 is implied by s[0] > 0.5 (warning)"
    assert str(report.lints[1]) == "rule 2: predicate s[1] < 0.2 is implied by s[1] < 0.1 (warning)"


def test_duplicate_of_a_weaker_predicate_is_a_duplicate_and_the_first_is_implied():
    policy = parse("if s[0] > 0.3 and s[0] > 0.5 and s[0] > 0.3 then 1 else 0")
    assert [(lint.kind, lint.predicate) for lint in lints(policy)] == [
        ("duplicate-predicate", 3),
        ("implied-predicate", 1),
    ]
    assert unparse(simplify(policy)) == "if s[0] > 0.5 then 1\nelse 0\n"


def test_opposite_operators_never_imply_each_other():
    assert kinds("if s[0] > 0.3 and s[0] < 0.5 then 1 else 0") == []


def test_rule_that_never_holds():
    text = "if s[1] > 0 then 1\nelif s[0] > 0.6 and s[0] < 0.3 then 2\nelse 0"
    (lint,) = verify(text).lints
    assert (lint.rule, lint.kind, lint.predicate) == (2, "never-holds", None)
    assert str(lint) == (
        "rule 2: never holds: s[0] > 0.6 and s[0] < 0.3 cannot both be true (warning)"
    )
    assert unparse(simplify(parse(text))) == "if s[1] > 0.0 then 1\nelse 0\n"


def test_equal_bounds_never_hold_but_a_tiny_gap_may():
    assert kinds("if s[0] > 0.5 and s[0] < 0.5 then 1 else 0") == [(1, "never-holds")]
    # Conservative: non-empty over the reals, even with no float strictly inside.
    assert kinds("if s[0] > 0 and s[0] < 5e-324 then 1 else 0") == []
    assert kinds("if s[0] > 0.5 and s[0] < 0.5000000000000001 then 1 else 0") == []


def test_rule_shadowed_by_an_earlier_rule():
    text = (
        "if s[0] > 0.2 then 1\nelif s[1] < 0 then 2\nelif s[0] > 0.5 and s[0] < 0.9 then 2\nelse 0"
    )
    (lint,) = verify(text).lints
    assert (lint.rule, lint.kind, lint.predicate) == (3, "shadowed-rule", None)
    assert str(lint) == (
        "rule 3: never fires: rule 1 comes first and holds wherever rule 3 does (warning)"
    )
    assert unparse(simplify(parse(text))) == (
        "if s[0] > 0.2 then 1\nelif s[1] < 0.0 then 2\nelse 0\n"
    )


def test_an_identical_later_rule_is_shadowed():
    assert kinds("if s[0] > 0 then 1 elif s[0] > 0 then 2 else 0") == [(2, "shadowed-rule")]


def test_shadowing_is_conservative_about_nan_and_infinity():
    # Rule 2 does not name s[1]: on s[1] = NaN it fires, rule 1 does not.
    policy = parse("if s[0] > 0 and s[1] > -1e9 then 1 elif s[0] > 1 then 2 else 0")
    assert kinds(policy) == []
    assert policy.act([2.0, math.nan]) == 2
    # Rule 2 has no upper bound: on s[0] = inf it fires, rule 1 does not.
    policy = parse("if s[0] > 0 and s[0] < 1e300 then 1 elif s[0] > 1 then 2 else 0")
    assert kinds(policy) == []
    assert policy.act([math.inf]) == 2
    # Covered only by two earlier rules together: not reported (one box at a time).
    assert kinds("if s[0] > 0 then 1 elif s[0] < 1 then 2 elif s[0] > -1 then 0 else 1") == []


def test_a_rule_inside_the_next_rule_with_the_same_action_can_go():
    text = "if s[4] > 2 then 0\nelif s[4] > 0 then 0\nelse 2"
    (lint,) = verify(text).lints
    assert (lint.rule, lint.kind) == (1, "subsumed-rule")
    assert str(lint) == (
        "rule 1: can go: rule 2 picks the same action and holds wherever rule 1 does (warning)"
    )
    assert unparse(simplify(parse(text))) == "if s[4] > 0.0 then 0\nelse 2\n"
    # A chain goes down to its last rule; a dead rule in between is skipped.
    chain = (
        "if s[0] > 2 then 1 elif s[0] > 2 then 0 elif s[0] > 1 then 1 elif s[0] > 0 then 1 "
        "else 0"
    )
    assert kinds(chain) == [(1, "subsumed-rule"), (2, "shadowed-rule"), (3, "subsumed-rule")]
    assert unparse(simplify(parse(chain))) == "if s[0] > 0.0 then 1\nelse 0\n"
    # Rule 1 is not inside rule 2, but rule 2 goes and rule 1 is inside rule 3.
    skip = "if s[0] > 2 then 1 elif s[1] > 0 and s[0] > 0 then 1 elif s[0] > 0 then 1 else 0"
    assert kinds(skip) == [(1, "subsumed-rule"), (2, "subsumed-rule")]
    assert unparse(simplify(parse(skip))) == "if s[0] > 0.0 then 1\nelse 0\n"
    # Another action, or a box that is not inside the next one: kept.
    assert kinds("if s[0] > 2 then 1 elif s[0] > 0 then 2 else 0") == []
    assert kinds("if s[0] > 0 and s[1] > 0 then 1 elif s[0] > 0 then 1 else 0") == [
        (1, "subsumed-rule")
    ]
    assert kinds("if s[0] > 0 then 1 elif s[0] > 0 and s[1] > 0 then 1 else 0") == [
        (2, "shadowed-rule")
    ]


def test_trailing_rules_that_repeat_the_fallback():
    text = (
        "if s[0] > 0 then 1\n"
        "elif s[1] > 0 then 0\n"
        "elif s[0] > 0.5 then 2\n"  # shadowed by rule 1: skipped when looking for the end
        "elif s[2] > 0 then 0\n"
        "else 0"
    )
    assert kinds(text) == [(2, "repeats-fallback"), (3, "shadowed-rule"), (4, "repeats-fallback")]
    report = verify(text)
    assert str(report.lints[0]) == (
        "rule 2: only repeats the fallback action 0 at the end of the policy (warning)"
    )
    assert unparse(simplify(parse(text))) == "if s[0] > 0.0 then 1\nelse 0\n"


def test_a_fallback_action_before_another_action_is_not_trailing():
    assert kinds("if s[0] > 0 then 0 elif s[1] > 0 then 1 else 0") == []


def test_lints_are_sorted_and_kinds_are_known():
    report = verify("if s[0] > 1 and s[0] > 1 and s[0] < 0 then 1 elif s[1] > 0 then 2 else 0")
    assert [(lint.rule, lint.kind) for lint in report.lints] == [
        (1, "duplicate-predicate"),
        (1, "never-holds"),
    ]
    assert set(KINDS) == {
        "duplicate-predicate",
        "implied-predicate",
        "never-holds",
        "shadowed-rule",
        "subsumed-rule",
        "repeats-fallback",
        "implied-by-earlier",
        "always-fires",
        "unreachable-rule",
    }


# --- a finite domain: failed rules imply their complement ---------------------------------

FINITE_GRID = [x for x in GRID if not math.isnan(x)]
finite_states = st.lists(
    st.lists(
        st.one_of(
            st.sampled_from(THRESHOLDS + AWKWARD_VALUES[:-1]),
            st.floats(allow_nan=False, allow_infinity=True),
        ),
        min_size=6,
        max_size=6,
    ),
    min_size=1,
    max_size=30,
)


@settings(deadline=None, max_examples=300)
@given(policies(), finite_states)
def test_finite_simplify_picks_the_same_action_on_every_finite_state(policy, sample):
    simple = simplify(policy, finite=True)
    for state in sample:
        assert simple.act(state) == policy.act(state), (unparse(policy), state)


@settings(deadline=None, max_examples=150)
@given(policies(max_dim=1))
def test_finite_simplify_is_equivalent_on_a_grid_of_boundary_values(policy):
    simple = simplify(policy, finite=True)
    for state in itertools.product(FINITE_GRID, repeat=2):
        assert simple.act(state) == policy.act(state), (unparse(policy), state)


@settings(deadline=None, max_examples=300)
@given(policies())
def test_finite_simplify_is_idempotent_and_no_larger_than_the_nan_safe_one(policy):
    simple = simplify(policy, finite=True)
    assert simplify(simple, finite=True) == simple
    assert len(simple) <= len(simplify(policy))
    assert simple.complexity <= simplify(policy).complexity
    if not all(never_holds(rule) for rule in policy):
        assert lints(simple, finite=True) == []


ACROBOT_MEDIAN = (
    "if s[4] < 0 and s[3] > -0.4 then 2\n"
    "elif s[4] < -2 and s[5] > -6 then 2\n"
    "elif s[5] < 0 then 0\n"
    "elif s[4] < 2 then 2\n"
    "elif s[5] > -26 then 1\n"
    "else 2"
)


def test_a_predicate_implied_by_an_earlier_rule_failing_is_reported_and_removed():
    report = verify(ACROBOT_MEDIAN, task="Acrobot-v1")
    assert [(lint.rule, lint.kind, lint.predicate) for lint in report.lints] == [
        (5, "implied-by-earlier", 1),
        (5, "always-fires", None),
    ]
    simple = simplify(parse(ACROBOT_MEDIAN), "Acrobot-v1")
    assert unparse(simple).splitlines()[-2:] == ["elif s[4] < 2.0 then 2", "else 1"]
    assert verify(simple, task="Acrobot-v1").clean


def test_without_a_finite_domain_nan_keeps_the_later_rule():
    policy = parse(ACROBOT_MEDIAN)
    assert verify(policy).lints == []
    assert simplify(policy) == policy
    opted_out = get_task("Acrobot-v1", finite_observations=False)
    assert not opted_out.finite_observations
    assert simplify(policy, opted_out) == policy
    # the reason: NaN fails both s[5] < 0 and s[5] > -26
    state = [0.0, 0.0, 0.0, 0.0, 3.0, math.nan]
    assert policy.act(state) == 2 != simplify(policy, "Acrobot-v1").act(state)


def test_a_rule_the_earlier_rules_cover_together_is_unreachable():
    text = (
        "if s[0] > 0 and s[1] > 0 then 1 elif s[0] > 0 and s[1] < 1 then 2 "
        "elif s[0] > 0.5 then 0 else 1"
    )
    policy = parse(text)
    assert lints(policy) == []  # s[1] NaN: rules 1 and 2 fail, rule 3 fires
    assert [(x.rule, x.kind, x.predicate) for x in lints(policy, finite=True)] == [
        (2, "implied-by-earlier", 2),  # s[0] > 0 and rule 1 failed: s[1] <= 0 < 1
        (3, "unreachable-rule", None),
    ]
    simple = simplify(policy, finite=True)
    assert unparse(simple).splitlines() == [
        "if s[0] > 0.0 and s[1] > 0.0 then 1",
        "elif s[0] > 0.0 then 2",
        "else 1",
    ]
    for state in itertools.product(FINITE_GRID, repeat=2):
        assert simple.act(state) == policy.act(state)


def test_the_rules_after_one_that_always_fires_are_unreachable():
    text = "if s[0] > 0 then 1 elif s[0] < 1 then 2 elif s[1] > 0 then 0 else 1"
    found = [(x.rule, x.kind) for x in lints(parse(text), finite=True)]
    assert found == [(2, "implied-by-earlier"), (2, "always-fires"), (3, "unreachable-rule")]
    assert unparse(simplify(parse(text), finite=True)) == "if s[0] > 0.0 then 1\nelse 2\n"


def test_gymnasium_tasks_have_finite_observations_and_custom_specs_may_opt_out():
    for task in ("CartPole-v1", "MountainCar-v0", "Acrobot-v1"):
        assert get_task(task).finite_observations
    spec = get_task("MountainCar-v0")
    assert not dataclasses.replace(spec, finite_observations=False).finite_observations


# --- degenerate cases: a policy keeps one rule -------------------------------------------


def test_a_single_rule_repeating_the_fallback_is_kept_and_not_linted():
    policy = parse("if s[0] > 0 then 0 else 0")
    assert kinds(policy) == []
    assert simplify(policy) == policy


def test_when_every_rule_repeats_the_fallback_the_first_is_kept():
    policy = parse("if s[0] > 0 and s[0] > 0 then 0 elif s[1] > 0 then 0 else 0")
    assert kinds(policy) == [(1, "duplicate-predicate"), (2, "repeats-fallback")]
    assert unparse(simplify(policy)) == "if s[0] > 0.0 then 0\nelse 0\n"


def test_the_first_rule_that_can_fire_is_kept_after_dead_ones():
    policy = parse("if s[0] > 1 and s[0] < 0 then 1 elif s[1] > 0 then 0 else 0")
    assert kinds(policy) == [(1, "never-holds")]
    simple = simplify(policy)
    assert unparse(simple) == "if s[1] > 0.0 then 0\nelse 0\n"
    assert verify(simple).clean


def test_when_no_rule_can_fire_the_first_stays_and_keeps_its_lint():
    policy = parse(
        "if s[0] > 1 and s[0] > 1 and s[0] < 0 then 1\nelif s[1] > 2 and s[1] < 2 then 0\nelse 0"
    )
    simple = simplify(policy)
    assert unparse(simple) == "if s[0] > 1.0 and s[0] < 0.0 then 1\nelse 0\n"
    assert kinds(simple) == [(1, "never-holds")]
    assert simplify(simple) == simple
    for state in itertools.product(GRID, repeat=2):
        assert simple.act(state) == policy.act(state) == 0


def test_simplify_returns_a_new_policy_and_leaves_the_input_alone():
    policy = parse(ACROBOT)
    before = unparse(policy)
    simple = simplify(policy)
    assert simple is not policy
    assert unparse(policy) == before
    assert not simple.fitness.valid
    assert simplify(Policy([], fallback=1)) == Policy([], fallback=1)


# --- validity: tasks, syntax errors, odd input -------------------------------------------


def test_out_of_range_dimension_and_action_are_invalid():
    report = verify("if s[9] > 0 then 5 else 7", task="CartPole-v1")
    assert not report.valid and not report.ok
    assert report.errors == [
        "rule 1 uses s[9], but CartPole-v1 has state variables s[0] to s[3]",
        "rule 1 picks action 5, but CartPole-v1 has actions 0 to 1",
        "the else action 7 does not exist: CartPole-v1 has actions 0 to 1",
    ]
    assert ("task CartPole-v1", False) in report.checks
    assert report.text == "if s[9] > 0.0 then 5\nelse 7\n"
    assert "invalid: 3 errors, 0 warnings" in str(report)
    # The same policy without a task is fine.
    assert verify("if s[9] > 0 then 5 else 7").valid


def test_out_of_range_policy_object_is_invalid():
    policy = Policy([Rule((Predicate(2, ">", 0.0),), 3)], fallback=0)
    report = verify(policy, task="CartPole-v1")
    assert not report.valid
    assert report.errors == ["rule 1 picks action 3, but CartPole-v1 has actions 0 to 1"]


def test_names_resolve_with_a_task():
    text = "if pole_angle > -0.02 and pole_angular_velocity > -0.3 then push_right else push_left"
    report = verify(text, task="CartPole-v1")
    assert report.clean
    assert report.policy == parse(CARTPOLE)
    assert not verify(text).valid  # without the task the names are unknown


def test_named_text_with_an_action_out_of_range():
    report = verify("if pole_angle > 0 then 5 else push_left", task="CartPole-v1")
    assert not report.valid
    assert report.errors == ["rule 1 picks action 5, but CartPole-v1 has actions 0 to 1"]


def test_syntax_error_gives_an_invalid_report_with_the_caret_message():
    text = "if s[0] > 0.5 then 1\nelif s[1] >= 0 then 2\nelse 0"
    with pytest.raises(PolicySyntaxError) as caught:
        parse(text)
    report = verify(text)
    assert not report.valid and report.policy is None and report.text is None
    assert report.errors == [str(caught.value)]
    assert report.checks == [("syntax", False)]
    printed = str(report)
    assert "line 2, column 11: unsupported operator '>='" in printed
    assert "    elif s[1] >= 0 then 2\n              ^" in printed
    assert printed.endswith("invalid: 1 error, 0 warnings")


def test_unknown_name_with_a_task_is_a_syntax_error_in_the_report():
    report = verify("if pole_angel > 0 then 1 else 0", task="CartPole-v1")
    assert not report.valid
    assert "unknown variable name 'pole_angel'" in report.errors[0]
    assert "did you mean 'pole_angle'" in report.errors[0]


def test_policy_without_rules_is_invalid_not_raised():
    report = verify(Policy([], fallback=0))
    assert not report.valid
    assert report.errors == [
        "cannot print the policy: a policy needs at least one rule to be printed"
    ]


def test_bad_arguments_raise():
    with pytest.raises(TaskError):
        verify(CARTPOLE, task="CartPol-v1")
    with pytest.raises(TypeError):
        verify(42)


def test_report_and_lint_types():
    report = verify(CARTPOLE)
    assert isinstance(report, VerifyReport) and report.ok and report.clean
    assert report.task is None
    assert report.checks == [("syntax", True), ("round trip", True), ("fixed point", True)]
    lint = Lint(1, "never-holds", "never holds: ...")
    with pytest.raises(dataclasses.FrozenInstanceError):
        lint.rule = 2
    assert hash(lint) == hash(Lint(1, "never-holds", "never holds: ..."))


# --- the module itself -------------------------------------------------------------------


def test_verify_module_imports_no_gymnasium():
    verify_module = importlib.import_module("basil_gp.language.verify")
    tree = ast.parse(Path(verify_module.__file__).read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module.split(".")[0])
    assert "gymnasium" not in names and "gym" not in names
