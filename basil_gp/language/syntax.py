"""The text form of a policy: the Lark parser built from ``grammar/policy.lark``,
``parse``, ``unparse`` and friendly syntax errors."""

from __future__ import annotations

import difflib
import functools
import math
import re
from pathlib import Path
from typing import cast

from lark import Lark, Token, Transformer, UnexpectedCharacters, UnexpectedInput, UnexpectedToken
from lark.exceptions import VisitError

from ..base.errors import PolicySyntaxError
from ..base.tasks import TaskSpec, check_policy_fits, get_task
from .policy import Op, Policy, Predicate, Rule

_PACKAGE = Path(__file__).resolve().parent.parent  # basil_gp/
_GRAMMAR_PLACES = (
    _PACKAGE / "grammar" / "policy.lark",  # inside an installed wheel
    _PACKAGE.parent / "grammar" / "policy.lark",  # a source checkout / editable install
)
MAX_INDEX_DIGITS = 9  # far beyond any task's state or actions; int() refuses 4,300
_KEYWORDS = {"IF": "if", "ELIF": "elif", "ELSE": "else", "THEN": "then", "AND": "and"}


def grammar_path() -> Path:
    """Where the grammar file lives (shipped inside the wheel, or in the checkout).

    Example:
        >>> path = grammar_path()
        >>> path.name, "start" in path.read_text(encoding="utf-8")
        ('policy.lark', True)
    """
    for place in _GRAMMAR_PLACES:
        if place.is_file():
            return place
    raise FileNotFoundError(  # pragma: no cover - a broken installation
        "basil-gp cannot find grammar/policy.lark; reinstall the package"
    )


@functools.lru_cache(maxsize=1)
def _parser() -> Lark:
    return Lark(
        grammar_path().read_text(encoding="utf-8"),
        parser="lalr",
        lexer="contextual",
        propagate_positions=True,
        maybe_placeholders=False,
    )


def parse(text: str, task: str | TaskSpec | None = None) -> Policy:
    """Parse policy text into a :class:`Policy`.

    Args:
        text: the policy in the basil-gp language.
        task: a task id or spec; with one, variables and actions may be written by name
            and the policy is checked to fit the task.

    Raises:
        PolicySyntaxError: text that does not follow the grammar (line, column, caret).
        PolicyTaskError: a dimension or action the task lacks.

    Example:
        >>> p = parse("if s[2] > -0.02 and s[3] > -0.3 then 1 else 0")
        >>> p.n_rules, p.complexity, p.fallback
        (1, 2, 0)
        >>> parse("if pole_angle > 0 then push_right else push_left", task="CartPole-v1")[0]
        Rule(predicates=(Predicate(dim=2, op='>', threshold=0.0),), action=1)
    """
    if not isinstance(text, str):
        raise TypeError(f"policy text must be a str, got {type(text).__name__}")
    spec = get_task(task) if task is not None else None
    if not _strip_comments(text).strip():
        raise _error(text, 1, 1, "empty policy", _hint_empty())
    policy = _fast_parse(text, spec)
    if policy is not None:
        if spec is not None:
            check_policy_fits(policy, spec)
        return policy
    try:
        tree = _parser().parse(text)
        policy = _ToPolicy(text, spec).transform(tree)
    except VisitError as exc:
        if isinstance(exc.orig_exc, PolicySyntaxError):
            raise exc.orig_exc from None
        raise  # pragma: no cover - a bug in the transformer
    except UnexpectedInput as exc:
        raise _explain(text, exc, spec) from None
    if spec is not None:
        check_policy_fits(policy, spec)
    return policy


