"""Explain a policy: the trace of one episode, how often each rule fires, unused rules.

:func:`trace` steps the real Gymnasium environment, so every line of a trace can be
checked against Gymnasium itself. :func:`rule_usage` and :func:`prune_unused` count over
many episodes with the batched engine, under the evaluation protocol (episode ``i``
starts from ``reset(seed=seed + i)``).

Rule numbers in everything this module prints or returns are 1-based, as in
:func:`basil_gp.language.verify`; the fallback is ``None`` (``else``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..base.checks import check_int
from ..base.tasks import TaskSpec, check_policy_fits, get_task
from ..language.policy import Policy, Rule
from ..language.syntax import format_number, predicate_text
from ..search.evaluator import TEST_SEED

# -- one episode -----------------------------------------------------------------------


@dataclass(frozen=True)
class TraceStep:
    """One decision of a traced episode.

    Attributes:
        step: 0-based step number (step 0 acts on the observation of ``reset``).
        state: the observation the policy acted on, widened to Python floats (exact).
        rule: the 1-based number of the rule that fired, or ``None`` for the fallback.
        action: the action taken.
        action_name: its documented name (the integer as text where the task has none).
        reward: the return so far, this step's reward included.

    Example:
        >>> from basil_gp.language.syntax import parse
        >>> first = trace(parse("if s[3] > 0 then 1 else 0"), "CartPole-v1", steps=1).steps[0]
        >>> first.step, first.rule, first.action_name, first.reward
        (0, None, 'push_left', 1.0)
    """

    step: int
    state: list[float]
    rule: int | None
    action: int
    action_name: str
    reward: float

    def to_dict(self) -> dict:
        """The step as a JSON-ready dict."""
        return {
            "step": self.step,
            "state": list(self.state),
            "rule": self.rule,
            "action": self.action,
            "action_name": self.action_name,
            "reward": self.reward,
        }


@dataclass
class Trace:
    """One episode of a policy in the real Gymnasium environment, step by step.

    Attributes:
        env: the task id.
        seed: the seed of ``reset``.
        episode_return: the return of the episode (of its first ``len(steps)`` steps when
            capped); ``to_dict`` calls it ``"return"``.
        steps: one :class:`TraceStep` per decision.
        policy: the policy traced (for the rule texts of :meth:`format`).
        terminated: the episode reached a terminal state.
        truncated: the time limit ended it.
        task: the task's spec (its names, a callable task's env), for :meth:`format`.

    Example:
        >>> from basil_gp.language.syntax import parse
        >>> t = trace(parse("if s[3] > 0 then 1 else 0"), "CartPole-v1", seed=0)
        >>> t.episode_return == len(t.steps), t.terminated, t.truncated
        (True, True, False)
        >>> sorted(t.to_dict())
        ['env', 'return', 'seed', 'steps']
    """

    env: str
    seed: int
    episode_return: float
    steps: list[TraceStep] = field(default_factory=list)
    policy: Policy | None = field(default=None, repr=False, compare=False)
    terminated: bool = False
    truncated: bool = False
    task: TaskSpec | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """``{"env", "seed", "return", "steps": [{"step", "state", "rule", "action",
        "action_name", "reward"}, ...]}``, ready for :func:`json.dumps`."""
        return {
            "env": self.env,
            "seed": self.seed,
            "return": self.episode_return,
            "steps": [s.to_dict() for s in self.steps],
        }

    def format(self, task: str | TaskSpec | None = None) -> str:
        """One line per step: step, named state, the rule that fired, action, return so far.

        Example:
            >>> from basil_gp.language.syntax import parse
            >>> p = parse("if pole_angular_velocity > 0 then push_right else push_left",
            ...           "CartPole-v1")
            >>> print(trace(p, "CartPole-v1", seed=0, steps=2).format())  # doctest: +ELLIPSIS
            step 0: cart_position=+0.0137 ... else -> push_left  reward 1.0
            step 1: ... rule 1: pole_angular_velocity > 0.0 -> push_right  reward 2.0
            stopped after 2 steps (the cap); return 2.0
        """
        if task is None:
            task = self.task if self.task is not None else self.env  # the user's names
        spec = get_task(task)
        width = len(str(max(len(self.steps) - 1, 0)))
        lines = []
        for s in self.steps:
            state = " ".join(
                f"{spec.variable_name(d)}={value:+.4f}" for d, value in enumerate(s.state)
            )
            if s.rule is None:
                which = "else"
            elif self.policy is not None:
                which = f"rule {s.rule}: {rule_condition(self.policy[s.rule - 1], spec)}"
            else:
                which = f"rule {s.rule}"
            lines.append(
                f"step {s.step:>{width}}: {state}  {which} -> {s.action_name}  "
                f"reward {format_number(s.reward)}"
            )
        if self.terminated:
            end = f"episode over after {len(self.steps)} steps (terminal state)"
        elif self.truncated:
            end = f"episode over after {len(self.steps)} steps (time limit)"
        else:
            end = f"stopped after {len(self.steps)} steps (the cap)"
        lines.append(f"{end}; return {format_number(self.episode_return)}")
        return "\n".join(lines)


def rule_condition(rule: Rule, task: str | TaskSpec | None = None) -> str:
    """The condition of ``rule`` as text, with the task's variable names where it has them.

    Example:
        >>> from basil_gp.language.policy import Predicate
        >>> rule_condition(Rule((Predicate(2, ">", -0.02),), 1), "CartPole-v1")
        'pole_angle > -0.02'
    """
    spec = get_task(task) if task is not None else None
    return " and ".join(predicate_text(p, spec) for p in rule.predicates)


def trace(policy: Policy, task: str | TaskSpec, seed: int = 0, steps: int | None = None) -> Trace:
    """Run one episode of ``policy`` in ``gymnasium.make(task)`` from ``reset(seed=seed)``.

    Args:
        policy: the policy to run (it picks actions with :meth:`Policy.act`).
        task: a Gymnasium id or :class:`TaskSpec`.
        seed: the seed of ``reset``.
        steps: stop after this many steps (``None``: until the episode ends).

    Returns:
        A :class:`Trace` with one :class:`TraceStep` per step.

    Example:
        >>> from basil_gp.language.syntax import parse
        >>> p = parse("if s[3] > 0.3 then 1 elif s[2] > 0 and s[3] > -0.3 then 1 else 0")
        >>> t = trace(p, "CartPole-v1", seed=0)
        >>> t.episode_return, len(t.steps), t.steps[0].rule, t.steps[0].action_name
        (500.0, 500, None, 'push_left')
    """
    spec = get_task(task)
    check_policy_fits(policy, spec)
    if steps is not None and steps < 0:
        raise ValueError(f"steps must be at least 0 (or None), got {steps}")
    if steps is None:
        spec.time_limit()  # else an episode might never end
    env = spec.make_env()
    try:
        return run_episode(env, policy, spec, seed=seed, steps=steps)
    finally:
        env.close()


def run_episode(
    env,
    policy: Policy,
    task: str | TaskSpec,
    *,
    seed: int = 0,
    steps: int | None = None,
    on_state: Callable[[int, object, int | None, float], None] | None = None,
) -> Trace:
    """The step loop of :func:`trace` on an environment the caller made (and closes).

    ``on_state(k, env, rule, reward)`` is called after ``reset`` (``k = 0``) and after
    every step (``k`` = steps taken), with the 1-based rule that fires on the state now
    reached (``None``: the fallback) and the return so far;
    :func:`basil_gp.app.render.render_gif` grabs its frames there.

    Example:
        >>> import gymnasium as gym
        >>> from basil_gp.language.syntax import parse
        >>> env = gym.make("CartPole-v1")
        >>> seen = []
        >>> t = run_episode(env, parse("if s[3] > 0 then 1 else 0"), "CartPole-v1", steps=3,
        ...                 on_state=lambda k, env, rule, reward: seen.append((k, reward)))
        >>> env.close()
        >>> seen
        [(0, 0.0), (1, 1.0), (2, 2.0), (3, 3.0)]
    """
    spec = get_task(task)
    obs, _ = env.reset(seed=int(seed))
    records: list[TraceStep] = []
    total = 0.0
    terminated = truncated = False
    rule = _rule_number(policy, obs)
    if on_state is not None:
        on_state(0, env, rule, 0.0)
    while steps is None or len(records) < steps:
        action = policy.act(obs)
        state = [float(x) for x in np.asarray(obs).ravel()]
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        records.append(
            TraceStep(len(records), state, rule, int(action), spec.action_name(action), total)
        )
        rule = _rule_number(policy, obs)
        if on_state is not None:
            on_state(len(records), env, rule, total)
        if terminated or truncated:
            break
    return Trace(
        env=spec.id,
        seed=int(seed),
        episode_return=total,
        steps=records,
        policy=policy,
        terminated=bool(terminated),
        truncated=bool(truncated),
        task=spec,
    )


def _rule_number(policy: Policy, state) -> int | None:
    index = policy.firing_rule(state)
    return None if index is None else index + 1


# -- many episodes ---------------------------------------------------------------------


@dataclass(frozen=True)
class RuleUsage:
    """How often each rule of a policy fired over many episodes.

    Attributes:
        env: the task id.
        episodes: number of episodes.
        seed: the reset seed of episode 0 (episode ``i`` uses ``seed + i``).
        counts: per rule (rule 1 first), the number of steps on which it fired.
        fallback: the number of steps on which no rule fired (``else``).
        steps: total steps over every episode (``sum(counts) + fallback``).
        returns: the return of every episode, episode 0 first.
        policy: the policy counted.
        task: the task's spec (its names, a callable task's env), for :meth:`format`.

    Example:
        >>> from basil_gp.language.syntax import parse
        >>> u = rule_usage(parse("if s[3] > 0 then 1 else 0"), "CartPole-v1", episodes=5)
        >>> u.counts[0] + u.fallback == u.steps, len(u.returns), u.never_fired
        (True, 5, ())
        >>> print(u.format())
        rule usage on CartPole-v1: 1087 steps in 5 episodes (reset seeds 1000000 to 1000004)
        rule 1     550   50.6%  pole_angular_velocity > 0.0 -> push_right
        else       537   49.4%  -> push_left
        every rule fired
    """

    env: str
    episodes: int
    seed: int
    counts: tuple[int, ...]
    fallback: int
    steps: int
    returns: tuple[float, ...] = field(repr=False)
    policy: Policy | None = field(default=None, repr=False, compare=False)
    task: TaskSpec | None = field(default=None, repr=False, compare=False)

    @property
    def fractions(self) -> tuple[float, ...]:
        """Per rule, the share of all steps on which it fired."""
        return tuple(c / self.steps if self.steps else 0.0 for c in self.counts)

    @property
    def fallback_fraction(self) -> float:
        """The share of all steps on which the fallback decided."""
        return self.fallback / self.steps if self.steps else 0.0

    @property
    def never_fired(self) -> tuple[int, ...]:
        """1-based numbers of the rules that fired on no step."""
        return tuple(i for i, c in enumerate(self.counts, start=1) if c == 0)

    def to_dict(self) -> dict:
        """The usage as a JSON-ready dict (rules 1-based, the fallback as ``"else"``)."""
        return {
            "env": self.env,
            "episodes": self.episodes,
            "seed": self.seed,
            "steps": self.steps,
            "rules": [
                {"rule": i, "count": c, "fraction": f}
                for i, (c, f) in enumerate(zip(self.counts, self.fractions), start=1)
            ],
            "else": {"count": self.fallback, "fraction": self.fallback_fraction},
            "never_fired": list(self.never_fired),
        }

    def format(self) -> str:
        """A table: one line per rule and one for ``else``, then the rules that never fire."""
        spec = self.task if self.task is not None else get_task(self.env)  # the user's names
        last = self.seed + self.episodes - 1
        lines = [
            f"rule usage on {self.env}: {self.steps} steps in {self.episodes} episodes "
            f"(reset seeds {self.seed} to {last})"
        ]
        width = max(len(str(self.steps)), 5)
        for number, (count, frac) in enumerate(zip(self.counts, self.fractions), start=1):
            text = ""
            if self.policy is not None:
                rule = self.policy[number - 1]
                text = f"  {rule_condition(rule, spec)} -> {spec.action_name(rule.action)}"
            lines.append(f"rule {number:<3} {count:>{width}}  {100 * frac:5.1f}%{text}")
        text = f"  -> {spec.action_name(self.policy.fallback)}" if self.policy else ""
        lines.append(
            f"{'else':<8} {self.fallback:>{width}}  {100 * self.fallback_fraction:5.1f}%{text}"
        )
        if self.never_fired:
            rules = ", ".join(str(n) for n in self.never_fired)
            lines.append(
                f"never fired: rule{'s' if len(self.never_fired) > 1 else ''} {rules} "
                "(prune_unused or basil simplify --prune-unused drops them)"
            )
        else:
            lines.append("every rule fired")
        return "\n".join(lines)


def rule_usage(
    policy: Policy, task: str | TaskSpec, episodes: int = 1000, seed: int = TEST_SEED
) -> RuleUsage:
    """Count the steps on which each rule fires over ``episodes`` episodes (the engine).

    Episode ``i`` starts from ``reset(seed=seed + i)``; by default the held-out test
    episodes 1,000,000 + i.

    Example:
        >>> from basil_gp.language.syntax import parse
        >>> p = parse("if s[0] > 10 then 0 elif s[3] > 0 then 1 else 0")
        >>> u = rule_usage(p, "CartPole-v1", episodes=10)
        >>> u.never_fired, sum(u.counts) + u.fallback == u.steps
        ((1,), True)
    """
    from ..engine import evaluate

    spec = get_task(task)
    check_policy_fits(policy, spec)
    episodes = check_int(episodes, "episodes")
    details = evaluate([policy], spec, episodes=episodes, seed=seed, details=True)
    counts = np.asarray(details.rule_counts)[0]
    n = len(policy)
    return RuleUsage(
        env=spec.id,
        episodes=int(episodes),
        seed=int(seed),
        counts=tuple(int(c) for c in counts[:n]),
        fallback=int(counts[-1]),
        steps=int(np.asarray(details.lengths)[0].sum()),
        returns=tuple(float(r) for r in np.asarray(details.returns)[0]),
        policy=policy,
        task=spec,
    )


@dataclass(frozen=True)
class PruneReport:
    """What :func:`prune_unused` did.

    Attributes:
        usage: the rule usage of the original policy.
        removed: 1-based numbers (in the original) of the rules dropped.
        pruned: whether the returned policy differs from the original.
        returns_unchanged: every episode's return was the same after pruning (``None``
            when there was nothing to check).
        mean_before: the mean return of the original on the episodes.
        mean_after: the mean return of the pruned candidate (``None``: none was built).

    Example:
        >>> from basil_gp.language.syntax import parse
        >>> _, report = prune_unused(parse("if s[0] > 10 then 0 elif s[3] > 0 then 1 else 0"),
        ...                          "CartPole-v1", episodes=5)
        >>> report.pruned, report.removed, report.mean_before == report.mean_after
        (True, (1,), True)
        >>> print(report.format())  # doctest: +ELLIPSIS
        dropped rule 1: never fired in 5 episodes of CartPole-v1 ...
    """

    usage: RuleUsage
    removed: tuple[int, ...]
    pruned: bool
    returns_unchanged: bool | None
    mean_before: float
    mean_after: float | None

    def format(self) -> str:
        """What was dropped, and on which evidence, in words."""
        u = self.usage
        last = u.seed + u.episodes - 1
        where = f"{u.episodes} episodes of {u.env} (reset seeds {u.seed} to {last})"
        if not u.never_fired:
            return f"nothing to prune: every rule fired in {where}"
        rules = ", ".join(str(n) for n in u.never_fired)
        if not self.pruned:
            if self.returns_unchanged is None:
                return (
                    f"kept the policy: no rule fired in {where}; it keeps one rule so "
                    "that it stays a policy"
                )
            return (
                f"kept the original: dropping rules {rules} (never fired in {where}) changed "
                f"the returns (mean {self.mean_before:.3f} -> {self.mean_after:.3f})"
            )
        dropped = ", ".join(str(n) for n in self.removed)
        return (
            f"dropped rule{'s' if len(self.removed) > 1 else ''} {dropped}: never fired in "
            f"{where}; every episode's return is unchanged (mean {self.mean_before:.3f}). "
            "They may still fire from other starts."
        )


def prune_unused(
    policy: Policy, task: str | TaskSpec, episodes: int = 1000, seed: int = TEST_SEED
) -> tuple[Policy, PruneReport]:
    """Drop the rules that never fire over ``episodes`` episodes, if no return changes.

    The candidate without those rules is evaluated on the same episodes; it is returned
    only if every episode's return equals the original's, else the original is. A policy
    keeps at least one rule: if no rule fires at all, the first stays.

    Returns:
        ``(policy, report)``: the pruned policy (a new one; ``policy`` is not changed)
        or a copy of the original, and a :class:`PruneReport`.

    Example:
        >>> from basil_gp.language.syntax import parse, unparse
        >>> p = parse("if s[0] > 10 then 0 elif s[3] > 0 then 1 else 0")
        >>> pruned, report = prune_unused(p, "CartPole-v1", episodes=10)
        >>> print(unparse(pruned), end="")
        if s[3] > 0.0 then 1
        else 0
        >>> report.removed, report.returns_unchanged
        ((1,), True)
    """
    from ..engine import evaluate

    spec = get_task(task)
    usage = rule_usage(policy, spec, episodes=episodes, seed=seed)
    before = np.asarray(usage.returns)
    mean_before = float(before.mean())
    drop = set(usage.never_fired)
    if len(drop) == len(policy):
        drop.discard(1)  # a policy keeps one rule; this one never fires, so it is harmless
    same = Policy(policy, fallback=policy.fallback)
    if not drop:
        return same, PruneReport(usage, (), False, None, mean_before, None)
    candidate = Policy(
        [rule for number, rule in enumerate(policy, start=1) if number not in drop],
        fallback=policy.fallback,
    )
    after = np.asarray(evaluate([candidate], spec, episodes=episodes, seed=seed))[0]
    unchanged = bool(np.array_equal(before, after))
    report = PruneReport(
        usage=usage,
        removed=tuple(sorted(drop)) if unchanged else (),
        pruned=unchanged,
        returns_unchanged=unchanged,
        mean_before=mean_before,
        mean_after=float(after.mean()),
    )
    return (candidate if unchanged else same), report


__all__ = [
    "PruneReport",
    "RuleUsage",
    "Trace",
    "TraceStep",
    "prune_unused",
    "rule_condition",
    "rule_usage",
    "run_episode",
    "trace",
]
