"""Check a policy and make it smaller: round trip, fit to a task, lints, ``simplify``.

Each rule's condition is read as a box: per state variable it names, an open interval
``(lower, upper)`` (``-inf`` / ``inf`` where the rule sets no bound). A state is in the box
when every variable the rule names is a number (not NaN) inside its interval; variables
the rule does not name may be anything, NaN included. This is exactly ``Rule.fires``,
infinities and NaN included, so every lint below is exact and conservative: it is
reported only when it holds on every state, and ``simplify`` removes only what the lints
report.

With a task whose observations are never NaN (``TaskSpec.finite_observations``: all of
Gymnasium's tasks here), a rule's failure says something too: ``s[5] < 0`` failing means
``s[5] >= 0``. The states that reach a rule are then a union of boxes (the whole space
less every earlier rule's box), and three more lints follow from it:

- ``implied-by-earlier``: a predicate that holds on every state that reaches its rule
  and meets the rule's other predicates (``elif s[5] > -26`` after ``if s[5] < 0``).
- ``always-fires``: a rule whose every predicate is so implied: it fires on every state
  that reaches it, so its action becomes the fallback and the rule goes.
- ``unreachable-rule``: a rule that no state reaching it meets (the earlier rules
  together cover its box), or one after a rule that always fires.

Without a finite domain (no task, or a task that opts out), these are not reported: on a
NaN observation every comparison fails, so a failed rule implies nothing.

The lints, by ``kind``:

- ``duplicate-predicate``: a predicate equal to an earlier one in the same rule.
- ``implied-predicate``: a predicate implied by a stronger one in the same rule
  (``s[0] > 0.3`` next to ``s[0] > 0.5``).
- ``never-holds``: a condition that is empty over the reals (lower >= upper).
- ``shadowed-rule``: a rule whose box lies inside an earlier rule's box, so the earlier
  rule always fires first.
- ``subsumed-rule``: a rule whose box lies inside the box of the next rule that stays,
  which picks the same action: without it, its states reach that rule and get the same
  action.
- ``repeats-fallback``: a trailing rule that picks the fallback's action anyway.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..base.errors import PolicySyntaxError, PolicyTaskError
from ..base.tasks import TaskSpec, get_task, policy_task_problems
from ..base.text import plural
from .policy import Policy, Predicate, Rule
from .syntax import parse, predicate_text, unparse

__all__ = ["KINDS", "Lint", "VerifyReport", "lints", "simplify", "verify"]

KINDS: tuple[str, ...] = (
    "duplicate-predicate",
    "implied-predicate",
    "never-holds",
    "shadowed-rule",
    "subsumed-rule",
    "repeats-fallback",
    "implied-by-earlier",
    "always-fires",
    "unreachable-rule",
)
"""Every lint kind, in the order a rule's lints are listed."""

FINITE_KINDS: tuple[str, ...] = ("implied-by-earlier", "always-fires", "unreachable-rule")
"""The lint kinds that need observations that are never NaN (a finite domain)."""

Box = dict[int, tuple[float, float]]
# (lower, lower included, upper, upper included): a failed predicate includes its bound
Interval = tuple[float, bool, float, bool]
FREE: Interval = (-math.inf, False, math.inf, False)
Region = list[dict[int, Interval]]  # a union of disjoint boxes; a missing dim is FREE
# Boxes a region may split into before the finite-domain lints stop looking (they then
# report nothing more for the rest of the policy: conservative, never wrong)
MAX_PIECES = 5000


@dataclass(frozen=True, slots=True)
class Lint:
    """One finding of :func:`verify`: something ``simplify`` can remove.

    Attributes:
        rule: 1-based number of the rule.
        kind: a stable identifier, one of :data:`KINDS`.
        message: what was found, in words.
        predicate: 1-based position of the predicate in the rule for the predicate
            lints (``duplicate-predicate``, ``implied-predicate``), else ``None``
            (the whole rule can go).

    Example:
        >>> print(Lint(2, "duplicate-predicate", "duplicate predicate s[5] > 0.0", 3))
        rule 2: duplicate predicate s[5] > 0.0 (warning)
    """

    rule: int
    kind: str
    message: str
    predicate: int | None = None

    def __str__(self) -> str:
        return f"rule {self.rule}: {self.message} (warning)"


