"""The BASIL toolbox and algorithm: DEAP compatibility, determinism, a real CartPole run."""

from __future__ import annotations

import pickle
import random

import numpy as np
import pytest
from deap import algorithms as deap_algorithms
from deap import tools

import basil_gp as bg
from basil_gp.base.errors import ConfigError
from basil_gp.search.evaluator import confirm_seeds, search_seeds, test_seeds, validation_seeds


def small_run(seed, ngen=6, **config):
    tb = bg.make_toolbox("CartPole-v1", seed=seed, **config)
    archive, log = bg.algorithms.basil(
        tb.population(n=40), tb, ngen=ngen, cxpb=0.5, mutpb=0.9, n_elites=10,
        verbose=False, target=float("inf"),
    )
    return archive, log


def test_fitness_is_mean_return_minus_lambda_predicates():
    tb = bg.make_toolbox("CartPole-v1", seed=0, lam=2.0, episodes=7)
    p = bg.parse("if s[2] > 0 and s[3] > 0 then 1 else 0")
    tb.evaluate_population([p], 3)
    returns = bg.evaluate([p], "CartPole-v1", seeds=search_seeds(0, 3, 7))
    assert p.mean_return == pytest.approx(returns.mean())
    assert p.fitness.values == (pytest.approx(returns.mean() - 2.0 * 2),)
    assert p.n_episodes == 7


def test_elites_accumulate_episodes_across_generations():
    tb = bg.make_toolbox("CartPole-v1", seed=0, episodes=5)
    p = bg.parse("if s[3] > 0 then 1 else 0")
    tb.evaluate_population([p], 1)
    tb.evaluate_population([p], 2)
    both = np.concatenate([
        bg.evaluate([p], "CartPole-v1", seeds=search_seeds(0, g, 5))[0] for g in (1, 2)
    ])
    assert p.n_episodes == 10
    assert p.mean_return == pytest.approx(both.mean())


def test_horizon_cuts_the_search_episodes_and_never_the_validation_ones():
    idle = bg.parse("if s[0] > 2 then 0 else 1")  # no torque: never swings up, 500 steps
    swing = bg.parse("if s[5] > 0 then 2 else 0")
    tb = bg.make_toolbox("Acrobot-v1", seed=0, episodes=4, confirm=0)
    assert tb.config["horizon"] == 200  # the task's default
    tb.evaluate_population([idle, swing], 1)
    cut = bg.evaluate([idle, swing], "Acrobot-v1", seeds=search_seeds(0, 1, 4), max_steps=200)
    assert idle.mean_return == -200.0
    assert swing.mean_return == pytest.approx(cut[1].mean())
    assert tb.evaluate(bg.parse("if s[0] > 2 then 0 else 1")) == (-200.0 - 0.25,)
    assert tb.validate([idle], episodes=3).tolist() == [-500.0]
    whole = bg.make_toolbox("Acrobot-v1", seed=0, episodes=4, confirm=0, horizon=0)
    idle = bg.parse("if s[0] > 2 then 0 else 1")
    whole.evaluate_population([idle], 1)
    assert idle.mean_return == -500.0  # horizon=0: the task's own time limit
    with pytest.raises(ConfigError, match="horizon must be an integer >= 0"):
        bg.make_toolbox("Acrobot-v1", horizon=-5)


def test_validation_means_are_measured_once_per_policy_and_episodes():
    # keyword arguments: Gymnasium's envs, where the toolbox counts every step
    spec = bg.get_task("CartPole-v1", env_kwargs={"sutton_barto_reward": False})
    tb = bg.make_toolbox(spec, seed=0)
    p, twin = bg.parse("if s[3] > 0 then 1 else 0"), bg.parse("if s[3] > 0 then 1 else 0")
    q = bg.parse("if s[2] > 0 then 1 else 0")
    first = tb.validate([p], episodes=4)
    taken = tb.steps_taken()
    assert taken > 0
    again = tb.validate([q, twin], episodes=4)  # the equal policy is not run again
    seeds = validation_seeds(4)
    assert again[1] == first[0] == bg.evaluate([p], tb.spec, seeds=seeds)[0].mean()
    assert again[0] == bg.evaluate([q], tb.spec, seeds=seeds)[0].mean()
    assert tb.steps_taken() - taken == bg.evaluate([q], tb.spec, seeds=seeds)[0].sum()
    assert tb.validate([p], episodes=6)[0] == bg.evaluate([p], tb.spec,
                                                          seeds=validation_seeds(6))[0].mean()
    assert set(tb.validated) == {(p.key(), 4), (q.key(), 4), (p.key(), 6)}


