"""The policy language: round trip, canonical form, names and every error message."""

from __future__ import annotations

import pickle

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import basil_gp as bg
from basil_gp import Policy, PolicySyntaxError, PolicyTaskError, Predicate, Rule

AWKWARD = [-0.0, 0.0, 1e-12, -1e-12, 123456.789, 0.1, 1 / 3, -2.5e-7, 1e300, 5e-324, 0.3]

thresholds = st.one_of(
    st.sampled_from(AWKWARD),
    st.floats(allow_nan=False, allow_infinity=False),
)
predicates = st.builds(Predicate, st.integers(0, 12), st.sampled_from(["<", ">"]), thresholds)
rules = st.builds(Rule, st.lists(predicates, min_size=1, max_size=4).map(tuple), st.integers(0, 5))
policies = st.builds(Policy, st.lists(rules, min_size=1, max_size=6), st.integers(0, 5))


@settings(deadline=None, max_examples=300)
@given(policies)
def test_round_trip_and_fixed_point(policy):
    text = bg.unparse(policy)
    again = bg.parse(text)
    assert again == policy
    assert bg.unparse(again) == text
    assert text.endswith("\n") and text.count("\n") == policy.n_rules + 1


@settings(deadline=None, max_examples=100)
@given(policies)
def test_one_line_form_parses_to_the_same_policy(policy):
    assert bg.parse(bg.unparse(policy).replace("\n", " ")) == policy


@settings(deadline=None, max_examples=100)
@given(policies)
def test_named_round_trip(policy):
    fitted = Policy(
        [
            Rule(tuple(Predicate(p.dim % 4, p.op, p.threshold) for p in r.predicates), r.action % 2)
            for r in policy
        ],
        fallback=policy.fallback % 2,
    )
    text = bg.unparse(fitted, "CartPole-v1", names=True)
    assert "s[" not in text
    assert bg.parse(text, task="CartPole-v1") == fitted


def test_canonical_numbers():
    p = bg.parse("if s[0] > -0.0 and s[1] < 1e-12 and s[2] > 123456.789 then 1 else 0")
    assert bg.unparse(p) == (
        "if s[0] > -0.0 and s[1] < 1e-12 and s[2] > 123456.789 then 1\nelse 0\n"
    )
    assert bg.unparse(bg.parse("if s[0] > +.5e1 then 1 else 0")) == "if s[0] > 5.0 then 1\nelse 0\n"


def test_comments_and_free_layout():
    text = """
    # MountainCar-v0, written by hand
    if s[1] > 0 then 2   # moving right: push right
    elif s[0] > 0.3 and s[0] < 0.6 and s[1] > -0.07
      then 0
    else 0
    """
    p = bg.parse(text)
    assert p.n_rules == 2 and p.complexity == 4 and p.fallback == 0
    assert bg.parse("if s[2] > -0.02 and s[3] > -0.3 then 1 else 0").complexity == 2


def test_names_per_task():
    cart = bg.parse(
        "if pole_angle > 0 and pole_angular_velocity > -0.3 then push_right else push_left",
        task="CartPole-v1",
    )
    assert cart == bg.parse("if s[2] > 0 and s[3] > -0.3 then 1 else 0")
    car = bg.parse("if velocity > 0 then accelerate_right else accelerate_left", "MountainCar-v0")
    assert car == bg.parse("if s[1] > 0 then 2 else 0")
    acro = bg.parse("if angular_velocity_theta2 > 0 then positive_torque else 0", "Acrobot-v1")
    assert acro == bg.parse("if s[5] > 0 then 2 else 0")


def test_data_model_equality_ignores_fitness_and_pickles():
    a = bg.parse("if s[0] > 1 then 1 else 0")
    b = bg.parse("if s[0] > 1 then 1 else 0")
    a.fitness.values = (3.0,)
    assert a == b and a.key() == b.key()
    assert a != bg.parse("if s[0] > 1 then 1 else 1")
    c = pickle.loads(pickle.dumps(a))
    assert c == a and c.fitness.values == (3.0,)
    assert hash(a[0]) == hash(b[0])


