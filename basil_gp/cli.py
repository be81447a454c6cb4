"""The ``basil`` command. Every user error is one message on stderr and exit status 2."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from . import __version__
from .errors import BasilError

_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


class UsageError(BasilError):
    """A command line that cannot run (missing file, bad option value)."""


def command(name: str):
    """Register ``run_<name>`` as the handler of ``basil <name>``."""

    def register(func):
        _COMMANDS[name] = func
        return func

    return register


def read_policy_text(path: str) -> str:
    """The text of a policy file, or a :class:`UsageError` that names the problem."""
    file = Path(path)
    try:
        return file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"no such file: {path}") from None
    except IsADirectoryError:
        raise UsageError(f"{path} is a directory, not a policy file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read {path}: {exc}") from None


def load_policy(path: str, env: str | None = None):
    """Parse the policy file at ``path`` (names resolved against ``env``)."""
    from .language import parse

    return parse(read_policy_text(path), task=env)


@command("verify")
def run_verify(args: argparse.Namespace) -> int:
    from .verify import verify

    if args.env is not None:
        from .tasks import get_task

        get_task(args.env)
    report = verify(read_policy_text(args.file), task=args.env)
    print(report.format() if hasattr(report, "format") else report)
    return 0 if report.ok else 1


@command("simplify")
def run_simplify(args: argparse.Namespace) -> int:
    from .language import unparse
    from .verify import simplify

    policy = load_policy(args.file, args.env)
    print(unparse(simplify(policy), task=args.env, names=args.names), end="")
    return 0


@command("eval")
def run_eval(args: argparse.Namespace) -> int:
    import numpy as np

    from .engine import evaluate
    from .tasks import get_task

    spec = get_task(args.env)
    policy = load_policy(args.file, spec)
    if args.episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {args.episodes}")
    returns = evaluate([policy], spec, episodes=args.episodes, seed=args.seed)[0]
    result = {
        "env": spec.id,
        "episodes": int(args.episodes),
        "seed": int(args.seed),
        "mean": float(np.mean(returns)),
        "std": float(np.std(returns)),
        "min": float(np.min(returns)),
        "max": float(np.max(returns)),
        "solved": bool(
            spec.reward_threshold is not None and np.mean(returns) >= spec.reward_threshold
        ),
    }
    if args.json:
        print(json.dumps(result))
        return 0
    threshold = spec.reward_threshold
    print(f"env       {result['env']}")
    last = args.seed + args.episodes - 1
    print(f"episodes  {result['episodes']} (reset seeds {args.seed} to {last})")
    print(f"mean      {result['mean']:.3f} ± {result['std']:.3f} (std)")
    print(f"min, max  {result['min']:.1f}, {result['max']:.1f}")
    mark = "yes" if result["solved"] else "no"
    print(f"solved    {mark} (reward threshold {threshold})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``basil`` command."""
    parser = argparse.ArgumentParser(
        prog="basil",
        description="Evolve, check and run compact rule-list policies (BASIL).",
    )
    parser.add_argument("--version", action="version", version=f"basil-gp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("verify", help="check a policy file: round trip, task fit, lints")
    p.add_argument("file", help="policy file in the basil-gp language")
    p.add_argument("--env", help="Gymnasium task id: allows names and checks the policy fits")

    p = sub.add_parser("simplify", help="print the simplified canonical text of a policy")
    p.add_argument("file")
    p.add_argument("--env", help="Gymnasium task id (for names)")
    p.add_argument("--names", action="store_true", help="print variables and actions by name")

    p = sub.add_parser("eval", help="evaluate a policy on held-out episodes")
    p.add_argument("file")
    p.add_argument("--env", required=True, help="Gymnasium task id, e.g. CartPole-v1")
    p.add_argument("--episodes", type=int, default=1000, help="number of episodes (1000)")
    p.add_argument("--seed", type=int, default=1_000_000, help="seed of episode 0 (1000000)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``basil`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return _COMMANDS[args.command](args)
    except BasilError as exc:
        print(f"basil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"basil {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