def test_confirm_gives_the_fittest_of_a_generation_more_episodes():
    tb = bg.make_toolbox("CartPole-v1", seed=0, episodes=5, confirm=2, confirm_episodes=7)
    elite = bg.parse("if s[3] > 0 then 1 else 0")
    tb.evaluator([elite], search_seeds(0, 1, 5))  # an elite carried over: merged
    newcomers = [bg.parse(t) for t in (
        "if s[2] > 0 then 1 else 0", "if s[0] > 0 then 1 else 0", "if s[1] > 0 then 1 else 0",
    )]
    population = [elite] + newcomers
    assert tb.evaluate_population(population, 2) == 4 + 2
    gen = search_seeds(0, 2, 5)
    means = [
        bg.evaluate([elite], "CartPole-v1", seeds=np.concatenate([search_seeds(0, 1, 5), gen]))
    ] + [bg.evaluate([p], "CartPole-v1", seeds=gen) for p in newcomers]
    fitness = [float(m.mean()) - 1.0 for m in means]
    fittest = set(np.argsort(-np.array(fitness), kind="stable")[:2])
    before = [10, 5, 5, 5]
    assert [p.n_episodes for p in population] == [
        n + 7 if i in fittest else n for i, n in enumerate(before)
    ]
    confirmed = population[max(fittest)]
    extra = bg.evaluate([confirmed], "CartPole-v1", seeds=confirm_seeds(0, 2, 7, exclude=gen))
    total = fitness[max(fittest)] + 1.0
    n = before[max(fittest)]
    assert confirmed.mean_return == pytest.approx((total * n + extra.sum()) / (n + 7))
    assert not set(confirm_seeds(0, 2, 7, exclude=gen)) & set(gen)


def test_twins_share_a_signature_and_count_once_among_the_elites():
    tb = bg.make_toolbox("Acrobot-v1", seed=0, episodes=5)
    base = "if s[4] > 0 then 0 else 2"
    dead = [f"if s[5] > {t} then 1 elif s[4] > 0 then 0 else 2" for t in (50, 60, 70)]
    distinct = ["if s[4] > 1 then 0 else 2", "if s[4] > 0 and s[0] > -0.3 then 0 else 2"]
    population = [bg.parse(t) for t in [base, *dead, *distinct]]
    tb.evaluate_population(population, 1)
    signatures = [p.signature for p in population]
    assert len(set(signatures[:4])) == 1  # rules that never fire change nothing
    assert len(set(signatures)) == 3
    returns = bg.evaluate(population[:2], "Acrobot-v1", seeds=search_seeds(0, 1, 5))
    assert (returns[0] == returns[1]).all()

    archive = bg.MapElites(descriptor=lambda p: (p.slot,), dims=(6,), ranges=((-0.5, 5.5),))
    for i, p in enumerate(population):  # a cell each, the twins fitter than the rest
        p.slot, p.fitness.values = i, (float(10 - i),)
    assert archive.update(population) == 6
    chosen = tb.select_elites(archive, 3)
    assert [p.slot for p in chosen] == [0, 4, 5]
    assert [p.slot for p in tb.select_elites(archive, 5)] == [0, 4, 5, 1, 2]  # twins fill in


def test_signatures_do_not_depend_on_the_chunking():
    policies = [bg.parse(f"if s[4] > {t} then 0 else 2") for t in (-1, 0, 1)]
    one = bg.make_toolbox("Acrobot-v1", seed=0)
    chunked = bg.make_toolbox("Acrobot-v1", seed=0, chunk_size=1)
    copies = [one.clone(p) for p in policies]
    one.evaluate_population(policies, 1)
    chunked.evaluate_population(copies, 1)
    assert [p.signature for p in policies] == [p.signature for p in copies]


def test_confirm_seeds_never_repeat_a_search_seed():
    search = confirm_seeds(3, 9, 50)  # any seeds to avoid, e.g. a clash forced on purpose
    again = confirm_seeds(3, 9, 50, exclude=search[:10])
    assert not set(again) & set(search[:10]) and len(set(again)) == 50
    assert list(again[10:]) == list(search[10:])  # only the clashing ones are redrawn


