"""The settings of an evolution run: defaults, TOML files and validation."""

from __future__ import annotations

import math
import os
import sys
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from ..base.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@dataclass
class RunConfig:
    """Everything ``basil evolve`` takes; ``None`` means "the task's default".

    Example:
        >>> RunConfig(env="CartPole-v1").with_defaults().population
        200
    """

    env: str = ""
    env_kwargs: dict = field(default_factory=dict)
    variables: list[str] | None = None
    actions: list[str] | None = None
    rules: int | None = None
    max_rules: int | None = None
    max_predicates: int | None = None
    lam: float | None = None
    population: int | None = None
    generations: int | None = None
    episodes: int | None = None
    elites: int | None = None
    cxpb: float = 0.5
    mutpb: float = 0.9
    descriptor: str = "structure"
    seed: int = 0
    init: list[str] = field(default_factory=list)
    target: float | None = None
    patience: int | None = None
    validation_episodes: int | None = None
    confirm: int | None = None
    confirm_episodes: int | None = None
    horizon: int | None = None
    improve: int | None = None
    improve_every: int | None = None
    improve_stall: int | None = None
    restart: int | None = None
    iterate_every: int | None = None
    test_episodes: int = 1000
    test_elites: int | None = None
    checkpoint_every: int = 10
    workers: int | None = None
    dask: str | None = None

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
        """The config with the population, generations and workers its task defaults
        to set: 200 policies, up to 500 generations and one process on a native kernel;
        60, 35 and every core on Gymnasium's own envs, where a generation costs about a
        hundred times more (LunarLander-v3: 60 policies x 20 episodes and a round of
        policy iteration, about 15 s on two cores). The archive is the same at any
        worker count.

        Example:
            >>> c = RunConfig(env="LunarLander-v3", generations=10).with_defaults()
            >>> c.population, c.generations
            (60, 10)
        """
        from ..engine.rollouts import task_kernel

        if None not in (self.population, self.generations, self.workers):
            return self
        native = task_kernel(spec if spec is not None else self.task()) is not None
        population, generations = RUN_DEFAULTS["native" if native else "gymnasium"]
        workers = 1 if native else (os.cpu_count() or 1)
        return replace(
            self,
            population=self.population if self.population is not None else population,
            generations=self.generations if self.generations is not None else generations,
            workers=self.workers if self.workers is not None else workers,
        )

    def n_elites(self) -> int:
        """K: the configured elites, else the paper's top 25 % of the population."""
        return self.elites if self.elites is not None else max(1, self.population // 4)  # type: ignore[operator]

    def toolbox_settings(self) -> dict:
        """The keywords for :func:`basil_gp.make_toolbox`."""
        return {
            "n_rules": self.rules,
            "max_rules": self.max_rules if self.rules is None else None,
            "max_predicates": self.max_predicates,
            "lam": self.lam,
            "episodes": self.episodes,
            "descriptor": self.descriptor,
            "target": self.target,
            "validation_episodes": self.validation_episodes,
            "confirm": self.confirm,
            "confirm_episodes": self.confirm_episodes,
            "horizon": self.horizon,
            "improve_every": self.improve_every,
            "improve_stall": self.improve_stall,
            "restart": self.restart,
            "iterate_every": self.iterate_every,
        }

    def to_dict(self) -> dict:
        """Plain data (for ``config.json`` and reports)."""
        return asdict(self)

    def check(self) -> None:
        """Raise :class:`ConfigError` naming the key and the allowed values."""
        positive = ["test_episodes", "checkpoint_every"]
        optional_positive = [
            "workers",
            "population",
            "generations",
            "rules",
            "max_rules",
            "max_predicates",
            "episodes",
            "elites",
            "patience",
            "validation_episodes",
            "confirm_episodes",
            "test_elites",
        ]
        for key in positive + optional_positive:
            value = getattr(self, key)
            if value is None and key in optional_positive:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"{key} must be a whole number >= 1, got {value!r}")
        for key in ("improve", "improve_every", "improve_stall", "restart", "iterate_every",
                    "horizon"):
            value = getattr(self, key)
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int) or value < 0
            ):
                raise ConfigError(f"{key} must be a whole number >= 0, got {value!r}")
        if self.confirm is not None and (
            isinstance(self.confirm, bool) or not isinstance(self.confirm, int) or self.confirm < 0
        ):
            raise ConfigError(f"confirm must be a whole number >= 0, got {self.confirm!r}")
        for key in ("cxpb", "mutpb"):
            value = getattr(self, key)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not 0 <= value <= 1
            ):
                raise ConfigError(f"{key} must be a probability between 0 and 1, got {value!r}")
        if self.lam is not None and not (_is_number(self.lam) and 0 <= self.lam < math.inf):
            raise ConfigError(f"lambda must be a finite number >= 0, got {self.lam!r}")
        self._check_kinds()
        self._check_episode_limits()
        if self.descriptor not in ("structure", "behaviour"):
            raise ConfigError(
                f"descriptor must be one of 'structure', 'behaviour', got {self.descriptor!r}"
            )
        if self.elites is not None and self.population is not None and (
            self.elites > self.population
        ):
            raise ConfigError(
                f"elites ({self.elites}) cannot exceed the population ({self.population})"
            )
        if self.rules is not None and self.max_rules is not None:
            raise ConfigError("give either rules (an exact count) or max_rules, not both")
        if not isinstance(self.env_kwargs, dict):
            raise ConfigError(
                f"env_kwargs must be a table of gymnasium.make keyword arguments "
                f"(env_kwargs = {{ enable_wind = true }}), got {self.env_kwargs!r}"
            )
        for key in ("variables", "actions"):
            names = getattr(self, key)
            if names is not None and (
                not isinstance(names, list) or not all(isinstance(n, str) for n in names)
            ):
                raise ConfigError(f"{key} must be a list of names, got {names!r}")


    def _check_kinds(self) -> None:
        """The keys a TOML file could give a value of the wrong kind."""
        if not isinstance(self.env, str):
            raise ConfigError(f"env must be a task id such as 'CartPole-v1', got {self.env!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be a whole number >= 0, got {self.seed!r}")
        if not isinstance(self.init, list) or not all(isinstance(p, str) for p in self.init):
            raise ConfigError(f"init must be a list of policy files, got {self.init!r}")
        if self.target is not None and not (
            _is_number(self.target) and not math.isnan(self.target) and self.target > -math.inf
        ):
            raise ConfigError(f"target must be a number (inf: never stop on it), got "
                              f"{self.target!r}")
        if self.dask is not None and not isinstance(self.dask, str):
            raise ConfigError(f"dask must be a scheduler address, got {self.dask!r}")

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


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# (population, generations) by where a task runs
RUN_DEFAULTS = {"native": (200, 500), "gymnasium": (60, 35)}

_ALIASES = {"lambda": "lam", "max-rules": "max_rules", "env-kwargs": "env_kwargs"}


def load_toml(path: str | Path) -> dict:
    """The settings in a TOML file, keys checked against :class:`RunConfig`.

    ``lambda`` and dashed keys (``max-rules``) are accepted for ``lam`` and ``max_rules``.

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
    known = {f.name: f for f in fields(RunConfig)}
    settings = {}
    for raw_key, value in data.items():
        key = _ALIASES.get(raw_key, raw_key.replace("-", "_"))
        if key not in known:
            allowed = ", ".join(sorted(k if k != "lam" else "lambda" for k in known))
            raise ConfigError(f"{path}: unknown key {raw_key!r}; allowed keys: {allowed}")
        settings[key] = value
    if "init" in settings and isinstance(settings["init"], str):
        settings["init"] = [settings["init"]]
    return settings