def unparse(policy: Policy, task: str | TaskSpec | None = None, names: bool = False) -> str:
    """The canonical text of ``policy``: one clause per line, ``\\n``-terminated.

    Thresholds print in Python's shortest round-trip form; with ``names=True`` and a task
    that has names, variables and actions print by name.

    Example:
        >>> p = parse("if s[2] > -0.02 and s[3] > -0.30 then 1 else 0")
        >>> print(unparse(p), end="")
        if s[2] > -0.02 and s[3] > -0.3 then 1
        else 0
        >>> print(unparse(p, "CartPole-v1", names=True), end="")
        if pole_angle > -0.02 and pole_angular_velocity > -0.3 then push_right
        else push_left
    """
    spec = get_task(task) if (task is not None and names) else None

    def act(action: int) -> str:
        return spec.action_name(action) if spec is not None else str(action)

    lines = []
    for i, rule in enumerate(policy):
        keyword = "if" if i == 0 else "elif"
        cond = " and ".join(predicate_text(p, spec) for p in rule.predicates)
        lines.append(f"{keyword} {cond} then {act(rule.action)}")
    if not lines:
        raise ValueError("a policy needs at least one rule to be printed")
    lines.append(f"else {act(policy.fallback)}")
    return "\n".join(lines) + "\n"


def predicate_text(predicate: Predicate, spec: TaskSpec | None = None) -> str:
    """A predicate as the language writes it, with ``spec``'s variable names if given.

    Example:
        >>> from basil_gp import get_task
        >>> predicate_text(Predicate(2, ">", -0.020))
        's[2] > -0.02'
        >>> predicate_text(Predicate(2, ">", -0.020), get_task("CartPole-v1"))
        'pole_angle > -0.02'
    """
    name = spec.variable_name(predicate.dim) if spec is not None else f"s[{predicate.dim}]"
    return f"{name} {predicate.op} {format_number(predicate.threshold)}"


def format_number(value: float) -> str:
    """Python's shortest round-trip text of a float (``-0.0`` and ``1e-12`` included).

    Example:
        >>> format_number(0.30000000000000004), format_number(-0.0), format_number(1e-12)
        ('0.30000000000000004', '-0.0', '1e-12')
    """
    return repr(float(value))


# The fast path: the grammar's tokens (spaces and comments as Lark ignores them) read by
# one regular expression and a loop; anything it does not take goes to Lark, whose errors
# say what is wrong.
_FAST_TOKEN = re.compile(
    r"(?P<skip>(?:[ \t\f\r\n]+|#[^\n]*)+)"
    r"|(?P<num>[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)"
    r"|(?P<word>[A-Za-z_][A-Za-z0-9_]*)"
    r"|(?P<punct>[\[\]<>])"
)
_RESERVED = frozenset(("if", "elif", "else", "then", "and", "s"))


class _NotFast(Exception):
    """The fast path leaves this text to Lark."""


def _fast_tokens(text: str) -> list[str]:
    tokens, pos = [], 0
    for match in _FAST_TOKEN.finditer(text):
        if match.start() != pos:
            raise _NotFast
        pos = match.end()
        if match.lastgroup != "skip":
            tokens.append(match.group())
    if pos != len(text):
        raise _NotFast
    return tokens


def _fast_parse(text: str, spec: TaskSpec | None) -> Policy | None:
    """The policy of ``text`` without Lark (about ten times faster), or ``None`` where
    the text is not a plain, valid policy: then Lark parses it (and explains the error)."""
    try:
        tokens = _fast_tokens(text)
        return _FastReader(tokens, spec).policy()
    except (_NotFast, IndexError, ValueError):
        return None