def test_statistics_names_that_clash_with_the_logbook_are_refused():
    tb = bg.make_toolbox("CartPole-v1", seed=0)
    stats = tools.Statistics(key=lambda ind: ind.fitness.values[0])
    stats.register("mean", np.mean)
    with pytest.raises(ConfigError, match="mean.*clash"):
        bg.algorithms.basil(tb.population(n=4), tb, ngen=1, cxpb=0.5,
                            mutpb=0.5, n_elites=2, stats=stats, verbose=False)


def test_same_seed_same_archive_bit_for_bit():
    a, log_a = small_run(11)
    b, log_b = small_run(11)
    assert a == b
    assert [r["best"] for r in log_a] == [r["best"] for r in log_b]
    c, _ = small_run(12)
    assert c != a


def test_each_child_names_the_elite_its_first_rules_come_from():
    tb = bg.make_toolbox("CartPole-v1", seed=4, max_rules=4)
    elites = tb.population(n=6)
    tb.register("mutate", lambda child: (child,))  # children are copies or crossovers
    offspring = bg.algorithms._breed(tb, elites, 60, cxpb=0.5, mutpb=0.0)
    assert all(p.parent is None for p in offspring[:6])
    children = offspring[6:]
    assert {p.parent for p in children} <= set(range(6))
    for child in children:
        parent = offspring[child.parent]
        assert child[:1] == parent[:1]  # a crossover keeps at least the first rule
    assert sum(child == offspring[child.parent] for child in children) > 10  # copies


def test_a_checkpointed_population_keeps_each_childs_parent():
    from basil_gp.app import checkpoint

    tb = bg.make_toolbox("CartPole-v1", seed=4, max_rules=4)
    elites = tb.population(n=6)
    tb.evaluate_population(elites, 1)
    offspring = bg.algorithms._breed(tb, elites, 30, cxpb=0.5, mutpb=0.9)
    archive = tb.archive()
    archive.update(elites)
    state = checkpoint.snapshot(config={}, generation=1, population=offspring,
                                archive=archive, logbook=tools.Logbook(), rng=tb.rng,
                                elapsed=0.0, cpu=0.0)
    fresh = bg.make_toolbox("CartPole-v1", max_rules=4)
    population, restored, _ = checkpoint.restore(state, fresh)
    assert [p.parent for p in population] == [p.parent for p in offspring]
    assert any(p.parent is not None for p in population)
    assert all("parent" not in e.__dict__ for _, e in restored.items())  # the archive's: none


@pytest.mark.parametrize("backend", ("auto", "gymnasium"))
def test_children_following_their_parents_paths_change_no_run(backend, monkeypatch):
    """The search's references (children to parents, proposals to the policy raced)
    save steps and nothing else: the same archive, logbook and steps counted."""
    config = dict(backend=backend, episodes=4, confirm=5)
    want, log_want = small_run(6, ngen=4, **config)
    returns = bg.search.evaluator.Evaluator.returns

    def without(self, *args, references=None, **kwargs):
        return returns(self, *args, **kwargs)

    monkeypatch.setattr(bg.search.evaluator.Evaluator, "returns", without)
    got, log_got = small_run(6, ngen=4, **config)
    assert got == want
    assert [e.fitness.values for e in got] == [e.fitness.values for e in want]
    assert list(log_got) == list(log_want)


def test_deap_easimple_and_eamupluslambda_run_with_the_toolbox():
    tb = bg.make_toolbox("CartPole-v1", seed=2)
    random.seed(0)  # DEAP's own algorithms draw from the global random module
    pop = tb.population(n=30)
    hof = tools.HallOfFame(3)
    stats = tools.Statistics(key=lambda ind: ind.fitness.values[0])
    stats.register("max", np.max)
    pop, log = deap_algorithms.eaSimple(pop, tb, cxpb=0.5, mutpb=0.3, ngen=4, stats=stats,
                                        halloffame=hof, verbose=False)
    assert len(pop) == 30 and len(log) == 5
    assert all(ind.fitness.valid and tb.space.admits(ind) for ind in pop)
    assert hof[0].fitness.values[0] >= log[0]["max"]
    pop, log = deap_algorithms.eaMuPlusLambda(tb.population(n=20), tb, mu=20, lambda_=30,
                                              cxpb=0.4, mutpb=0.5, ngen=3, verbose=False)
    assert len(pop) == 20 and all(tb.space.admits(ind) for ind in pop)


