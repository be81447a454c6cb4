"""The run schema: every setting of basil-gp declared once.

A :class:`Setting` gives a setting's name, kind, default, help and allowed values, and
where it applies: ``"run"`` (a :class:`~basil_gp.app.config.RunConfig` field, a TOML
key and a ``basil evolve`` flag), ``"toolbox"`` (a keyword of
:func:`~basil_gp.make_toolbox`) or ``"both"``. RunConfig's fields and checks,
make_toolbox's keywords and checks, the TOML keys, the flags with their help and the
settings reference of the documentation (:func:`reference_markdown`) are all made from
:data:`SETTINGS`. A task's own values come from its profile
(:data:`basil_gp.base.tasks.PROFILES`); a task on Gymnasium's envs gets
:data:`basil_gp.base.tasks.GYMNASIUM_DEFAULTS`.

Example:
    >>> SETTINGS["lam"].flag, SETTINGS["lam"].key, SETTINGS["rules"].keyword
    ('--lambda', 'lambda', 'n_rules')
    >>> print(help_text(SETTINGS["episodes"]))
    search episodes per policy and generation (default 5; MountainCar-v0 10, LunarLander-v3 20)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .checks import check_int
from .errors import ConfigError
from .tasks import (
    GYMNASIUM_DEFAULTS,
    HOLD_SECONDS,
    LAM_SHARE,
    PROFILES,
    VALIDATION_RANGE,
    VALIDATION_STEPS,
)

KINDS = ("int", "float", "choice", "text", "texts", "table", "any")
SCOPES = ("run", "toolbox", "both")


@dataclass(frozen=True)
class Setting:
    """One setting: what it is, its default, its allowed values and where it applies.

    Attributes:
        name: the RunConfig field (for a toolbox setting only, the make_toolbox keyword).
        kind: ``"int"``, ``"float"``, ``"choice"`` (one of ``choices``), ``"text"``,
            ``"texts"`` (a list of strings), ``"table"`` (a mapping) or ``"any"``
            (checked where it is used).
        default: the value where neither the user nor the task says otherwise.
        help: what it sets, in a few words (the flag's help, without the default).
        scope: ``"run"``, ``"toolbox"`` or ``"both"``.
        minimum, maximum: the bounds of a number, inclusive (``None``: none).
        choices: the values a ``"choice"`` takes.
        finite: whether a ``"float"`` must be finite (``False``: ``inf`` is allowed).
        per_task: ``None`` stands for the task's value (its profile's, else the
            default): RunConfig holds ``None`` until the run's task gives it.
        keyword: the make_toolbox keyword (``""``: not a toolbox setting).
        flag: the ``basil evolve`` flag (a name without dashes: a positional
            argument; ``""``: not a run setting).
        key: the TOML key (``""``: not a run setting).
        metavar: the flag's value in its help (``N``).
        default_text: the default in words, where it is not a plain value.
        gymnasium_text: the value a task on Gymnasium's envs gets, in words, where a
            rule (not one number) gives it.
        expect: what a valid value is, in words, for error messages (else from the kind
            and bounds).
    """

    name: str
    kind: str
    default: Any
    help: str
    scope: str = "both"
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    finite: bool = True
    per_task: bool = False
    keyword: str = ""
    flag: str = ""
    key: str = ""
    metavar: str = ""
    default_text: str = ""
    gymnasium_text: str = ""
    expect: str = ""

    @property
    def in_run(self) -> bool:
        """Whether it is a RunConfig field, a TOML key and a flag."""
        return self.scope in ("run", "both")

    @property
    def in_toolbox(self) -> bool:
        """Whether it is a keyword of make_toolbox."""
        return self.scope in ("toolbox", "both")

    @property
    def optional(self) -> bool:
        """Whether ``None`` is a valid value (the default, or the task's)."""
        return self.default is None or self.per_task


def _s(
    name: str,
    kind: str,
    default: Any,
    help: str,
    *,
    scope: str = "both",
    keyword: str = "",
    flag: str = "",
    key: str = "",
    **more: Any,
) -> Setting:
    """A :class:`Setting`, its keyword, flag and key filled in where it has them and
    they follow from its name (``max_rules``: ``--max-rules``)."""
    in_run, in_toolbox = scope in ("run", "both"), scope in ("toolbox", "both")
    return Setting(
        name=name,
        kind=kind,
        default=default,
        help=help,
        scope=scope,
        keyword=(keyword or name) if in_toolbox else "",
        flag=(flag or "--" + name.replace("_", "-")) if in_run else "",
        key=(key or name) if in_run else "",
        **more,
    )


# Every setting, in the order of RunConfig's fields, the help and the reference; then the
# settings of make_toolbox alone.
_ALL = (
    # -- the task
    _s("env", "text", "", "Gymnasium task id, e.g. CartPole-v1, or module:Env-v0 for an "
       "env that module registers (imported from the current directory or the Python path)",
       scope="run", flag="ENV", expect="a task id such as 'CartPole-v1'"),
    _s("env_kwargs", "table", {}, "keyword arguments for gymnasium.make: a JSON object "
       "on the command line, '{\"enable_wind\": true}', a table in TOML",
       scope="run", metavar="JSON",
       expect="a table of gymnasium.make keyword arguments (env_kwargs = { enable_wind = "
       "true })"),
    _s("variables", "texts", None, "names of the state variables, comma-separated, in "
       "order (x,velocity,...)", scope="run", metavar="NAMES",
       default_text="the task's documented names", expect="a list of names"),
    _s("actions", "texts", None, "names of the actions, comma-separated, in order",
       scope="run", metavar="NAMES", default_text="the task's documented names",
       expect="a list of names"),
    # -- the search space, the fitness and the population
    _s("rules", "int", None, "exact number of rules K; not with max_rules",
       minimum=1, keyword="n_rules", metavar="K", default_text="any number up to max_rules"),
    _s("max_rules", "int", 5, "at most K rules", minimum=1, per_task=True, metavar="K"),
    _s("max_predicates", "int", 2, "at most N predicates per rule", minimum=1,
       per_task=True, metavar="N"),
    _s("lam", "float", None, "penalty λ per predicate: fitness is the mean return less λ "
       "times the predicates", minimum=0, per_task=True, flag="--lambda", key="lambda",
       metavar="L", default_text=f"{LAM_SHARE * 100:g} % of the task's return scale (its "
       "time limit times the median |reward| of a random step)"),
    _s("population", "int", 200, "population size N", scope="run", minimum=1,
       per_task=True, metavar="N"),
    _s("generations", "int", 500, "most generations G", scope="run", minimum=1,
       per_task=True, metavar="G"),
    _s("episodes", "int", 5, "search episodes per policy and generation", minimum=1,
       per_task=True, metavar="N"),
    _s("elites", "int", None, "elites K bred from each generation", scope="run",
       minimum=1, metavar="K", default_text="a quarter of the population"),
    _s("cxpb", "float", 0.5, "crossover probability", scope="run", minimum=0, maximum=1,
       metavar="P"),
    _s("mutpb", "float", 0.9, "mutation probability", scope="run", minimum=0, maximum=1,
       metavar="P"),
    _s("descriptor", "choice", "structure", "archive descriptor: structure, (rules, mean "
       "|threshold|), or behaviour, the mean visited state; make_toolbox also takes a "
       "callable", choices=("structure", "behaviour")),
    _s("seed", "int", 0, "the run's seed: the same seed gives the same run, bit for bit",
       scope="run", minimum=0, metavar="S"),
    _s("init", "texts", (), "hand-written seed policies (files): the first population "
       "holds them, mutants of them (half) and random policies", scope="run",
       metavar="FILE", expect="a list of policy files"),
    # -- stopping, validation and confirmation
    _s("target", "float", None, "stop when the validation mean reaches R; inf: never",
       finite=False, metavar="R",
       default_text="the task's best possible return where known, else none",
       expect="a number (inf: never stop on it)"),
    _s("patience", "int", 60, "stop after N generations without progress on validation",
       scope="run", minimum=1, per_task=True, metavar="N"),
    _s("step_budget", "int", 0, "stop once the search has taken N steps in Gymnasium's "
       "envs (after the generation that reaches them; the native kernels' steps are "
       "not counted); 0: no budget", scope="run", minimum=0, per_task=True, metavar="N"),
    _s("validation_episodes", "int", 1000, "validation episodes (seeds 500,000 + i) that "
       "measure progress and choose the final policy", minimum=1, per_task=True,
       metavar="N", gymnasium_text=f"{VALIDATION_STEPS:,} steps over the time limit, "
       f"{VALIDATION_RANGE[0]:,} to {VALIDATION_RANGE[1]:,}"),
    _s("confirm", "int", 0, "the K fittest policies of each generation get confirm_episodes "
       "more episodes before they meet the archive; 0: none", minimum=0, per_task=True,
       metavar="K"),
    _s("confirm_episodes", "int", 20, "episodes of that confirmation", minimum=1,
       per_task=True, metavar="E"),
    _s("horizon", "int", 0, "search episodes end after H steps, validation and test ones "
       "never early; 0: the task's time limit", minimum=0, per_task=True, metavar="H"),
    # -- improvement and restarts
    _s("improve", "int", 0, "rounds of advantage-guided edits of the final policy; "
       "0: none", scope="run", minimum=0, per_task=True, metavar="N"),
    _s("improve_starts", "int", 1, "the final edits start from each of the N best "
       "distinct elites by validation (of the 10 x N fittest), the best result kept",
       scope="run", minimum=1, per_task=True, metavar="N"),
    _s("tune", "int", 8, "rounds of threshold tuning of the final policy: each threshold "
       "moved on a lattice ten times finer than its set, raced on fresh episodes; 0: none",
       scope="run", minimum=0, per_task=True, metavar="N"),
    _s("improve_every", "int", 0, "every K generations, advantage-guided edits of the "
       "best elite; 0: never", minimum=0, per_task=True, metavar="K"),
    _s("improve_stall", "int", 0, "after every K generations without progress on "
       "validation, rounds of advantage-guided edits of the best elite; 0: never",
       minimum=0, per_task=True, metavar="K"),
    _s("restart", "int", 0, "after every K generations without progress on validation, "
       "start again from random policies, the archive kept; 0: never", minimum=0,
       per_task=True, metavar="K"),
    _s("iterate_every", "int", 0, "every K generations, a round of policy iteration on "
       "action values from the best by validation of the fittest elites; 0: never",
       minimum=0, per_task=True, metavar="K"),
    # -- the held-out test and how a run runs
    _s("test_episodes", "int", 1000, "held-out test episodes (seeds 1,000,000 + i) of the "
       "report", scope="run", minimum=1, metavar="N"),
    _s("test_elites", "int", 50, "held-out test of only the N fittest elites in "
       "archive.json; 0: of none but the best policy", scope="run", minimum=0,
       per_task=True, metavar="N"),
    _s("checkpoint_every", "int", 10, "write a checkpoint every N generations",
       scope="run", minimum=1, metavar="N"),
    _s("workers", "int", 1, "local worker processes", scope="run", minimum=1,
       per_task=True, metavar="N", gymnasium_text="every core"),
    _s("dask", "text", None, "Dask scheduler address, tcp://host:8786", scope="run",
       metavar="ADDRESS", default_text="none, the workers are local",
       expect="a scheduler address (tcp://host:8786)"),
    # -- make_toolbox alone
    _s("init_rules", "int", None, "most rules of a random policy of the first population",
       scope="toolbox", minimum=1, default_text="max_rules"),
    _s("bins", "any", None, "archive cells along each descriptor axis", scope="toolbox",
       default_text="max_rules x 40 for structure, 10 a variable for behaviour"),
    _s("n_thresholds", "int", 21, "values a threshold may take per variable, where the "
       "task documents no ranges", scope="toolbox", minimum=1),
    _s("thresholds", "any", None, "per state variable, the values a threshold may take",
       scope="toolbox", default_text="the task's threshold sets"),
    _s("mutation_weights", "table", None, "relative weight of each mutation, by its name in "
       "operators.MUTATIONS", scope="toolbox", default_text="operators.DEFAULT_WEIGHTS"),
    _s("tournsize", "int", 3, "tournament size of select", scope="toolbox", minimum=1),
    _s("chunk_size", "int", 0, "policies per chunk of an evaluation sent to map; "
       "0: all in one", scope="toolbox", minimum=0),
    _s("jobs", "int", 1, "jobs a race or a validation is split into, its episodes too",
       scope="toolbox", minimum=1),
    _s("max_batch", "int", None, "most environments stepped at once", scope="toolbox",
       minimum=1, default_text="the engine's"),
    _s("stall_rounds", "int", 2, "most rounds of edits after each stall of improve_stall",
       scope="toolbox", minimum=1),
    _s("branch_points", "int", None, "most branch points per episode behind the action "
       "values of edits and policy iteration", scope="toolbox", minimum=1, per_task=True,
       default_text="no limit"),
    _s("branch_hold", "int", 1, "steps a branched action is held before the policy takes "
       "over", scope="toolbox", minimum=1, per_task=True,
       gymnasium_text=f"{HOLD_SECONDS:g} s of simulated time"),
    _s("branch_horizon", "int", 0, "steps a branched action's value counts after it; "
       "0: to the episode's end", scope="toolbox", minimum=0, per_task=True),
    _s("backend", "choice", "auto", "how native kernels run: auto (compiled where "
       "possible), numba (compiled, or an error), numpy, or gymnasium (Gymnasium's own "
       "envs); the returns are the same", scope="toolbox",
       choices=("auto", "numba", "numpy", "gymnasium")),
)

SETTINGS: dict[str, Setting] = {s.name: s for s in _ALL}
# The same settings by the names they go by elsewhere
RUN_SETTINGS: dict[str, Setting] = {s.name: s for s in _ALL if s.in_run}
TOOLBOX_SETTINGS: dict[str, Setting] = {s.keyword: s for s in _ALL if s.in_toolbox}
TOML_KEYS: dict[str, Setting] = {s.key: s for s in _ALL if s.in_run}


def find(name: str) -> Setting:
    """The setting called ``name``: its name, make_toolbox keyword or TOML key.

    Example:
        >>> find("n_rules").name, find("lambda").name
        ('rules', 'lam')
    """
    for table in (SETTINGS, TOOLBOX_SETTINGS, TOML_KEYS):
        if name in table:
            return table[name]
    raise ConfigError(f"unknown setting {name!r}; allowed: {', '.join(sorted(SETTINGS))}")


def run_default(name: str) -> Any:
    """RunConfig's default of setting ``name``: ``None`` where the task gives it, else the
    schema's default (a new list or dict for those).

    Example:
        >>> run_default("episodes"), run_default("cxpb"), run_default("init")
        (None, 0.5, [])
    """
    setting = RUN_SETTINGS[name]
    if setting.per_task:
        return None
    if isinstance(setting.default, (tuple, list)):
        return list(setting.default)
    if isinstance(setting.default, Mapping):
        return dict(setting.default)
    return setting.default


def validate(name: str, value: Any) -> Any:
    """``value`` if it is allowed for setting ``name``, else a :class:`ConfigError`
    naming the key (as ``name`` gives it), the value and the allowed values.

    Example:
        >>> validate("episodes", 10), validate("lambda", 0.5)
        (10, 0.5)
        >>> validate("episodes", 0)
        Traceback (most recent call last):
        ...
        basil_gp.ConfigError: episodes must be an integer >= 1, got 0
        >>> validate("cxpb", 1.5)
        Traceback (most recent call last):
        ...
        basil_gp.ConfigError: cxpb must be a number between 0 and 1, got 1.5
        >>> validate("descriptor", "colour")
        Traceback (most recent call last):
        ...
        basil_gp.ConfigError: descriptor must be one of 'structure', 'behaviour', got 'c...
    """
    setting = find(name)
    if value is None and setting.optional:
        return value
    if setting.kind == "int":
        number = check_int(value, name, minimum=_int_bound(setting.minimum), error=ConfigError)
        if setting.maximum is not None and number > setting.maximum:
            raise ConfigError(f"{name} must be {expected(setting)}, got {value!r}")
        return value
    if not _allowed(setting, value):
        raise ConfigError(f"{name} must be {expected(setting)}, got {value!r}")
    return value


def _int_bound(bound: float | None) -> int | None:
    return None if bound is None else int(bound)


def _allowed(setting: Setting, value: Any) -> bool:
    kind = setting.kind
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            return False
        if math.isinf(value) and (setting.finite or value < 0):
            return False
        low = -math.inf if setting.minimum is None else setting.minimum
        high = math.inf if setting.maximum is None else setting.maximum
        return low <= value <= high
    if kind == "choice":
        return isinstance(value, str) and value in setting.choices
    if kind == "text":
        return isinstance(value, str)
    if kind == "texts":
        return isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
    if kind == "table":
        return isinstance(value, Mapping) and all(isinstance(k, str) for k in value)
    return True  # "any": checked where it is used


def expected(setting: Setting) -> str:
    """What a valid value of ``setting`` is, in words.

    Example:
        >>> expected(SETTINGS["lam"]), expected(SETTINGS["horizon"])
        ('a finite number >= 0', 'an integer >= 0')
    """
    if setting.expect:
        return setting.expect
    low, high = setting.minimum, setting.maximum
    if setting.kind in ("int", "float"):
        if low is not None and high is not None:
            bounds = f" between {low:g} and {high:g}"
        elif low is not None:
            bounds = f" >= {low:g}"
        elif high is not None:
            bounds = f" <= {high:g}"
        else:
            bounds = ""
        if setting.kind == "int":
            return f"an integer{bounds}"
        finite = "finite " if setting.finite and (low is None or high is None) else ""
        return f"a {finite}number{bounds}"
    if setting.kind == "choice":
        return "one of " + ", ".join(repr(c) for c in setting.choices)
    return {"text": "a string", "texts": "a list of strings", "table": "a table"}.get(
        setting.kind, "a value"
    )


# -- help and reference -------------------------------------------------------------------


def format_value(value: Any) -> str:
    """A setting's value as the help and the reference show it.

    Example:
        >>> format_value(1.0), format_value(0.25), format_value(None), format_value(1000)
        ('1', '0.25', 'none', '1000')
        >>> format_value(15_000_000)  # a whole number past 10,000 in groups of three
        '15,000,000'
    """
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return ", ".join(format_value(v) for v in value)
    if isinstance(value, int) and abs(value) >= 10_000:
        return f"{value:,}"
    return str(value)


def default_words(setting: Setting) -> str:
    """The default of ``setting`` in words (empty where it has none to show).

    Example:
        >>> default_words(SETTINGS["episodes"]), default_words(SETTINGS["elites"])
        ('5', 'a quarter of the population')
    """
    if setting.default_text:
        return setting.default_text
    if setting.default is None or setting.default in ("", (), {}):
        return ""
    return format_value(setting.default)


def task_values(setting: Setting) -> list[tuple[str, Any]]:
    """``(task id, value)`` for each documented task whose profile sets ``setting`` to
    another value than its default.

    Example:
        >>> task_values(SETTINGS["episodes"])
        [('MountainCar-v0', 10), ('LunarLander-v3', 20)]
    """
    return [
        (profile.id, profile.defaults[setting.name])
        for profile in PROFILES.values()
        if setting.name in profile.defaults and profile.defaults[setting.name] != setting.default
    ]


def gymnasium_words(setting: Setting) -> str:
    """The value a task on Gymnasium's envs gets, in words, where it differs (empty where
    it does not).

    Example:
        >>> gymnasium_words(SETTINGS["population"]), gymnasium_words(SETTINGS["workers"])
        ('30', 'every core')
    """
    if setting.gymnasium_text:
        return setting.gymnasium_text
    if setting.name in GYMNASIUM_DEFAULTS:
        return format_value(GYMNASIUM_DEFAULTS[setting.name])
    return ""


def help_text(setting: Setting) -> str:
    """The help of ``setting``: what it sets, its default, and the tasks that change it.

    Example:
        >>> print(help_text(SETTINGS["population"]))
        population size N (default 200; on Gymnasium's envs 30)
    """
    parts = []
    if setting.default_text:
        parts.append(f"default: {setting.default_text}")
    elif default_words(setting):
        parts.append(f"default {default_words(setting)}")
    tasks = ", ".join(f"{task} {format_value(v)}" for task, v in task_values(setting))
    if tasks:
        parts.append(tasks)
    gymnasium = gymnasium_words(setting)
    if gymnasium:
        parts.append(f"on Gymnasium's envs {gymnasium}")
    return f"{setting.help} ({'; '.join(parts)})" if parts else setting.help


def _cell(text: str) -> str:
    """``text`` for a cell of a Markdown table."""
    return text.replace("|", "\\|")


def _code(text: str) -> str:
    return f"`{text}`" if text else ""


def _type_words(setting: Setting) -> str:
    if setting.kind in ("int", "float"):
        return expected(setting)
    if setting.kind == "choice":
        return " \\| ".join(f"`{c}`" for c in setting.choices)
    return {"text": "string", "texts": "list of strings", "table": "table"}.get(
        setting.kind, "see make_toolbox"
    )


def _per_task_words(setting: Setting) -> str:
    parts = [f"{task}: {format_value(v)}" for task, v in task_values(setting)]
    gymnasium = gymnasium_words(setting)
    if gymnasium:
        parts.append(f"on Gymnasium's envs: {gymnasium}")
    return "; ".join(parts)


def reference_markdown() -> str:
    """The settings reference as Markdown: a table of the run settings (flag, TOML key,
    make_toolbox keyword, type, default, per-task values, help), one of the settings of
    make_toolbox alone, and one of the documented tasks' profiles.

    Example:
        >>> text = reference_markdown()
        >>> "| `--lambda` | `lambda` | `lam` |" in text, "| `tournsize` |" in text
        (True, True)
    """
    lines = [
        "## Run settings",
        "",
        "`basil evolve` flags, keys of its TOML file (`--config`) and fields of "
        "`RunConfig`; those with a `make_toolbox` keyword are toolbox settings too.",
        "",
        "| flag | TOML key | `make_toolbox` | type | default | per task | what it sets |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in RUN_SETTINGS.values():
        lines.append(
            f"| {_code(s.flag)} | {_code(s.key)} | {_code(s.keyword)} | {_type_words(s)} "
            f"| {_cell(default_words(s))} | {_cell(_per_task_words(s))} | {_cell(s.help)} |"
        )
    lines += [
        "",
        "## Toolbox settings",
        "",
        "Keywords of `make_toolbox` alone (a script's, not the command's).",
        "",
        "| `make_toolbox` | type | default | per task | what it sets |",
        "|---|---|---|---|---|",
    ]
    for s in SETTINGS.values():
        if not s.in_run:
            lines.append(
                f"| {_code(s.keyword)} | {_type_words(s)} | {_cell(default_words(s))} "
                f"| {_cell(_per_task_words(s))} | {_cell(s.help)} |"
            )
    lines += [
        "",
        "## Tasks",
        "",
        "The documented tasks' profiles (`basil_gp.base.tasks.PROFILES`). Any other task runs "
        "on Gymnasium's envs with the derived defaults above, `s[i]` names (or "
        "`--variables`, `--actions`) and threshold sets from random rollouts.",
        "",
        "| task | variables | actions | kernel | solved at | behaviour descriptor | extra |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in PROFILES.values():
        names = p.obs_names or ()
        variables = ", ".join(names) if names else "`s[i]`"
        behaviour = ", ".join(names[d] if names else f"s[{d}]" for d in p.behaviour_dims)
        kernel = p.kernel or "none: Gymnasium's envs"
        lines.append(
            f"| `{p.id}` | {variables} | {', '.join(p.action_names or ()) or 'integers'} "
            f"| {kernel} | {format_value(p.reward_threshold)} | {behaviour} "
            f"| {p.extra or ''} |"
        )
    return "\n".join(lines) + "\n"