@dataclass
class VerifyReport:
    """What :func:`verify` found; ``format()`` (or ``str``) is what ``basil verify`` prints.

    Attributes:
        valid: the text parsed, the policy prints and parses back to itself, the printed
            text is a fixed point, and (with a task) every dimension and action exists.
        errors: why it is not valid, in words (a syntax error with line, column and caret).
        lints: warnings: what :func:`simplify` would remove; they do not make it invalid.
        text: the canonical text of the policy, or ``None`` when there is none.
        policy: the policy checked, or ``None`` when the text did not parse.
        task: the task id checked against, or ``None``.
        checks: each check run, in order, with whether it passed.

    Example:
        >>> print(verify("if s[0] > 0.5 then 1 else 0", task="CartPole-v1"))
        syntax: ok
        round trip: ok
        fixed point: ok
        task CartPole-v1: ok
        valid: 0 errors, 0 warnings
    """

    valid: bool
    errors: list[str] = field(default_factory=list)
    lints: list[Lint] = field(default_factory=list)
    text: str | None = None
    policy: Policy | None = None
    task: str | None = None
    checks: list[tuple[str, bool]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Same as ``valid``: no errors (lints are warnings and do not count)."""
        return self.valid

    @property
    def clean(self) -> bool:
        """Valid and without a single lint."""
        return self.valid and not self.lints

    def format(self) -> str:
        """One line per check, then each error, each lint, and a summary line."""
        lines = [f"{name}: {'ok' if passed else 'failed'}" for name, passed in self.checks]
        lines += [f"error: {error}" for error in self.errors]
        lines += [str(lint) for lint in self.lints]
        verdict = "valid" if self.valid else "invalid"
        lines.append(
            f"{verdict}: {plural(len(self.errors), 'error')}, "
            f"{plural(len(self.lints), 'warning')}"
        )
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.format()


def verify(text_or_policy: str | Policy, task: str | TaskSpec | None = None) -> VerifyReport:
    """Check a policy: syntax, round trip, fixed point, fit to ``task``, and lints.

    Problems with the policy (a syntax error included) are reported, never raised.

    Args:
        text_or_policy: policy text (names resolved with ``task``) or a :class:`Policy`.
        task: a task id or spec to check dimensions and actions against.

    Raises:
        TaskError: ``task`` is not a task basil-gp knows.
        TypeError: neither text nor a policy.

    Example:
        >>> report = verify("if s[0] > 0.3 and s[0] > 0.5 then 1 else 0")
        >>> report.valid, [lint.kind for lint in report.lints]
        (True, ['implied-predicate'])
        >>> print(report.lints[0])
        rule 1: predicate s[0] > 0.3 is implied by s[0] > 0.5 (warning)
        >>> bad = verify("if s[0] > 0.5 1 else 0")
        >>> bad.valid, bad.errors[0].splitlines()[0]
        (False, "line 1, column 15: missing 'then' before '1'")
    """
    spec = get_task(task) if task is not None else None
    report = VerifyReport(valid=True, task=spec.id if spec is not None else None)
    if isinstance(text_or_policy, str):
        policy = _parse_for_report(text_or_policy, spec, report)
        if policy is None:
            report.valid = False
            return report
    elif isinstance(text_or_policy, Policy):
        policy = text_or_policy
    else:
        raise TypeError(
            f"verify takes policy text or a Policy, got {type(text_or_policy).__name__}"
        )
    report.policy = policy
    _check_round_trip(policy, report)
    if spec is not None:
        problems = policy_task_problems(policy, spec)
        report.checks.append((f"task {spec.id}", not problems))
        report.errors += problems
    report.lints = lints(policy, finite=_finite(spec, None))
    report.valid = not report.errors
    return report


def simplify(
    policy: Policy, task: str | TaskSpec | None = None, *, finite: bool | None = None
) -> Policy:
    """An equivalent policy without what :func:`verify` lints: same action on every state.

    Removes duplicated and implied predicates, rules that never hold, rules an earlier
    rule shadows, and trailing rules that repeat the fallback; with a finite domain also
    predicates the earlier rules' failures imply, rules that always fire (their action
    becomes the fallback) and rules no state reaches. Repeated until nothing is left to
    remove. A policy keeps at least one rule: if every rule could go, the first rule
    that can fire and repeats the fallback stays (it picks the fallback either way; it
    is not linted); if no rule can fire at all, the first rule stays (it never fires) and
    keeps its ``never-holds`` lint. The result is a new policy (no fitness); ``policy``
    is not changed.

    Args:
        policy: the policy to simplify.
        task: its task: the finite-domain lints apply where the task's observations are
            never NaN (``TaskSpec.finite_observations``).
        finite: whether observations are never NaN, in place of the task's say (no task
            and no ``finite``: NaN may occur, as ``Policy.act`` allows).

    Example:
        >>> p = parse("if s[0] > 0.3 and s[0] > 0.5 then 1\\nelif s[0] > 0.7 then 2\\nelse 0")
        >>> print(unparse(simplify(p)), end="")
        if s[0] > 0.5 then 1
        else 0
        >>> p = parse("if s[5] < 0 then 0 elif s[4] > 1 then 2 elif s[5] > -26 then 1 else 2")
        >>> print(unparse(simplify(p, "Acrobot-v1")), end="")
        if s[5] < 0.0 then 0
        elif s[4] > 1.0 then 2
        else 1
    """
    finite = _finite(get_task(task) if task is not None else None, finite)
    current = policy
    for _ in range(len(policy) + 2):  # each pass removes something, or is the last
        simpler = _apply(current, lints(current, finite=finite))
        if simpler == current:
            break
        current = simpler
    return Policy(list(current), fallback=current.fallback)


def _finite(spec: TaskSpec | None, finite: bool | None) -> bool:
    if finite is not None:
        return bool(finite)
    return bool(spec is not None and spec.finite_observations)


def _apply(policy: Policy, found: list[Lint]) -> Policy:
    """``policy`` without what ``found`` reports (see :func:`simplify`)."""
    drop_rules = {lint.rule for lint in found if lint.predicate is None}
    drop_predicates = {(lint.rule, lint.predicate) for lint in found if lint.predicate}
    fallback = policy.fallback
    always = [lint.rule for lint in found if lint.kind == "always-fires"]
    if always:
        fallback = policy[always[0] - 1].action
    if policy and len(drop_rules) == len(policy):
        if always:
            return policy  # never the case after the NaN-safe lints; kept whole if it were
        drop_rules.discard(1)  # every rule never holds: keep one, it never fires
    rules = [
        Rule(
            tuple(
                pred
                for k, pred in enumerate(rule.predicates, start=1)
                if (number, k) not in drop_predicates
            ),
            rule.action,
        )
        for number, rule in enumerate(policy, start=1)
        if number not in drop_rules
    ]
    return Policy(rules, fallback=fallback)


def lints(policy: Policy, *, finite: bool = False) -> list[Lint]:
    """Every lint of ``policy``, by rule, predicate lints first (see the module notes).

    Args:
        policy: the policy to check.
        finite: observations are never NaN, so the finite-domain lints apply too.

    Example:
        >>> [str(x) for x in lints(parse("if s[1] > 0 then 2 elif s[1] > 1 then 0 else 1"))]
        ['rule 2: never fires: rule 1 comes first and holds wherever rule 2 does (warning)']
        >>> p = parse("if s[5] < 0 then 0 elif s[5] > -26 then 1 else 2")
        >>> lints(p), [lint.kind for lint in lints(p, finite=True)]
        ([], ['implied-by-earlier', 'always-fires'])
    """
    found = _nan_safe_lints(policy)
    if finite:
        found += _finite_lints(policy, found)
        found.sort(key=lambda lint: (lint.rule, KINDS.index(lint.kind), lint.predicate or 0))
    return found


def _nan_safe_lints(policy: Policy) -> list[Lint]:
    """The lints that hold whatever the observations, NaN included."""
    boxes = [_box(rule) for rule in policy]
    found: list[Lint] = []
    dead: set[int] = set()
    for i, rule in enumerate(policy):
        number = i + 1
        found += _predicate_lints(rule, number)
        pair = _contradiction(rule)
        if pair is not None:
            low, high = pair
            found.append(
                Lint(
                    number,
                    "never-holds",
                    f"never holds: {predicate_text(low)} and {predicate_text(high)} cannot "
                    "both be true",
                )
            )
            dead.add(i)
            continue
        earlier = next((j for j in range(i) if _inside(boxes[i], boxes[j])), None)
        if earlier is not None:
            found.append(
                Lint(
                    number,
                    "shadowed-rule",
                    f"never fires: rule {earlier + 1} comes first and holds wherever "
                    f"rule {number} does",
                )
            )
            dead.add(i)
    trailing = _trailing_fallback_lints(policy, dead)
    found += trailing + _subsumed_lints(policy, boxes, dead | {x.rule - 1 for x in trailing})
    found.sort(key=lambda lint: (lint.rule, KINDS.index(lint.kind), lint.predicate or 0))
    return found


def _finite_lints(policy: Policy, found: list[Lint]) -> list[Lint]:
    """The finite-domain lints of what stays of ``policy`` once ``found`` is removed,
    numbered as ``policy`` numbers its rules and predicates."""
    gone_rules = {lint.rule for lint in found if lint.predicate is None}
    gone_predicates = {(lint.rule, lint.predicate) for lint in found if lint.predicate}
    if policy and len(gone_rules) == len(policy):
        return []  # the degenerate cases of simplify: nothing more to say
    new: list[Lint] = []
    reach: Region = [{}]  # the states that reach the current rule: all, at first
    after = None  # the rule that always fires, once one does
    for number, rule in enumerate(policy, start=1):
        if number in gone_rules:
            continue
        if after is not None:
            new.append(Lint(number, "unreachable-rule",
                            f"never fires: rule {after} always fires before it"))
            continue
        kept = [(k, p) for k, p in enumerate(rule.predicates, start=1)
                if (number, k) not in gone_predicates]
        preds = [p for _, p in kept]
        if not preds or len(reach) > MAX_PIECES:
            break  # a rule of no predicates already always fires; a region too large
        if not _restrict(reach, preds):
            new.append(Lint(number, "unreachable-rule",
                            "never fires: the earlier rules fire on every state where it "
                            "holds"))
            continue
        implied: list[tuple[int, Predicate]] = []
        keep: list[Predicate] = []
        for j, (k, pred) in enumerate(kept):
            others = keep + preds[j + 1 :]
            if _within(_restrict(reach, others), pred):
                implied.append((k, pred))
            else:
                keep.append(pred)
        for k, pred in implied:
            new.append(Lint(number, "implied-by-earlier",
                            f"predicate {predicate_text(pred)} always holds here: the earlier "
                            "rules failing imply it", k))
        if not keep and number > 1:
            new.append(Lint(number, "always-fires",
                            f"always fires once reached (the earlier rules failing imply "
                            f"its condition): its action {rule.action} can be the fallback"))
            after = number
            continue
        reach = _subtract(reach, preds)
    return new


def _half(pred: Predicate, holds: bool = True) -> Interval:
    """The values of ``s[pred.dim]`` where ``pred`` holds (or, ``holds=False``, fails)."""
    t = pred.threshold
    if (pred.op == ">") == holds:
        return (t, not holds, math.inf, False)
    return (-math.inf, False, t, not holds)


def _meet(a: Interval, b: Interval) -> Interval:
    lo, lo_in = max((a[0], not a[1]), (b[0], not b[1]))
    hi, hi_in = min((a[2], a[3]), (b[2], b[3]))
    return (lo, not lo_in, hi, hi_in)


def _empty(v: Interval) -> bool:
    return v[0] > v[2] or (v[0] == v[2] and not (v[1] and v[3]))


def _narrow(box: dict[int, Interval], pred: Predicate, holds: bool = True):
    """``box`` where ``pred`` holds (or fails), or ``None`` if nothing is left."""
    v = _meet(box.get(pred.dim, FREE), _half(pred, holds))
    if _empty(v):
        return None
    return {**box, pred.dim: v}


def _restrict(region: Region, preds) -> Region:
    """The part of ``region`` where every one of ``preds`` holds."""
    out = []
    for box in region:
        for pred in preds:
            box = _narrow(box, pred)
            if box is None:
                break
        else:
            out.append(box)
    return out


def _subtract(region: Region, preds) -> Region:
    """The part of ``region`` where some of ``preds`` fails, as disjoint boxes: for each
    ``k``, the first ``k`` hold and the ``k``-th fails."""
    out = []
    for box in region:
        for pred in preds:
            piece = _narrow(box, pred, holds=False)
            if piece is not None:
                out.append(piece)
            box = _narrow(box, pred)
            if box is None:
                break
    return out


def _within(region: Region, pred: Predicate) -> bool:
    """Whether ``pred`` holds on every state of ``region``."""
    return all(_narrow(box, pred, holds=False) is None for box in region)


def _parse_for_report(text: str, spec: TaskSpec | None, report: VerifyReport) -> Policy | None:
    """Parse ``text``; on failure record why in ``report`` and return ``None``."""
    try:
        policy = parse(text, task=spec)
    except PolicySyntaxError as exc:
        report.checks.append(("syntax", False))
        report.errors.append(str(exc))
        return None
    except PolicyTaskError as exc:
        report.checks.append(("syntax", True))
        try:  # without names, the policy parses anyway: list every problem, not the first
            return parse(text)
        except PolicySyntaxError:
            report.checks.append((f"task {spec.id}", False))  # type: ignore[union-attr]
            report.errors.append(str(exc))
            return None
    report.checks.append(("syntax", True))
    return policy


def _check_round_trip(policy: Policy, report: VerifyReport) -> None:
    """``parse(unparse(p)) == p``, and the printed text is a fixed point."""
    try:
        text = unparse(policy)
    except ValueError as exc:
        report.checks.append(("round trip", False))
        report.errors.append(f"cannot print the policy: {exc}")
        return
    report.text = text
    try:
        again = parse(text)
    except PolicySyntaxError as exc:
        report.checks.append(("round trip", False))
        report.errors.append(f"the printed policy does not parse: {exc}")
        return
    same = again == policy
    report.checks.append(("round trip", same))
    if not same:
        report.errors.append("parse(unparse(p)) differs from p")
    fixed = unparse(again) == text
    report.checks.append(("fixed point", fixed))
    if not fixed:
        report.errors.append("unparse(parse(text)) differs from the printed text")


def _box(rule: Rule) -> Box:
    """Per dimension the rule names, the open interval ``(lower, upper)`` it allows."""
    box: Box = {}
    for pred in rule.predicates:
        lower, upper = box.get(pred.dim, (-math.inf, math.inf))
        if pred.op == ">":
            lower = max(lower, pred.threshold)
        else:
            upper = min(upper, pred.threshold)
        box[pred.dim] = (lower, upper)
    return box


def _inside(inner: Box, outer: Box) -> bool:
    """Whether every state in ``inner`` is in ``outer`` (NaN and infinities included).

    ``outer`` must name every dimension it bounds in ``inner`` too: a dimension only
    ``outer`` names lets ``inner`` hold on NaN there, where ``outer`` does not.
    """
    return all(
        dim in inner and inner[dim][0] >= lower and inner[dim][1] <= upper
        for dim, (lower, upper) in outer.items()
    )


def _strongest(rule: Rule) -> dict[tuple[int, str], int]:
    """Per ``(dim, op)``, the index of the first predicate with the tightest threshold."""
    best: dict[tuple[int, str], int] = {}
    for k, pred in enumerate(rule.predicates):
        key = (pred.dim, pred.op)
        if key not in best:
            best[key] = k
            continue
        held = rule.predicates[best[key]].threshold
        if (pred.threshold > held) if pred.op == ">" else (pred.threshold < held):
            best[key] = k
    return best


def _contradiction(rule: Rule) -> tuple[Predicate, Predicate] | None:
    """The first lower and upper bound that leave nothing between them, if any."""
    best = _strongest(rule)
    for (dim, op), k in best.items():
        if op == ">" and (dim, "<") in best:
            low, high = rule.predicates[k], rule.predicates[best[(dim, "<")]]
            if low.threshold >= high.threshold:
                return low, high
    return None


def _predicate_lints(rule: Rule, number: int) -> list[Lint]:
    """Duplicated predicates, and predicates a stronger one in the rule implies."""
    best = _strongest(rule)
    found = []
    for k, pred in enumerate(rule.predicates):
        if pred in rule.predicates[:k]:
            found.append(
                Lint(number, "duplicate-predicate", f"duplicate predicate {predicate_text(pred)}",
                     k + 1)
            )
            continue
        strong = rule.predicates[best[(pred.dim, pred.op)]]
        if strong.threshold != pred.threshold:
            found.append(
                Lint(
                    number,
                    "implied-predicate",
                    f"predicate {predicate_text(pred)} is implied by {predicate_text(strong)}",
                    k + 1,
                )
            )
    return found


def _subsumed_lints(policy: Policy, boxes: list[Box], gone: set[int]) -> list[Lint]:
    """Rules inside the box of the next rule that stays, with its action.

    ``gone``: the rules other lints remove. Checked from the end, so a chain of such
    rules goes down to its last one, which holds wherever any of them does.
    """
    found = []
    nxt = None
    for i in reversed(range(len(policy))):
        if i in gone:
            continue
        if (
            nxt is not None
            and policy[i].action == policy[nxt].action
            and _inside(boxes[i], boxes[nxt])
        ):
            found.append(
                Lint(
                    i + 1,
                    "subsumed-rule",
                    f"can go: rule {nxt + 1} picks the same action and holds wherever "
                    f"rule {i + 1} does",
                )
            )
        else:
            nxt = i
    return found


def _trailing_fallback_lints(policy: Policy, dead: set[int]) -> list[Lint]:
    """Live rules at the end (dead ones skipped) that pick the fallback's action anyway.

    If every live rule is such a rule, the first one is kept (not linted): a policy
    needs one rule, and this one picks the fallback whether it fires or not.
    """
    trailing = []
    for i in reversed(range(len(policy))):
        if i in dead:
            continue
        if policy[i].action != policy.fallback:
            break
        trailing.append(i)
    else:  # no live rule with another action: keep the first live rule
        trailing = trailing[:-1]
    return [
        Lint(
            i + 1,
            "repeats-fallback",
            f"only repeats the fallback action {policy.fallback} at the end of the policy",
        )
        for i in sorted(trailing)
    ]



