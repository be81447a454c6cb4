"""basil-gp: evolve compact, readable rule-list policies (BASIL) with DEAP and MAP-Elites.

The package is layered, each layer importing only those before it:

- :mod:`basil_gp.base`: errors, task profiles, atomic files;
- :mod:`basil_gp.language`: policies, their text, the verifier, the exporters;
- :mod:`basil_gp.engine`: batched episodes (kernels, the generic path, action values,
  worker pools);
- :mod:`basil_gp.search`: operators, the archive, fitness, the DEAP toolbox, algorithms
  and value-guided edits;
- :mod:`basil_gp.app`: the ``basil`` command, runs, checkpoints, plots and rendering.

The names below are the public API.
"""

__version__ = "0.1.0"

from .app import plots
from .app.explain import prune_unused, rule_usage, trace
from .base.errors import (
    BasilError,
    ConfigError,
    MissingExtraError,
    PolicySyntaxError,
    PolicyTaskError,
    TaskError,
)
from .base.tasks import TaskSpec, check_policy_fits, get_task, threshold_sets
from .engine import Evaluation, evaluate
from .engine.parallel import WorkerError
from .language import export
from .language.policy import Policy, PolicyFitness, Predicate, Rule, complexity, n_rules
from .language.syntax import format_number, parse, unparse
from .language.verify import Lint, VerifyReport, lints, simplify, verify
from .search import algorithms, edits, operators, surrogate, tuning
from .search.archive import AddStatus, ArchiveStats, MapElites
from .search.edits import improve
from .search.evaluator import test_seeds, validation_seeds
from .search.toolbox import make_toolbox
from .search.tuning import tune

__all__ = [
    "AddStatus",
    "ArchiveStats",
    "BasilError",
    "ConfigError",
    "Evaluation",
    "Lint",
    "MapElites",
    "MissingExtraError",
    "Policy",
    "PolicyFitness",
    "PolicySyntaxError",
    "PolicyTaskError",
    "Predicate",
    "Rule",
    "TaskError",
    "TaskSpec",
    "VerifyReport",
    "WorkerError",
    "algorithms",
    "check_policy_fits",
    "complexity",
    "edits",
    "evaluate",
    "export",
    "format_number",
    "get_task",
    "improve",
    "lints",
    "make_toolbox",
    "n_rules",
    "operators",
    "parse",
    "plots",
    "prune_unused",
    "rule_usage",
    "simplify",
    "surrogate",
    "test_seeds",
    "threshold_sets",
    "trace",
    "tune",
    "tuning",
    "unparse",
    "validation_seeds",
    "verify",
]