def test_archive_works_with_statistics_and_hall_of_fame_in_basil():
    tb = bg.make_toolbox("CartPole-v1", seed=4)
    stats = tools.Statistics(key=lambda ind: ind.fitness.values[0])
    stats.register("max", np.max)
    hof = tools.HallOfFame(1)
    archive, log = bg.algorithms.basil(tb.population(n=30), tb, ngen=3, cxpb=0.5,
                                       mutpb=0.9, n_elites=8, stats=stats, halloffame=hof,
                                       verbose=False, target=float("inf"))
    assert "max" in log.header and log[-1]["max"] == archive.best_elite.fitness.values[0]
    assert hof[0] == archive.best_elite
    for key in ("gen", "nevals", "archive", "best", "return", "rules", "predicates", "val"):
        assert key in log[0]


def test_toolbox_and_population_pickle():
    tb = bg.make_toolbox("MountainCar-v0", seed=1, descriptor="behaviour")
    pop = tb.population(n=5)
    tb.evaluate_population(pop, 1)
    archive = tb.archive()
    archive.update(pop)
    assert pickle.loads(pickle.dumps(archive)) == archive
    assert all(len(p.behaviour) == 2 for p in pop)
    assert archive.labels == ("position", "velocity")


def test_exact_rule_count_everywhere():
    archive, _ = small_run(5, ngen=4, n_rules=2)
    assert {len(e) for e in archive} == {2}


def test_seed_population_from_text():
    tb = bg.make_toolbox("CartPole-v1", seed=0)
    pop = tb.seed_population(["if pole_angle > 0 then push_right else push_left"], 10)
    assert pop[0] == bg.parse("if s[2] > 0 then 1 else 0")
    assert len(pop) == 10 and all(tb.space.admits(p) for p in pop)


def test_bad_settings_name_the_key():
    with pytest.raises(ConfigError, match="unknown setting"):
        bg.make_toolbox("CartPole-v1", populaton=3)
    with pytest.raises(ConfigError, match="max_rules"):
        bg.make_toolbox("CartPole-v1", max_rules=0)
    with pytest.raises(ConfigError, match="descriptor"):
        bg.make_toolbox("CartPole-v1", descriptor="colour")


def test_short_cartpole_evolution_reaches_500_on_held_out_episodes():
    tb = bg.make_toolbox("CartPole-v1", seed=0)
    archive, log = bg.algorithms.basil(tb.population(n=100), tb, ngen=40,
                                       cxpb=0.5, mutpb=0.9, n_elites=25, verbose=False)
    best = bg.algorithms.select_final(archive, tb)
    held_out = bg.evaluate([best], "CartPole-v1", seeds=test_seeds(1000))[0]
    assert held_out.mean() == 500.0, bg.unparse(best)
    assert best.complexity <= 3


def _cartpole_archive(texts):
    """A CartPole-v1 toolbox (20 validation episodes, up to 4 rules), the policies of
    ``texts`` evaluated on one generation's episodes, and an archive of them."""
    tb = bg.make_toolbox("CartPole-v1", seed=0, validation_episodes=20, max_rules=4)
    population = [bg.parse(t) for t in texts]
    tb.evaluate_population(population, 1)
    archive = tb.archive()
    archive.update(population)
    return tb, population, archive


def test_the_finalists_are_the_best_by_validation_distinct_once_simplified():
    texts = ["if s[3] > 0 then 1 else 0",  # one rule, two, three, four: a cell each
             "if s[3] > 0 then 1 elif s[3] > 0.5 then 1 else 0",  # the first, simplified
             "if s[2] > 0 then 1 elif s[3] > 0 then 1 elif s[0] > 9 then 0 else 0",
             "if s[2] > 0.05 then 1 elif s[2] < -0.05 then 0 elif s[3] > 0 then 1 "
             "elif s[0] > 1 then 1 else 0"]
    tb, population, archive = _cartpole_archive(texts)
    assert len(archive) == 4
    finalists = bg.algorithms.select_finalists(archive, tb, 3)
    assert len(finalists) == 3 and population[1] not in finalists  # the twin scores lower
    keys = [bg.simplify(p, "CartPole-v1").key() for p in finalists]
    assert len(set(keys)) == 3
    lam = tb.config["lam"]
    scores = [p.validation - lam * p.complexity for p in finalists]
    assert scores == sorted(scores, reverse=True)
    validated = tb.validate(finalists)
    assert [p.validation for p in finalists] == [float(v) for v in validated]
    first = bg.algorithms.select_final(archive, tb)
    assert (first, first.validation) == (finalists[0], finalists[0].validation)
    # no elite left out is better than the last finalist, unless a finalist's twin
    rest = [p for p in archive.top(10) if bg.simplify(p, "CartPole-v1").key() not in keys]
    for p, v in zip(rest, tb.validate(rest)):
        assert v - lam * p.complexity <= scores[-1]


