"""The settings of an evolution run: :class:`RunConfig`, TOML files and validation.

What each setting is, its default and its allowed values are declared once, in the run
schema (:mod:`basil_gp.base.settings`); this module makes the run's config of it.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

from ..base.errors import ConfigError
from ..base.settings import RUN_SETTINGS, TOML_KEYS, run_default, validate

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def _schema(name: str) -> Any:
    """A RunConfig field with the run schema's default
    (:func:`~basil_gp.base.settings.run_default`)."""
    value = run_default(name)
    if isinstance(value, (list, dict)):
        return field(default_factory=partial(run_default, name))
    return field(default=value)


@dataclass
class RunConfig:
    """Everything ``basil evolve`` takes; ``None`` means "the task's default".

    One field per run setting of the schema (:data:`basil_gp.base.settings.RUN_SETTINGS`),
    with its default; what each sets, its allowed values and each task's value are
    there (and in the documentation's settings reference).

    Example:
        >>> RunConfig(env="CartPole-v1").with_defaults().population
        200
    """

    env: str = _schema("env")
    env_kwargs: dict = _schema("env_kwargs")
    variables: list[str] | None = _schema("variables")
    actions: list[str] | None = _schema("actions")
    rules: int | None = _schema("rules")
    max_rules: int | None = _schema("max_rules")
    max_predicates: int | None = _schema("max_predicates")
    lam: float | None = _schema("lam")
    population: int | None = _schema("population")
    generations: int | None = _schema("generations")
    episodes: int | None = _schema("episodes")
    elites: int | None = _schema("elites")
    cxpb: float = _schema("cxpb")
    mutpb: float = _schema("mutpb")
    descriptor: str = _schema("descriptor")
    seed: int = _schema("seed")
    init: list[str] = _schema("init")
    target: float | None = _schema("target")
    patience: int | None = _schema("patience")
    step_budget: int | None = _schema("step_budget")
    validation_episodes: int | None = _schema("validation_episodes")
    confirm: int | None = _schema("confirm")
    confirm_episodes: int | None = _schema("confirm_episodes")
    horizon: int | None = _schema("horizon")
    improve: int | None = _schema("improve")
    improve_starts: int | None = _schema("improve_starts")
    tune: int | None = _schema("tune")
    improve_every: int | None = _schema("improve_every")
    improve_stall: int | None = _schema("improve_stall")
    restart: int | None = _schema("restart")
    iterate_every: int | None = _schema("iterate_every")
    test_episodes: int = _schema("test_episodes")
    test_elites: int | None = _schema("test_elites")
    checkpoint_every: int = _schema("checkpoint_every")
    workers: int | None = _schema("workers")
    dask: str | None = _schema("dask")

    def task(self):
        """The run's :class:`~basil_gp.TaskSpec`: the env id with its ``gymnasium.make``
        keyword arguments and the names of its variables and actions.

        Example:
            >>> RunConfig(env="CartPole-v1", actions=["left", "right"]).task().action_names
            ('left', 'right')
        """
        from ..base.tasks import get_task

        return get_task(
            self.env,
            env_kwargs=self.env_kwargs or None,
            obs_names=self.variables,
            action_names=self.actions,
        )

    def with_defaults(self, spec=None) -> RunConfig:
        """The config with the run settings its task gives (those left ``None``) set:
        the task's profile's (:func:`basil_gp.search.toolbox.task_profile`), else the
        schema's default. A task on Gymnasium's own envs, where a generation costs about a
        hundred times more, gets a smaller run on every core
        (:data:`~basil_gp.base.tasks.GYMNASIUM_DEFAULTS`); the archive is the same at any
        worker count. The toolbox settings stay ``None``: make_toolbox gives them.

        Example:
            >>> c = RunConfig(env="LunarLander-v3", generations=10).with_defaults()
            >>> c.population, c.generations, c.test_elites
            (30, 10, 0)
            >>> RunConfig(env="MountainCar-v0").with_defaults().patience
            120
        """
        from ..search.toolbox import task_profile

        unset = [s for s in RUN_SETTINGS.values()
                 if s.per_task and not s.in_toolbox and getattr(self, s.name) is None]
        if not unset:
            return self
        defaults = task_profile(spec if spec is not None else self.task()).defaults
        return replace(self, **{s.name: defaults.get(s.name, s.default) for s in unset})

    def n_elites(self) -> int:
        """K: the configured elites, else the paper's top 25 % of the population."""
        return self.elites if self.elites is not None else max(1, self.population // 4)  # type: ignore[operator]

    def toolbox_settings(self) -> dict:
        """The keywords for :func:`basil_gp.make_toolbox`: the run settings that are
        toolbox settings too (``None``: the task's default).

        Example:
            >>> settings = RunConfig(env="CartPole-v1", rules=3).toolbox_settings()
            >>> settings["n_rules"], settings["max_rules"], settings["lam"]
            (3, None, None)
        """
        settings = {s.keyword: getattr(self, s.name) for s in RUN_SETTINGS.values()
                    if s.in_toolbox}
        if self.rules is not None:
            settings["max_rules"] = None  # an exact count: max_rules follows it
        return settings

    def to_dict(self) -> dict:
        """Plain data (for ``config.json`` and reports)."""
        return asdict(self)

    def check(self) -> None:
        """Raise :class:`ConfigError` naming the key and the allowed values: each setting
        as the run schema allows it, then the settings that limit each other.

        Example:
            >>> RunConfig(env="CartPole-v1", population=10, elites=20).check()
            Traceback (most recent call last):
            ...
            basil_gp.ConfigError: elites (20) cannot exceed the population (10)
        """
        for setting in RUN_SETTINGS.values():
            validate(setting.key, getattr(self, setting.name))
        if self.elites is not None and self.population is not None and (
            self.elites > self.population
        ):
            raise ConfigError(
                f"elites ({self.elites}) cannot exceed the population ({self.population})"
            )
        if self.rules is not None and self.max_rules is not None:
            raise ConfigError("give either rules (an exact count) or max_rules, not both")
        self._check_episode_limits()

    def _check_episode_limits(self) -> None:
        """Search and confirmation episodes are drawn from 500,000 seeds without repeats;
        validation ones are 500,000 + i, below the test episodes' 1,000,000."""
        from ..search.evaluator import SEARCH_SEED_LIMIT

        confirming = self.confirm != 0  # None: the task's default, which may confirm
        search = (self.episodes or 0) + ((self.confirm_episodes or 20) if confirming else 0)
        if search > SEARCH_SEED_LIMIT:
            raise ConfigError(
                f"episodes (plus confirm_episodes) must be at most {SEARCH_SEED_LIMIT:,}, the "
                f"search episodes' seeds, got {search:,}"
            )
        if (self.validation_episodes or 0) > SEARCH_SEED_LIMIT:
            raise ConfigError(
                f"validation_episodes must be at most {SEARCH_SEED_LIMIT:,}, "
                f"got {self.validation_episodes:,}"
            )


def load_toml(path: str | Path) -> dict:
    """The settings in a TOML file, keys checked against the run schema.

    The keys are those of :data:`~basil_gp.base.settings.TOML_KEYS` (``lambda`` for
    RunConfig's ``lam``); a field's name (``lam``) and dashes for underscores
    (``max-rules``) are accepted too.

    Example:
        >>> import tempfile
        >>> path = Path(tempfile.mkdtemp()) / "run.toml"
        >>> _ = path.write_text('population = 50\\nlambda = 0.5\\nmax-rules = 3\\n')
        >>> load_toml(path)
        {'population': 50, 'lam': 0.5, 'max_rules': 3}
        >>> _ = path.write_text('popsize = 50\\n')
        >>> load_toml(path)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.ConfigError: ...run.toml: unknown key 'popsize'; allowed keys: ...
    """
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"no such config file: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config file {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path} is not valid TOML: {exc}") from None
    settings = {}
    for raw_key, value in data.items():
        key = raw_key.replace("-", "_")
        setting = TOML_KEYS.get(key) or RUN_SETTINGS.get(key)
        if setting is None:
            allowed = ", ".join(sorted(TOML_KEYS))
            raise ConfigError(f"{path}: unknown key {raw_key!r}; allowed keys: {allowed}")
        settings[setting.name] = value
    if "init" in settings and isinstance(settings["init"], str):
        settings["init"] = [settings["init"]]
    return settings
