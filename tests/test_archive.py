"""MapElites: the paper's insertion rule, stats, DEAP tools on it, pickle and JSON."""

from __future__ import annotations

import math
import pickle

import pytest
from deap import tools

import basil_gp as bg
from basil_gp import AddStatus, MapElites
from basil_gp.search.descriptors import StructureDescriptor


def evaluated(text, fitness, episodes=5):
    p = bg.parse(text)
    p.fitness.values = (fitness,)
    p.mean_return = fitness
    p.n_episodes = episodes
    return p


@pytest.fixture
def archive():
    return MapElites(
        descriptor=StructureDescriptor(), bins=(3, 4), ranges=((0.5, 3.5), (0.0, 2.0)), seed=0
    )


def test_insertion_rule(archive):
    a = evaluated("if s[0] > 0.1 then 1 else 0", 10.0)
    b = evaluated("if s[0] > 0.2 then 0 else 1", 10.0)  # same cell, equal fitness
    c = evaluated("if s[0] > 0.3 then 0 else 1", 11.0)  # same cell, strictly better
    d = evaluated("if s[0] > 1.9 then 0 elif s[1] < 0 then 1 else 1", -5.0)
    assert archive.add(a) is AddStatus.NEW
    assert archive.add(b) is AddStatus.NOT_ADDED
    assert archive.add(c) is AddStatus.IMPROVED
    assert archive.add(d) is AddStatus.NEW
    assert len(archive) == 2
    assert archive.best == c and archive.best is not c  # stored as a copy
    assert archive.cell_of(d) == (1, 1)  # 2 rules; mean |threshold| 0.95
    assert archive.update([evaluated("if s[0] > 0.4 then 1 else 0", 12.0), b]) == 1


def test_same_policy_with_more_episodes_refreshes(archive):
    lucky = evaluated("if s[0] > 0.1 then 1 else 0", 50.0, episodes=5)
    archive.add(lucky)
    sober = evaluated("if s[0] > 0.1 then 1 else 0", 20.0, episodes=10)
    assert archive.add(sober) is AddStatus.REFRESHED
    assert archive.best.fitness.values == (20.0,)
    fewer = evaluated("if s[0] > 0.1 then 1 else 0", 90.0, episodes=5)
    assert archive.add(fewer) is AddStatus.NOT_ADDED


def test_stats_and_queries(archive):
    assert math.isnan(archive.stats().obj_max) and archive.stats().num_elites == 0
    for i, f in enumerate([1.0, 5.0, 3.0]):
        archive.add(
            evaluated(
                " ".join(["if s[0] > 0.5 then 1"] + ["elif s[1] < 0.5 then 0"] * i + ["else 0"]), f
            )
        )
    stats = archive.stats()
    assert stats.num_elites == 3
    assert stats.coverage == pytest.approx(3 / 12)
    assert stats.qd_score == pytest.approx(9.0)
    assert (stats.obj_max, stats.obj_mean) == (5.0, 3.0)
    assert [e.fitness.values[0] for e in archive.top(2)] == [5.0, 3.0]
    assert [e.fitness.values[0] for e in archive] == [5.0, 3.0, 1.0]
    assert len(archive.sample(10)) == 10


def test_deap_tools_work_on_the_archive(archive):
    for i, f in enumerate([1.0, 5.0, 3.0]):
        archive.add(evaluated(f"if s[0] > {0.5 * i} then 1 else 0", f))
    stats = tools.Statistics(key=lambda ind: ind.fitness.values[0])
    stats.register("max", max)
    stats.register("n", len)
    assert stats.compile(archive) == {"max": 5.0, "n": 3}
    hof = tools.HallOfFame(2)
    hof.update(archive)
    assert [ind.fitness.values[0] for ind in hof] == [5.0, 3.0]


def test_pickle_and_json_round_trip(archive, tmp_path):
    archive.add(evaluated("if s[0] > 0.5 then 1 else 0", 4.0))
    archive.add(evaluated("if s[0] > 1.5 then 1 elif s[1] < 0 then 0 else 1", 2.0))
    again = pickle.loads(pickle.dumps(archive))
    assert again == archive
    path = tmp_path / "archive.json"
    archive.save(path)
    loaded = MapElites.load(path, descriptor=StructureDescriptor())
    assert loaded == archive
    assert loaded.best.n_episodes == 5
    entry = loaded.to_dict()["elites"][0]
    assert set(entry) >= {"cell", "text", "fitness", "mean_return", "complexity", "descriptor"}


def test_unevaluated_policies_are_refused(archive):
    with pytest.raises(ValueError, match="valid fitness"):
        archive.add(bg.parse("if s[0] > 0 then 1 else 0"))