def test_the_finalists_bounded_by_the_best_return_are_those_of_validating_every_elite():
    import dataclasses

    texts = ["if s[0] > 9 then 1 else 0",  # one predicate: bounded by 499, scores little
             "if s[2] < -0.02 then 0 elif s[1] > 0.4 then 0 else 1",  # 500: scores 498
             "if s[3] > 0 then 1 elif s[3] > 0.5 then 1 else 0",
             "if s[2] > 0 then 1 elif s[3] > 0 then 1 elif s[0] > 9 then 0 else 0",
             "if s[2] > 0.05 then 1 elif s[2] < -0.05 then 0 elif s[3] > 0 then 1 "
             "elif s[0] > 1 then 1 else 0"]
    tb, _, archive = _cartpole_archive(texts)
    validated = []
    validate = tb.validate

    def counting(policies, **kwargs):
        validated.extend(policies)
        return validate(policies, **kwargs)

    tb.validate = counting
    for n in (1, 2, 3):
        validated.clear()
        bounded = bg.algorithms.select_finalists(archive, tb, n)
        fewer = len(validated)
        tb.spec = dataclasses.replace(tb.spec, max_return=None)  # no bound: every elite
        validated.clear()
        every = bg.algorithms.select_finalists(archive, tb, n)
        assert len(validated) == len(archive)
        tb.spec = dataclasses.replace(tb.spec, max_return=500.0)
        assert bounded == every and len(bounded) == n
        assert [p.validation for p in bounded] == [p.validation for p in every]
        if n == 1:  # the 500 stops it: no elite with more predicates can beat it
            assert fewer < len(archive)
    assert bounded[0].validation == 500.0


def test_prune_drops_only_what_validation_does_not_need():
    from basil_gp.search.pruning import prune

    tb = bg.make_toolbox("CartPole-v1", seed=0, validation_episodes=50)
    needed = bg.parse("if s[1] < -0.4 then 1 elif s[2] > 0.02 then 1 else 0")
    mean = float(tb.validate([needed])[0])
    assert prune(needed, tb, mean) == (needed, mean)  # every smaller policy falls short
    padded = bg.parse("if s[1] < -0.4 and s[2] < 0.2 then 1 elif s[2] > 0.02 then 1 else 0")
    smaller, kept = prune(padded, tb, float(tb.validate([padded])[0]))
    assert smaller == needed and kept == mean


def test_restart_breeds_a_random_population_from_its_own_elites():
    """``restart=k``: after k generations without progress the next population is
    random; until progress the elites come from the population, and all of it still
    reaches the archive. The same seed gives the same run."""
    from basil_gp import algorithms

    def run():
        tb = bg.make_toolbox("CartPole-v1", seed=3)
        stuck = [bg.parse("if s[0] > 9.0 then 1 else 0") for _ in range(12)]
        tb.register("mutate", lambda child: (child,))  # no progress without a restart
        tb.register("mate", lambda a, b: (a, b))
        populations = {}

        def keep(gen, population, archive, logbook):
            populations[gen] = [p.key() for p in population]

        archive, log = algorithms.basil(stuck, tb, ngen=6, cxpb=0.5, mutpb=0.9,
                                        n_elites=3, verbose=False, target=1e9, restart=2,
                                        on_generation=keep)
        return archive, log, populations

    archive, log, populations = run()
    stuck_key = bg.parse("if s[0] > 9.0 then 1 else 0").key()
    assert set(populations[2]) == {stuck_key}  # stale 1: bred from the archive
    assert stuck_key not in populations[3]  # stale 2: a random population
    assert len(set(populations[3])) > 6
    assert log.select("val")[-1] > log.select("val")[0]  # the restart found better policies
    again, log_again, _ = run()
    assert [e.key() for e in again] == [e.key() for e in archive]
    assert log_again.select("val") == log.select("val")


# -- a budget in Gymnasium steps -----------------------------------------------------------