class _FastReader:
    def __init__(self, tokens: list[str], spec: TaskSpec | None):
        self.tokens, self.pos, self.spec = tokens, 0, spec

    def take(self) -> str:
        token = self.tokens[self.pos]
        self.pos += 1
        return token

    def expect(self, word: str) -> None:
        if self.take() != word:
            raise _NotFast

    def policy(self) -> Policy:
        self.expect("if")
        rules = [self.rule()]
        while True:
            keyword = self.take()
            if keyword == "elif":
                rules.append(self.rule())
            elif keyword == "else":
                fallback = self.action()
                if self.pos != len(self.tokens):
                    raise _NotFast
                return Policy(rules, fallback=fallback)
            else:
                raise _NotFast

    def rule(self) -> Rule:
        predicates = [self.predicate()]
        while True:
            word = self.take()
            if word == "and":
                predicates.append(self.predicate())
            elif word == "then":
                return Rule(tuple(predicates), self.action())
            else:
                raise _NotFast

    def predicate(self) -> Predicate:
        word = self.take()
        if word == "s":
            self.expect("[")
            dim = self.index()
            self.expect("]")
        else:
            dim = self.name(word, "variable")
        op = self.take()
        if op not in ("<", ">"):
            raise _NotFast
        number = self.take()
        if not (number[0].isdigit() or number[0] in "+-."):
            raise _NotFast
        value = float(number)
        if not math.isfinite(value):
            raise _NotFast
        return Predicate(dim, cast(Op, op), value)

    def index(self) -> int:
        return self._digits(self.take())

    def action(self) -> int:
        token = self.take()
        if token[0].isdigit():
            return self._digits(token)
        return self.name(token, "action")

    @staticmethod
    def _digits(token: str) -> int:
        if not (token.isascii() and token.isdigit()) or len(token) > MAX_INDEX_DIGITS:
            raise _NotFast
        return int(token)

    def name(self, word: str, kind: str) -> int:
        if word in _RESERVED or not (word[0].isalpha() or word[0] == "_"):
            raise _NotFast
        spec = self.spec
        known = None
        if spec is not None:
            known = spec.obs_names if kind == "variable" else spec.action_names
        if not known or word not in known:
            raise _NotFast
        return known.index(word)


class _ToPolicy(Transformer):
    """Builds the data model bottom-up; the only code that knows the parse tree."""

    def __init__(self, text: str, spec: TaskSpec | None):
        super().__init__()
        self._text = text
        self._spec = spec

    def start(self, children):
        first, *middle, fallback = children
        return Policy([first, *middle], fallback=fallback)

    def if_clause(self, children):
        condition, action = children
        return Rule(tuple(condition), action)

    elif_clause = if_clause

    def else_clause(self, children):
        return children[0]

    def condition(self, children):
        return children

    def predicate(self, children):
        dim, op, number = children
        value = float(number)
        if not math.isfinite(value):
            raise _error(
                self._text,
                number.line,
                number.column,
                f"the number {number} is not finite",
                "thresholds must be finite numbers such as 0.5 or -1e-3",
            )
        return Predicate(dim, cast(Op, str(op)), value)

    def indexed(self, children):
        return self._index(children[0], "state variable")

    def named(self, children):
        return self._lookup(children[0], "variable")

    def action_index(self, children):
        return self._index(children[0], "action")

    def _index(self, token: Token, kind: str) -> int:
        if len(token) > MAX_INDEX_DIGITS:
            raise _error(
                self._text,
                token.line,
                token.column,
                f"the {kind} index {token[:12]}... has {len(token):,} digits",
                f"{kind}s are numbered 0, 1, 2, ... (at most {MAX_INDEX_DIGITS} digits)",
            )
        return int(token)

    def action_name(self, children):
        return self._lookup(children[0], "action")

    def _lookup(self, token: Token, kind: str) -> int:
        spec = self._spec
        known = None
        if spec is not None:
            known = spec.obs_names if kind == "variable" else spec.action_names
        if known and str(token) in known:
            return known.index(str(token))
        if known and spec is not None:
            close = difflib.get_close_matches(str(token), known, n=3, cutoff=0.6)
            hint = f"did you mean {_quote_list(close)}? " if close else ""
            hint += f"{spec.id} names its {kind}s: {', '.join(known)}"
        elif kind == "variable":
            if spec:
                hint = f"{spec.id} has no variable names: write variables as s[0], s[1], "
                hint += "..., or name them (--variables a,b,... or obs_names=[...])"
            else:
                hint = "without a task, write variables as s[0], s[1], ...; with a task "
                hint += "(--env) documented names such as pole_angle work too"
        else:
            if spec:
                hint = f"{spec.id} has no action names: write actions as integers 0, 1, "
                hint += "..., or name them (--actions a,b,... or action_names=[...])"
            else:
                hint = "without a task, write actions as integers 0, 1, ...; with a task "
                hint += "(--env) documented names such as push_right work too"
        raise _error(self._text, token.line, token.column, f"unknown {kind} name '{token}'", hint)


def _quote_list(names) -> str:
    return " or ".join(f"'{n}'" for n in names)


