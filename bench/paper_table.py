"""The paper's table, reproduced honestly: BASIL as basil-gp runs it, the paper's own printed
policies and DQN (Stable-Baselines3, RL-Zoo hyperparameters), all on the same 1,000
held-out test episodes (``env.reset(seed=1_000_000 + i)``), on this machine.

    python bench/paper_table.py                  # reuse cached rows, compute missing ones
    python bench/paper_table.py --rerun basil    # rerun the BASIL rows (after new defaults)
    python bench/paper_table.py --rerun dqn      # retrain DQN (about 11 min of CPU)
    python bench/paper_table.py --skip-dqn       # train no DQN (cached DQN rows still shown)

Each row is cached as JSON in ``bench/results/`` (``basil-TASK.json``, ``dqn-TASK.json``,
``paper-TASK.json``) and ``bench/RESULTS.md`` is rendered from those files. Training DQN
needs the optional extra, ``pip install -e ".[baselines]"``; reusing its cached rows does
not.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import evolve  # noqa: E402
import report  # noqa: E402

import basil_gp as bg  # noqa: E402
from basil_gp.search.evaluator import test_seeds  # noqa: E402

TASKS = evolve.TASKS
PAPER_DIR = Path(__file__).resolve().parent / "paper"
BASELINES_HINT = (
    "the DQN rows need the 'baselines' extra (torch, stable-baselines3): "
    "pip install -e \".[baselines]\", or pass --skip-dqn"
)

# RL-Zoo's tuned DQN settings, from DLR-RM/rl-baselines3-zoo, hyperparams/dqn.yml
# (see RL_ZOO_SOURCE); every key except n_timesteps and net_arch is a DQN(...) keyword.
RL_ZOO_SOURCE = (
    "DLR-RM/rl-baselines3-zoo, hyperparams/dqn.yml "
    "(commit ce95481b041fe5314c1b2f1a53940d169b9253fc)"
)
DQN_HYPERPARAMS: dict[str, dict] = {
    "CartPole-v1": dict(
        n_timesteps=50_000,
        learning_rate=2.3e-3,
        batch_size=64,
        buffer_size=100_000,
        learning_starts=1000,
        gamma=0.99,
        target_update_interval=10,
        train_freq=256,
        gradient_steps=128,
        exploration_fraction=0.16,
        exploration_final_eps=0.04,
        net_arch=[256, 256],
    ),
    "MountainCar-v0": dict(
        n_timesteps=120_000,
        learning_rate=4e-3,
        batch_size=128,
        buffer_size=10_000,
        learning_starts=1000,
        gamma=0.98,
        target_update_interval=600,
        train_freq=16,
        gradient_steps=8,
        exploration_fraction=0.2,
        exploration_final_eps=0.07,
        net_arch=[256, 256],
    ),
    "Acrobot-v1": dict(
        n_timesteps=100_000,
        learning_rate=6.3e-4,
        batch_size=128,
        buffer_size=50_000,
        learning_starts=0,
        gamma=0.99,
        target_update_interval=250,
        train_freq=4,
        gradient_steps=-1,
        exploration_fraction=0.12,
        exploration_final_eps=0.1,
        net_arch=[256, 256],
    ),
}
DQN_SEED = 0
KINDS = ("basil", "paper", "dqn")


# -- BASIL ------------------------------------------------------------------------------


def basil_rows(task: str, seeds: int) -> dict:
    """``basil evolve TASK --seed S`` with its defaults for S = 0 .. seeds − 1."""
    print(f"BASIL {task}: {seeds} seeds of 'basil evolve {task} --seed S'", flush=True)
    runs = evolve.run_task(task, seeds)
    return {
        "task": task,
        "kind": "basil",
        "defaults": report.basil_defaults(task),
        "runs": runs,
        **report.provenance(),
    }


# -- the paper's printed policies -----------------------------------------------------------


def paper_row(task: str, episodes: int = 1000) -> dict:
    """The policy the paper prints for ``task`` (``bench/paper/TASK.basil``), evaluated by
    basil-gp on the held-out test episodes."""
    text = (PAPER_DIR / f"{task}.basil").read_text(encoding="utf-8")
    policy = bg.parse(text, task=task)
    returns = bg.evaluate([policy], task, seeds=test_seeds(episodes))[0]
    return {
        "task": task,
        "kind": "paper",
        "file": f"bench/paper/{task}.basil",
        "policy": bg.unparse(policy, task, names=True),
        "rules": policy.n_rules,
        "predicates": policy.complexity,
        "test_mean": float(np.mean(returns)),
        "test_std": float(np.std(returns)),
        "test_episodes": episodes,
        **report.provenance(),
    }


# -- DQN ------------------------------------------------------------------------------------


def _import_baselines():
    try:
        import stable_baselines3
        import torch
    except ImportError:
        raise SystemExit(f"paper_table.py: {BASELINES_HINT}") from None
    return torch, stable_baselines3


def dqn_row(task: str, seed: int = DQN_SEED, episodes: int = 1000) -> dict:
    """Train SB3's DQN on ``task`` with RL-Zoo's hyperparameters (one CPU thread), then
    evaluate its greedy policy on the held-out test episodes."""
    torch, sb3 = _import_baselines()
    import gymnasium as gym

    torch.set_num_threads(1)
    settings = dict(DQN_HYPERPARAMS[task])
    timesteps, net_arch = settings.pop("n_timesteps"), settings.pop("net_arch")
    print(f"DQN {task}: {timesteps} timesteps, seed {seed}", flush=True)
    env = gym.make(task)
    model = sb3.DQN(
        "MlpPolicy",
        env,
        policy_kwargs=dict(net_arch=net_arch),
        seed=seed,
        device="cpu",
        verbose=0,
        **settings,
    )
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=timesteps)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    training_episodes = len(model.get_env().envs[0].get_episode_rewards())
    returns = evaluate_dqn(model, task, test_seeds(episodes))
    row = {
        "task": task,
        "kind": "dqn",
        "seed": seed,
        "hyperparameters": DQN_HYPERPARAMS[task],
        "hyperparameters_source": RL_ZOO_SOURCE,
        "timesteps": timesteps,
        "training_episodes": training_episodes,
        "train_wall_time": wall,
        "train_cpu_time": cpu,
        "parameters": sum(p.numel() for p in model.q_net.parameters()),
        "test_mean": float(np.mean(returns)),
        "test_std": float(np.std(returns)),
        "test_episodes": episodes,
        "versions": {"torch": torch.__version__, "stable-baselines3": sb3.__version__},
        **report.provenance(),
    }
    print(
        f"  DQN {task}: test {row['test_mean']:.2f} ± {row['test_std']:.2f}, "
        f"trained in {wall:.1f} s ({cpu:.1f} s CPU), {row['parameters']} parameters",
        flush=True,
    )
    return row


def evaluate_dqn(model, task: str, seeds) -> np.ndarray:
    """Returns of the greedy (deterministic) policy, episode ``i`` started by
    ``env.reset(seed=seeds[i])``; one Q-network call per step for all running episodes."""
    import gymnasium as gym

    envs = [gym.make(task) for _ in seeds]
    obs = np.stack([env.reset(seed=int(s))[0] for env, s in zip(envs, seeds)])
    returns = np.zeros(len(envs))
    running = np.ones(len(envs), dtype=bool)
    while running.any():
        index = np.flatnonzero(running)
        actions, _ = model.predict(obs[index], deterministic=True)
        for i, action in zip(index, actions):
            obs[i], reward, terminated, truncated, _ = envs[i].step(int(action))
            returns[i] += reward
            running[i] = not (terminated or truncated)
    for env in envs:
        env.close()
    return returns


# -- the command ----------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--rerun",
        nargs="+",
        choices=("basil", "dqn", "all"),
        default=[],
        help="recompute these rows instead of reusing bench/results/ (default: reuse)",
    )
    parser.add_argument("--skip-dqn", action="store_true", help="leave the DQN rows out")
    parser.add_argument(
        "--only",
        nargs="+",
        choices=KINDS,
        default=list(KINDS),
        help="compute only these rows (the others are still shown from bench/results/)",
    )
    parser.add_argument("--seeds", type=int, default=5, help="BASIL seeds per task")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    args = parser.parse_args()
    rerun = {"basil", "dqn"} if "all" in args.rerun else set(args.rerun)
    kinds = set(args.only) - ({"dqn"} if args.skip_dqn else set())
    train_dqn = [
        task
        for task in args.tasks
        if "dqn" in kinds and ("dqn" in rerun or report.load(f"dqn-{task}") is None)
    ]
    if train_dqn:
        _import_baselines()  # fail at once, not after the BASIL rows

    print(f"command: {report.command()}")
    print(f"machine: {report.machine_line()}")
    for task in args.tasks:
        if "paper" in kinds:
            report.save(f"paper-{task}", paper_row(task))
        if "basil" in kinds:
            cached = report.load(f"basil-{task}")
            if "basil" in rerun or cached is None or len(cached["runs"]) != args.seeds:
                report.save(f"basil-{task}", basil_rows(task, args.seeds))
            else:
                report.warn_if_stale(cached)
        if task in train_dqn:
            report.save(f"dqn-{task}", dqn_row(task))
    path = report.write_results()
    print(f"written: {path.relative_to(Path.cwd()) if path.is_relative_to(Path.cwd()) else path}")
    print()
    print(report.paper_table())


if __name__ == "__main__":
    main()