def test_the_steps_counted_are_those_the_episodes_took():
    tb = bg.make_toolbox("CartPole-v1", seed=0, backend="gymnasium", episodes=3)
    pop = [bg.parse("if s[2] > 0 then 1 else 0"), bg.parse("if s[3] > 0 then 1 else 0")]
    tb.evaluate_population(pop, 1)
    lengths = bg.evaluate(pop, "CartPole-v1", seeds=search_seeds(0, 1, 3), details=True).lengths
    assert tb.steps_taken() == lengths.sum() > 0
    native = bg.make_toolbox("CartPole-v1", seed=0, episodes=3)
    native.evaluate_population(pop, 1)
    assert native.steps_taken() == 0  # the native kernels' steps are not Gymnasium's


def test_a_branched_round_counts_its_replays_too():
    tb = bg.make_toolbox("CartPole-v1", seed=0, backend="gymnasium", episodes=2,
                         branch_points=3)
    policy = bg.parse("if s[2] > 0 then 1 else 0")
    tb.iterate(policy, 1)
    episodes = bg.evaluate([policy], "CartPole-v1", episodes=2, details=True).lengths.sum()
    assert tb.steps_taken() > 2 * episodes  # recorded episodes, replayed prefixes, branches


def test_branching_counts_its_recorded_episodes_replays_and_branches():
    from basil_gp.engine import branch_values
    from basil_gp.engine.steps import CountingMap

    policy = bg.parse("if s[2] > 0 then 1 else 0")
    counting = CountingMap()
    b = branch_values(policy, "CartPole-v1", [0, 1], max_points=3, backend="gymnasium",
                      map=counting)
    # CartPole scores 1 a step, so a branch's return is its length, its replayed prefix
    # included; the policy's own action is not run again (its value is the recorded one)
    own = np.array([policy.act(o) for o in b.obs])
    branched = b.returns[np.arange(len(own)), 1 - own].sum()
    recorded = bg.evaluate([policy], "CartPole-v1", seeds=[0, 1]).sum()
    assert counting.steps == recorded + branched


def test_a_step_budget_stops_after_the_generation_that_reaches_it():
    def run(budget, ngen=8):
        tb = bg.make_toolbox("CartPole-v1", seed=1, backend="gymnasium", episodes=2,
                             validation_episodes=10)
        return bg.algorithms.basil(tb.population(n=10), tb, ngen=ngen, cxpb=0.5, mutpb=0.9,
                                   verbose=False, target=float("inf"), step_budget=budget)

    _, log = run(10**9)
    steps = log.select("steps")
    assert len(log) == 8 and steps == sorted(steps) and steps[0] > 0
    budget = (steps[2] + steps[3]) // 2
    _, cut = run(budget)
    assert cut.select("steps") == steps[:4]  # the fourth generation spends it
    assert list(cut) == list(log)[:4]
    _, plain = small_run(0, ngen=2)
    assert "steps" not in plain.header and "steps" not in plain[0]


def test_a_step_budget_needs_a_toolbox_that_counts_steps():
    tb = bg.make_toolbox("CartPole-v1", seed=0)
    del tb.steps_taken
    with pytest.raises(ConfigError, match="steps_taken"):
        bg.algorithms.basil(tb.population(n=4), tb, 0.5, 0.9, ngen=1, step_budget=10,
                            verbose=False)


# (2, 5000, 11000): the best elite after the cut was validated before it, and a resumed
# run that had forgotten its validation means took their steps again
@pytest.mark.parametrize("seed, cut, budget", [(0, 4_000, 9_000), (2, 5_000, 11_000)])
def test_a_run_resumed_with_a_larger_step_budget_goes_on_as_an_uninterrupted_one(
        tmp_path, seed, cut, budget):
    from basil_gp.app.config import RunConfig
    from basil_gp.app.run import evolve

    def config(budget):  # keyword arguments: Gymnasium's envs, where steps are counted
        return RunConfig(env="CartPole-v1", env_kwargs={"sutton_barto_reward": False},
                         seed=seed, population=8, generations=30, step_budget=budget,
                         episodes=2, validation_episodes=5, test_episodes=5, target=1e9,
                         iterate_every=0, checkpoint_every=1, workers=1)

    first = evolve(config(cut), tmp_path / "cut")
    again = evolve(config(cut), tmp_path / "cut", resume=True)  # spent: nothing more
    assert list(again.logbook) == list(first.logbook)
    resumed = evolve(config(budget), tmp_path / "cut", resume=True)
    full = evolve(config(budget), tmp_path / "full")
    assert len(full.logbook) > len(first.logbook) and full.logbook[-1]["steps"] >= budget
    assert list(resumed.logbook) == list(full.logbook)
    assert resumed.archive == full.archive and str(resumed.best) == str(full.best)