def _strip_comments(text: str) -> str:
    return re.sub(r"#[^\n]*", "", text)


def _hint_empty() -> str:
    return "write at least one rule and a fallback, e.g. 'if s[0] > 0 then 1 else 0'"


def _error(
    text: str, line: int | None, column: int | None, reason: str, hint: str = ""
) -> PolicySyntaxError:
    line, column = line or 0, column or 0  # Lark's positions are optional in its types
    lines = text.split("\n")
    source_line = lines[line - 1] if 0 < line <= len(lines) else ""
    return PolicySyntaxError(
        reason, line=line, column=column, source_line=source_line.rstrip("\r"), hint=hint
    )


def _explain(text: str, exc: UnexpectedInput, spec: TaskSpec | None) -> PolicySyntaxError:
    """Turn a Lark error into one message with line, column, caret and a hint."""
    line, column = exc.line, exc.column
    if isinstance(exc, UnexpectedCharacters):
        pos = exc.pos_in_stream
        assert pos is not None  # always set on UnexpectedCharacters
        two = text[pos - 1 : pos + 1] if pos > 0 else ""
        if two in (">=", "<="):
            return _error(text, line, column - 1, f"unsupported operator '{two}'", _hint_ops())
        if text[pos : pos + 2] in ("==", "!=", "=<", "=>") or text[pos] == "=":
            op = text[pos : pos + 2] if text[pos : pos + 2] in ("==", "!=") else text[pos]
            return _error(text, line, column, f"unsupported operator '{op}'", _hint_ops())
        if text[pos] == "!":
            return _error(text, line, column, "unsupported operator '!'", _hint_ops())
        return _error(
            text,
            line,
            column,
            f"unexpected character {text[pos]!r}",
            "a policy is 'if COND then ACTION', any 'elif COND then ACTION', 'else ACTION'",
        )
    assert isinstance(exc, UnexpectedToken)
    expected = set(exc.expected) - {"$END"}
    token = exc.token
    at_end = token.type == "$END"
    if at_end:
        line, column = _end_position(text)
    found = "the end of the policy" if at_end else f"'{token}'"
    if "ELSE" in expected and "THEN" not in expected:
        return _error(
            text,
            line,
            column,
            f"missing 'else' before {found}",
            "a policy ends with a fallback: 'else ACTION', e.g. 'else 0'",
        )
    if "THEN" in expected:
        return _error(
            text,
            line,
            column,
            f"missing 'then' before {found}",
            "a rule reads 'if COND then ACTION'; join predicates with 'and'",
        )
    if "NUMBER" in expected:
        return _error(text, line, column, f"expected a number, found {found}", "e.g. 's[0] > 0.5'")
    if "OP" in expected:
        return _error(text, line, column, f"expected '<' or '>', found {found}", _hint_ops())
    if expected & {"NAME", "INDEX", "S"}:
        if "S" in expected:
            return _error(
                text,
                line,
                column,
                f"expected a variable, found {found}",
                "write a variable as s[0], s[1], ... (or by name with a task)",
            )
        return _error(
            text,
            line,
            column,
            f"expected an action, found {found}",
            "an action is an integer such as 0 or 1 (or an action name with a task)",
        )
    if "IF" in expected:
        return _error(
            text,
            line,
            column,
            f"expected 'if', found {found}",
            "a policy starts with 'if COND then ACTION'",
        )
    if not expected and not at_end:
        return _error(
            text,
            line,
            column,
            f"unexpected {found} after the fallback",
            "'else ACTION' ends the policy; move any further rule before it as 'elif'",
        )
    words = ", ".join(sorted(_KEYWORDS.get(e, e) for e in expected))
    return _error(text, line, column, f"unexpected {found}; expected one of: {words}")


def _hint_ops() -> str:
    return "only '<' and '>' exist in the policy language (no '>=', '<=', '==' or '!=')"


def _end_position(text: str) -> tuple[int, int]:
    """Line and column just after the last token (comments and spaces skipped)."""
    stripped = _strip_comments(text).rstrip()
    line = stripped.count("\n") + 1
    column = len(stripped) - (stripped.rfind("\n") + 1) + 1
    return line, column
