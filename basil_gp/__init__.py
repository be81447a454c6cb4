"""basil-gp: evolve compact, readable rule-list policies (BASIL) with DEAP and MAP-Elites."""

__version__ = "0.1.0"

from . import algorithms, export, improve, plots
from .archive import AddStatus, ArchiveStats, MapElites
from .engine import Evaluation, evaluate
from .errors import (
    BasilError,
    ConfigError,
    MissingExtraError,
    PolicySyntaxError,
    PolicyTaskError,
    TaskError,
)
from .evaluation import test_seeds, validation_seeds
from .explain import prune_unused, rule_usage, trace
from .language import format_number, parse, unparse
from .parallel import WorkerError
from .policy import Policy, PolicyFitness, Predicate, Rule, complexity, n_rules
from .tasks import TaskSpec, check_policy_fits, get_task, threshold_sets
from .toolbox import make_toolbox
from .verify import Lint, VerifyReport, lints, simplify, verify

__all__ = [
    "WorkerError",
    "prune_unused",
    "rule_usage",
    "trace",
    "Evaluation",
    "evaluate",
    "Lint",
    "VerifyReport",
    "lints",
    "simplify",
    "verify",
    "AddStatus",
    "ArchiveStats",
    "MapElites",
    "algorithms",
    "export",
    "improve",
    "plots",
    "test_seeds",
    "validation_seeds",
    "make_toolbox",
    "BasilError",
    "ConfigError",
    "MissingExtraError",
    "Policy",
    "PolicyFitness",
    "PolicySyntaxError",
    "PolicyTaskError",
    "Predicate",
    "Rule",
    "TaskError",
    "TaskSpec",
    "check_policy_fits",
    "complexity",
    "format_number",
    "get_task",
    "n_rules",
    "parse",
    "threshold_sets",
    "unparse",
]