@pytest.mark.parametrize(
    "text, line, column, words",
    [
        ("if s[0] > 1 2 else 0", 1, 13, "missing 'then'"),
        ("if s[0] > 1 then 2", 1, 19, "missing 'else'"),
        ("if s[0] > 1 then 2\nelif s[1] < 0 then 1\n", 2, 21, "missing 'else'"),
        ("if s[0] >= 1 then 2 else 0", 1, 9, "unsupported operator '>='"),
        ("if s[0] <= 1 then 2 else 0", 1, 9, "unsupported operator '<='"),
        ("if s[0] == 1 then 2 else 0", 1, 9, "unsupported operator '=='"),
        ("if s[0] != 1 then 2 else 0", 1, 9, "unsupported operator '!='"),
        ("", 1, 1, "empty policy"),
        ("# nothing but a comment\n\n", 1, 1, "empty policy"),
        ("if s[0] > 1e999 then 1 else 0", 1, 11, "the number 1e999 is not finite"),
        ("if pole_angle > 0 then 1 else 0", 1, 4, "unknown variable name 'pole_angle'"),
        ("if s[0] > 1 then 1 else 0 else 1", 1, 27, "after the fallback"),
        ("if s[0] > then 1 else 0", 1, 11, "expected a number"),
        ("if s[0] > 1 and then 1 else 0", 1, 17, "expected a variable"),
        ("if s[0] > 1 then else 0", 1, 18, "expected an action"),
    ],
)
def test_error_messages(text, line, column, words):
    with pytest.raises(PolicySyntaxError) as info:
        bg.parse(text)
    err = info.value
    assert (err.line, err.column) == (line, column)
    assert words in str(err)
    message_lines = str(err).split("\n")
    assert message_lines[0].startswith(f"line {line}, column {column}: ")
    caret_line = message_lines[2]
    assert caret_line.index("^") - 4 == column - 1
    assert message_lines[1] == "    " + err.source_line


def test_operator_hint_says_only_lt_and_gt():
    with pytest.raises(PolicySyntaxError, match="only '<' and '>' exist"):
        bg.parse("if s[0] >= 1 then 2 else 0")


def test_unknown_name_suggests_close_matches():
    with pytest.raises(PolicySyntaxError) as info:
        bg.parse("if pole_angel > 0 then push_right else push_left", task="CartPole-v1")
    assert "did you mean 'pole_angle'" in str(info.value)
    with pytest.raises(PolicySyntaxError) as info:
        bg.parse("if pole_angle > 0 then push_rigth else push_left", task="CartPole-v1")
    assert "unknown action name 'push_rigth'" in str(info.value)
    assert "did you mean 'push_right'" in str(info.value)
    assert info.value.column == 24


def test_policy_task_errors_name_the_valid_range():
    with pytest.raises(PolicyTaskError, match=r"s\[0\] to s\[3\]"):
        bg.parse("if s[4] > 0 then 1 else 0", task="CartPole-v1")
    with pytest.raises(PolicyTaskError, match="actions 0 to 2"):
        bg.parse("if s[0] > 0 then 3 else 0", task="MountainCar-v0")
    with pytest.raises(PolicyTaskError, match="else action 5"):
        bg.parse("if s[0] > 0 then 1 else 5", task="Acrobot-v1")


def test_errors_are_value_errors_under_one_root():
    assert issubclass(PolicySyntaxError, bg.BasilError)
    assert issubclass(PolicySyntaxError, ValueError)
    assert issubclass(PolicyTaskError, bg.BasilError)
    err = pickle.loads(pickle.dumps(PolicySyntaxError("x", line=1, column=2, source_line="ab")))
    assert (err.line, err.column) == (1, 2)


_FRAGMENTS = [
    "if",
    "elif",
    "else",
    "then",
    "and",
    "s[0]",
    "s[",
    "]",
    ">",
    "<",
    ">=",
    "==",
    "1",
    "-0.5",
    "1e5",
    "#",
    "\n",
    " ",
    "pole_angle",
    "x",
    "(",
    "inf",
    "nan",
    "s",
]


@settings(deadline=None, max_examples=400, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.one_of(
        st.text(max_size=60), st.lists(st.sampled_from(_FRAGMENTS), max_size=14).map(" ".join)
    )
)
def test_arbitrary_text_raises_only_syntax_errors(text):
    try:
        bg.parse(text)
    except PolicySyntaxError as err:
        assert err.line >= 1 and err.column >= 1
        assert "^" in str(err)


@settings(deadline=None, max_examples=300)
@given(policies, st.data())
def test_mutated_text_raises_only_syntax_errors(policy, data):
    text = bg.unparse(policy)
    pos = data.draw(st.integers(0, len(text)))
    cut = data.draw(st.integers(0, 3))
    insert = data.draw(st.sampled_from(["", "=", ">", "then", " and ", "x", "[", "1.2.3", "\n"]))
    mutated = text[:pos] + insert + text[pos + cut :]
    try:
        bg.parse(mutated)
    except PolicySyntaxError:
        pass
