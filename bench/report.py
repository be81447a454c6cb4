"""The cached results of ``bench/paper_table.py`` and ``bench/frontier.py`` and the
``bench/RESULTS.md`` rendered from them.

Every result is a JSON file in ``bench/results/`` that records the command, machine,
date and commit that made it, so a table can mix rows made at different times and still
say where each came from.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import machine

from basil_gp.base.text import plural

BENCH = Path(__file__).resolve().parent
RESULTS_DIR = BENCH / "results"
RESULTS_MD = BENCH / "RESULTS.md"
TASKS = ("CartPole-v1", "MountainCar-v0", "Acrobot-v1")

# The paper's Table ("Comparison of Our Symbolic Method vs. DQN Across Three Benchmarks").
PAPER_CLAIMS = {
    "CartPole-v1": {"basil": ("500.0", "< 4", "1 rule, 2 predicates"), "dqn": ("500.0", "63.4")},
    "MountainCar-v0": {
        "basil": ("−88.7", "< 40", "5 rules, 7 predicates"),
        "dqn": ("−108.2", "184.1"),
    },
    "Acrobot-v1": {
        "basil": ("−75.1", "< 90", "3 rules, 7 predicates"),
        "dqn": ("−94.2", "508.6"),
    },
}

# What RL Baselines3 Zoo reports for its own single trained DQN agents (deterministic
# policy, about 150,000 evaluation steps): context for the DQN rows.
RL_ZOO_BENCHMARK_SOURCE = (
    "DLR-RM/rl-baselines3-zoo, benchmark.md (commit 0088472b8cb622732bdbc4aa3d0d0abde86c67ed)"
)
RL_ZOO_BENCHMARK = {
    "CartPole-v1": "500.00 ± 0.00",
    "MountainCar-v0": "−100.85 ± 9.93",
    "Acrobot-v1": "−76.64 ± 11.75",
}


# -- caches ---------------------------------------------------------------------------------


def command() -> str:
    """The command line that ran this script, as typed from the repository root."""
    script = Path(sys.argv[0])
    try:
        script = script.resolve().relative_to(BENCH.parent)
    except ValueError:
        pass
    return " ".join(["python", str(script), *sys.argv[1:]])


def machine_line() -> str:
    return machine.describe()


def _git(*args: str) -> str:
    try:
        out = subprocess.run(
            ["git", *args], cwd=BENCH.parent, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return ""
    return out.stdout.strip()


def _code_state() -> tuple[str, bool]:
    """HEAD and whether basil_gp/ differs from it, when this process loaded the code."""
    dirty = bool(_git("status", "--porcelain", "--", "basil_gp", "grammar"))
    return _git("rev-parse", "--short", "HEAD"), dirty


CODE_AT_START = _code_state()  # the code this process runs, whatever is committed later


def provenance() -> dict:
    """Command, machine, date and the code's commit, for a result's JSON."""
    commit, dirty = CODE_AT_START
    return {
        "command": command(),
        "machine": machine_line(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "commit": commit + ("+" if dirty else ""),  # "+": uncommitted changes in basil_gp/
        "python": platform.python_version(),
        "load_average": [round(x, 2) for x in os.getloadavg()],  # 1, 5, 15 min at the end
    }


def save(name: str, data: dict) -> Path:
    RESULTS_DIR.mkdir(exist_ok=True)
    path = RESULTS_DIR / f"{name}.json"
    path.write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return path


def load(name: str) -> dict | None:
    path = RESULTS_DIR / f"{name}.json"
    if not path.exists():
        return None
    return json.loads(path.read_text(encoding="utf-8"))


def basil_defaults(task: str) -> dict:
    """What ``basil evolve TASK`` uses by default (toolbox, run settings, patience), to
    tell whether a cached BASIL result still stands for the current defaults."""
    from basil_gp.app.config import RunConfig
    from basil_gp.search.toolbox import make_toolbox, task_defaults

    run = RunConfig(env=task).to_dict()
    run.pop("seed")
    archive = make_toolbox(task, seed=0).archive()
    return json.loads(
        json.dumps(
            {
                "toolbox": task_defaults(task),
                "run": run,
                "patience": RunConfig(env=task).with_defaults().patience,
                "archive_bins": list(archive.dims),
            },
            default=repr,
        )
    )


def same_defaults(old: dict | None, new: dict) -> bool:
    """Whether cached defaults are the current ones (run settings compared on the keys
    both have, so a new, unrelated RunConfig field does not invalidate a cache)."""
    if old is None or old.get("toolbox") != new["toolbox"] or old.get("patience") != new[
        "patience"
    ]:
        return False
    if "archive_bins" in old and old["archive_bins"] != new["archive_bins"]:
        return False
    shared = set(old.get("run", {})) & set(new["run"])
    return all(old["run"][k] == new["run"][k] for k in shared)


def same_study_defaults(cached: dict, task: str) -> bool:
    """Whether a frontier/ablation cache was made with the current toolbox defaults."""
    now = basil_defaults(task)
    if "archive_bins" in cached and cached["archive_bins"] != now["archive_bins"]:
        return False
    return cached.get("defaults") == now["toolbox"]


def warn_if_stale(cached: dict) -> None:
    task = cached["task"]
    if not same_defaults(cached.get("defaults"), basil_defaults(task)):
        print(
            f"warning: bench/results/basil-{task}.json was made with other defaults than "
            f"basil_gp's current ones; rerun it with 'python bench/paper_table.py --rerun basil'",
            file=sys.stderr,
        )


# -- formatting -----------------------------------------------------------------------------


def signed(x: float, digits: int = 2) -> str:
    """``-98.96`` as ``−98.96`` (a real minus sign, as in the paper's table)."""
    text = f"{x:.{digits}f}"
    return text.replace("-", "−")


def mean_std(mean: float, std: float) -> str:
    return f"{signed(mean)} ± {std:.2f}"


def median_run(runs: list[dict]) -> dict:
    """The median run (the upper one of an even count), ranked as fitness ranks policies:
    by held-out mean, and among equal means the one with fewer predicates higher."""
    ranked = sorted(runs, key=lambda r: (r["test_mean"], -r["predicates"]))
    return ranked[len(ranked) // 2]


def seconds(x: float) -> str:
    return f"{x:.2f} s" if x < 10 else f"{x:.1f} s" if x < 100 else f"{x:.0f} s"


# -- the paper's table ----------------------------------------------------------------------


def paper_table(tasks=TASKS) -> str:
    """The table: per task, BASIL as basil-gp runs it, the paper's printed policy, DQN."""
    lines = [
        "| task | approach | held-out return, mean ± std | rules | predicates | "
        "parameters | time on this machine | the paper's claim |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task in tasks:
        claim = PAPER_CLAIMS[task]
        basil, paper, dqn = load(f"basil-{task}"), load(f"paper-{task}"), load(f"dqn-{task}")
        if basil is not None:
            runs = basil["runs"]
            mid = median_run(runs)
            worst = min(runs, key=lambda r: r["test_mean"])
            wall = statistics.median(r["wall_time"] for r in runs)
            cpu = statistics.median(r["cpu_time"] for r in runs)
            lines.append(
                f"| {task} | **BASIL**, basil-gp defaults (median of {len(runs)} seeds) | "
                f"{mean_std(mid['test_mean'], mid['test_std'])}; worst seed "
                f"{signed(worst['test_mean'])} (seed {worst['seed']}) | {mid['rules']} | "
                f"{mid['predicates']} | — | search {seconds(wall)} ({seconds(cpu)} CPU) | "
                f"{claim['basil'][0]} in {claim['basil'][1]} s ({claim['basil'][2]}) |"
            )
        if paper is not None:
            lines.append(
                f"| {task} | the paper's printed policy, evaluated by basil-gp | "
                f"{mean_std(paper['test_mean'], paper['test_std'])} | {paper['rules']} | "
                f"{paper['predicates']} | — | — | {claim['basil'][0]} |"
            )
        if dqn is not None:
            lines.append(
                f"| {task} | DQN, Stable-Baselines3 with RL-Zoo hyperparameters (seed "
                f"{dqn['seed']}) | {mean_std(dqn['test_mean'], dqn['test_std'])} | — | — | "
                f"{dqn['parameters']:,} | training {seconds(dqn['train_wall_time'])} "
                f"({seconds(dqn['train_cpu_time'])} CPU) | "
                f"{claim['dqn'][0]} in {claim['dqn'][1]} s |"
            )
    return "\n".join(lines)


def _basil_details(tasks) -> list[str]:
    out = []
    for task in tasks:
        basil = load(f"basil-{task}")
        if basil is None:
            continue
        runs = basil["runs"]
        per_seed = "; ".join(
            f"seed {r['seed']}: {signed(r['test_mean'])} ({plural(r['rules'], 'rule')}, "
            f"{r['predicates']} pred., {r['generations']} gen., {seconds(r['wall_time'])}, "
            f"{seconds(r['cpu_time'])} CPU)"
            for r in runs
        )
        mid = median_run(runs)
        out += [
            f"**{task}**, per seed — {per_seed}. Median-seed policy (seed {mid['seed']}):",
            "",
            "```",
            mid["policy"].rstrip(),
            "```",
            "",
        ]
    return out


def _dqn_details(tasks) -> list[str]:
    rows = []
    for task in tasks:
        dqn = load(f"dqn-{task}")
        if dqn is None:
            continue
        hp = dqn["hyperparameters"]
        settings = ", ".join(f"{k}={v}" for k, v in hp.items())
        rows.append(
            f"| {task} | {dqn['timesteps']:,} | {dqn['training_episodes']:,} | "
            f"{seconds(dqn['train_wall_time'])} | {seconds(dqn['train_cpu_time'])} | "
            f"{dqn['parameters']:,} | {mean_std(dqn['test_mean'], dqn['test_std'])} | "
            f"{RL_ZOO_BENCHMARK.get(task, '—')} | `{settings}` |"
        )
    if not rows:
        return []
    return [
        "| task | timesteps | training episodes | training wall time | training CPU time | "
        "Q-network parameters | held-out return | RL Zoo's own agent | RL-Zoo settings |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "\"RL Zoo's own agent\": the mean ± std that RL Baselines3 Zoo publishes for its one",
        f"trained DQN agent per task ({RL_ZOO_BENCHMARK_SOURCE}), on its own evaluation",
        "episodes, for context: one training seed is one draw, and DQN's spread between",
        "seeds is large.",
        "",
    ]


def _provenance_lines(names: list[str]) -> list[str]:
    """One line per command and machine: dates, the code's commit (at the start of the
    process; "+": with uncommitted changes in basil_gp/), the load average, its files."""
    groups: dict[tuple, list[dict]] = {}
    for name in names:
        data = load(name)
        if data is not None:
            groups.setdefault((data["command"], data["machine"]), []).append(data | {"_": name})
    lines = []
    for (cmd, mach), items in groups.items():
        dates = sorted({d["date"] for d in items})
        commits = list(dict.fromkeys(d.get("commit") or "?" for d in items))
        loads = [d["load_average"][0] for d in items if d.get("load_average")]
        when = dates[0] if len(dates) == 1 else f"{dates[0]} to {dates[-1]}"
        busy = f"; load average {min(loads):.1f}–{max(loads):.1f}" if loads else ""
        lines.append(
            f"- `{cmd}`: {mach}; {when}; code at commit {', '.join(commits)}{busy}; "
            + ", ".join(f"[`{d['_']}`](results/{d['_']}.json)" for d in items)
        )
    return lines


# -- the frontier study ---------------------------------------------------------------------


def _summary(runs: list[dict], key: str = "test_mean") -> tuple[float, float, float]:
    values = [r[key] for r in runs]
    return statistics.median(values), min(values), max(values)


def frontier_section(tasks=TASKS) -> list[str]:
    out = []
    for task in tasks:
        data = load(f"frontier-{task}")
        if data is None:
            continue
        budget = data["budget"]
        out += [
            f"### {task}",
            "",
            f"Budget per run: {budget['generations']} generations of {budget['population']} "
            f"policies, {budget['episodes']} search episodes each, no early stop; "
            f"{plural(len(data['seeds']), 'seed')} per setting ({data['seeds']}).",
            "",
            f"Task defaults used: {_defaults_text(data.get('defaults'))}.",
            "",
            "| setting | held-out return, median (min … max) | predicates, median | "
            "rules, median | as evolved, before `simplify`: rules, predicates |",
            "|---|---|---|---|---|",
        ]
        for point in data["grid"]:
            runs = point["runs"]
            med, lo, hi = _summary(runs)
            preds = statistics.median(r["predicates"] for r in runs)
            rules = statistics.median(r["rules"] for r in runs)
            evolved = (
                f"{statistics.median(r['evolved_rules'] for r in runs):g}, "
                f"{statistics.median(r['evolved_predicates'] for r in runs):g}"
            )
            label = (
                f"exactly {plural(point['value'], 'rule')} (λ = {point['lam']:g})"
                if point["kind"] == "rules"
                else f"λ = {point['value']:g} (at most {point['max_rules']} rules)"
            )
            out.append(
                f"| {label} | {signed(med)} ({signed(lo)} … {signed(hi)}) | {preds:g} | "
                f"{rules:g} | {evolved} |"
            )
        out += ["", f"![{task} frontier](frontier-{task}.png)", ""]
    return out


def _defaults_text(defaults: dict | None) -> str:
    if not defaults:
        return "not recorded"
    keys = ("max_rules", "max_predicates", "lam", "episodes")
    return ", ".join(f"{'λ' if k == 'lam' else k} = {defaults[k]}" for k in keys)


def ablation_section(tasks=TASKS) -> list[str]:
    rows = []
    for task in tasks:
        data = load(f"ablation-{task}")
        if data is None:
            continue
        budget = data["budget"]
        arch, elit = data["archive"], data["elitist"]
        a_med, a_lo, a_hi = _summary(arch)
        e_med, e_lo, e_hi = _summary(elit)
        wins = sum(a["test_mean"] > e["test_mean"] for a, e in zip(arch, elit))
        ties = sum(math.isclose(a["test_mean"], e["test_mean"]) for a, e in zip(arch, elit))

        def reached(runs):
            gens = [r["first_solved"] for r in runs if r["first_solved"] is not None]
            return f"{len(gens)}/{len(runs)}" + (
                f", gen. {statistics.median(gens):g}" if gens else ""
            )

        rows.append(
            f"| {task} | {budget['generations']} × {budget['population']} × "
            f"{budget['episodes']} | {signed(a_med)} ({signed(a_lo)} … {signed(a_hi)}) | "
            f"{signed(e_med)} ({signed(e_lo)} … {signed(e_hi)}) | {signed(a_med - e_med)} | "
            f"{wins} / {ties} / {len(arch) - wins - ties} | "
            f"{statistics.median(r['predicates'] for r in arch):g} vs "
            f"{statistics.median(r['predicates'] for r in elit):g} | "
            f"{reached(arch)} vs {reached(elit)} |"
        )
    if not rows:
        return []
    return [
        "| task | budget (generations × population × episodes) | MAP-Elites archive: "
        "held-out, median (min … max) | elitist population: held-out, median (min … max) | "
        "difference of medians | seeds archive better / tied / worse | predicates, median "
        "(archive vs elitist) | runs whose validation reached the threshold, median "
        "generation (archive vs elitist) |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
    ]


STUDY_INTRO = [
    "`python bench/frontier.py`: the paper says λ and an exact rule count let one move along",
    "a performance–interpretability frontier, and that its MAP-Elites archive helps; here",
    "both are measured. Each run is the loop of `basil_gp.search.algorithms.basil` with the task's",
    "defaults except what the row changes, with a fixed budget (no early stop, so that every",
    "run of a task costs the same evaluations); the reported policy is chosen on validation",
    "episodes exactly as `basil evolve` chooses it (`select_final`, then `simplify`).",
]

ABLATION_INTRO = [
    "Same loop, same budget, same seeds (0..4), the task's defaults; the only change is the",
    "container that `basil` fills and breeds from: the MAP-Elites archive (`tb.archive()`,",
    "cells over rules × mean |threshold|, its top K elites bred) or `ElitistPopulation` in",
    "`bench/frontier.py` (the K fittest distinct policies ever seen, a (μ + λ) truncation;",
    "K = 50, a quarter of the population, as for the archive). \"Threshold\": the task's",
    "reward threshold (475, −110, −100), on the validation episodes during the run.",
]


# -- the file -------------------------------------------------------------------------------


def write_results(path: Path = RESULTS_MD) -> Path:
    """Render ``bench/RESULTS.md`` from every cached result."""
    text = render()
    path.write_text(text, encoding="utf-8")
    return path


def render() -> str:
    table_names = [f"{k}-{t}" for t in TASKS for k in ("basil", "paper", "dqn")]
    study_names = [f"{k}-{t}" for t in TASKS for k in ("frontier", "ablation")]
    dqn = next((d for d in (load(f"dqn-{t}") for t in TASKS) if d), None)
    lines = [
        "# basil-gp results: the paper's table and its trade-off study",
        "",
        "Generated by `python bench/paper_table.py` and `python bench/frontier.py` from the",
        "JSON files in [`results/`](results/) (each records the command, machine, date and",
        "commit that made it). Every return is a mean over the same 1,000 held-out test",
        "episodes: episode *i* starts from `env.reset(seed=1_000_000 + i)` of the Gymnasium",
        "environment; no search or validation episode is among them. The last section,",
        "[`results/NOTES.md`](results/NOTES.md), is written by hand.",
        "",
        "## The paper's table, reproduced",
        "",
        paper_table(),
        "",
        "- **BASIL**: `basil evolve ENV --seed S` with basil-gp's defaults, S = 0, 1, ...; the",
        "  row is the seed with the median held-out mean (its std, rules, predicates) and the",
        "  worst seed's mean; the time is the median search time on one core (the final test",
        "  excluded), wall and CPU.",
        "- **The paper's printed policy**: the policy the paper prints for the task, in",
        "  [`paper/`](paper/), evaluated by basil-gp (`basil eval paper/ENV.basil --env ENV",
        "  --episodes 1000 --seed 1000000`); its claim is the return the paper's table gives",
        "  for BASIL.",
    ]
    if dqn is not None:
        lines += [
            f"- **DQN**: Stable-Baselines3 {dqn['versions']['stable-baselines3']} on PyTorch "
            f"{dqn['versions']['torch']} (CPU, one thread), the",
            f"  hyperparameters of RL Baselines3 Zoo ({dqn['hyperparameters_source']}), seed "
            f"{dqn['seed']};",
            "  the final model after the Zoo's number of timesteps, its greedy action",
            "  (`predict(obs, deterministic=True)`) on the same 1,000 episodes; parameters are",
            "  those of the Q-network (the target network is a copy of the same size); the",
            "  time is that of `model.learn` on one thread, wall and CPU.",
        ]
    lines += [
        "- **Times**: the machine's two cores were shared with other jobs while these ran",
        "  (the load average at the end of each job is in its JSON), so wall times are upper",
        "  bounds; CPU times (in brackets) are what a quiet core would take, and the fairer",
        "  comparison between rows.",
    ]
    lines += ["", "### BASIL runs", "", *_basil_details(TASKS)]
    if dqn is not None:
        lines += ["### DQN runs", "", *_dqn_details(TASKS)]
    frontier, ablation = frontier_section(), ablation_section()
    if frontier or ablation:
        lines += ["## The trade-off study the paper promises", "", *STUDY_INTRO]
    if frontier:
        lines += ["", "## Performance against complexity", "", *frontier]
    if ablation:
        lines += [
            "## The MAP-Elites archive against a plain elitist population",
            "",
            *ABLATION_INTRO,
            "",
            *ablation,
        ]
    notes = BENCH / "results" / "NOTES.md"
    if notes.exists():
        lines += ["", notes.read_text(encoding="utf-8").rstrip()]
    lines += [
        "",
        "## Where these figures come from",
        "",
        *_provenance_lines(table_names + study_names),
        "",
    ]
    return "\n".join(lines)
