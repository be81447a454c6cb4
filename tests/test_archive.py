"""MapElites: the paper's insertion rule, stats kept current, data export, DEAP tools on it,
pickle and JSON, the heatmap."""

from __future__ import annotations

import copy
import math
import pickle
from fractions import Fraction

import numpy as np
import pytest
from deap import tools
from hypothesis import given, settings
from hypothesis import strategies as st

import basil_gp as bg
from basil_gp import AddStatus, ArchiveStats, MapElites
from basil_gp.search.descriptors import StructureDescriptor


def evaluated(text, fitness, episodes=5):
    p = bg.parse(text)
    p.fitness.values = (fitness,)
    p.mean_return = fitness
    p.n_episodes = episodes
    return p


def make_archive(offset=0.0):
    return MapElites(
        descriptor=StructureDescriptor(),
        dims=(3, 4),
        ranges=((0.5, 3.5), (0.0, 2.0)),
        qd_score_offset=offset,
        seed=0,
    )


@pytest.fixture
def archive():
    return make_archive()


def recomputed(archive: MapElites) -> ArchiveStats:
    """The stats from scratch: exact sums, then rounded once."""
    values = [elite.fitness.values[0] for _, elite in archive.items()]
    if not values:
        return ArchiveStats(0, 0.0, 0.0, 0.0, math.nan, math.nan)
    n, total = len(values), sum(Fraction(v) for v in values)
    qd = total - n * Fraction(archive.qd_score_offset)
    return ArchiveStats(
        n, n / archive.cells, float(qd), float(qd / archive.cells), max(values), float(total / n)
    )


def same_stats(a: ArchiveStats, b: ArchiveStats) -> bool:
    return all(
        x == y or (math.isnan(x) and math.isnan(y))
        for x, y in zip(a.__dict__.values(), b.__dict__.values())
    )


def test_insertion_rule(archive):
    a = evaluated("if s[0] > 0.1 then 1 else 0", 10.0)
    b = evaluated("if s[0] > 0.2 then 0 else 1", 10.0)  # same cell, equal fitness
    c = evaluated("if s[0] > 0.3 then 0 else 1", 11.0)  # same cell, strictly better
    d = evaluated("if s[0] > 1.9 then 0 elif s[1] < 0 then 1 else 1", -5.0)
    assert archive.add_single(a) is AddStatus.NEW
    assert archive.add_single(b) is AddStatus.NOT_ADDED
    assert archive.add([c, d]) == [AddStatus.IMPROVE_EXISTING, AddStatus.NEW]
    assert len(archive) == 2 and not archive.empty
    assert archive.best_elite == c and archive.best_elite is not c  # stored as a copy
    assert archive.cell_of(d) == (1, 1)  # 2 rules; mean |threshold| 0.95
    assert archive.update([evaluated("if s[0] > 0.4 then 1 else 0", 12.0), b]) == 1


def test_same_policy_with_more_episodes_refreshes(archive):
    lucky = evaluated("if s[0] > 0.1 then 1 else 0", 50.0, episodes=5)
    other = evaluated("if s[0] > 1.9 then 0 elif s[1] < 0 then 1 else 1", 30.0)
    archive.add([lucky, other])
    sober = evaluated("if s[0] > 0.1 then 1 else 0", 20.0, episodes=10)
    assert archive.add_single(sober) is AddStatus.REFRESHED
    assert archive.best_elite == other  # the refresh lowered the best: another leads now
    assert archive.stats.obj_max == 30.0 and same_stats(archive.stats, recomputed(archive))
    fewer = evaluated("if s[0] > 0.1 then 1 else 0", 90.0, episodes=5)
    assert archive.add_single(fewer) is AddStatus.NOT_ADDED


def test_stats_and_queries(archive):
    assert archive.empty and archive.best_elite is None
    assert math.isnan(archive.stats.obj_max) and archive.stats.num_elites == 0
    rules = ["if s[0] > 0.5 then 1", "elif s[1] < 0.5 then 0", "elif s[1] < 0.5 then 0"]
    archive.add(
        evaluated(" ".join([*rules[: i + 1], "else 0"]), f) for i, f in enumerate([1.0, 5.0, 3.0])
    )
    stats = archive.stats
    assert stats.num_elites == 3 and archive.cells == 12
    assert stats.coverage == pytest.approx(3 / 12)
    assert stats.qd_score == pytest.approx(9.0) and stats.norm_qd_score == pytest.approx(9 / 12)
    assert (stats.obj_max, stats.obj_mean) == (5.0, 3.0)
    assert [e.fitness.values[0] for e in archive.top(2)] == [5.0, 3.0]
    assert [e.fitness.values[0] for e in archive] == [5.0, 3.0, 1.0]
    archive.clear()
    assert archive.empty and same_stats(archive.stats, recomputed(archive))


def test_ranks_index_the_archive_and_cells_are_read_by_elite_at(archive):
    a = evaluated("if s[0] > 0.1 then 1 else 0", 1.0)
    b = evaluated("if s[0] > 1.9 then 0 elif s[1] < 0 then 1 else 1", 3.0)
    archive.add([a, b])
    assert archive[0] == b and archive[-1] == a and archive[:5] == [b, a]
    assert a in archive and evaluated("if s[0] > 0.2 then 1 else 0", 1.0) not in archive
    assert archive.elite_at((0, 0)) == a and archive.elite_at([1, 1]) == b
    assert archive.elite_at((2, 3)) is None
    with pytest.raises(TypeError, match="elite_at"):
        archive[(0, 0)]
    with pytest.raises(TypeError, match="cell_of"):
        archive.elite_at(a)
    with pytest.raises(TypeError, match=r"\(0, 0\)"):
        archive.elite_at(0)


def test_sample_elites_uses_the_archive_rng():
    def draws(seed):
        archive = make_archive()
        archive._rng.seed(seed)
        archive.add(evaluated(f"if s[0] > {0.5 * i} then 1 else 0", float(i)) for i in range(4))
        return [e.fitness.values[0] for e in archive.sample_elites(10)]

    assert draws(1) == draws(1) and len(draws(1)) == 10
    archive = make_archive()
    with pytest.raises(IndexError, match="empty"):
        archive.sample_elites(1)
    archive.add_single(evaluated("if s[0] > 0.5 then 1 else 0", 1.0))
    assert len(archive.sample_elites(1, replace=False)) == 1
    with pytest.raises(ValueError, match="replace=True"):
        archive.sample_elites(2, replace=False)


def test_add_takes_a_batch(archive):
    with pytest.raises(TypeError, match="add_single"):
        archive.add(evaluated("if s[0] > 0.5 then 1 else 0", 1.0))
    with pytest.raises(ValueError, match="valid fitness"):
        archive.add_single(bg.parse("if s[0] > 0 then 1 else 0"))
    with pytest.raises(ValueError, match="finite"):
        archive.add_single(evaluated("if s[0] > 0 then 1 else 0", math.inf))


# Policies of one to three rules and thresholds on a coarse grid, so that cells collide
# and the same policy comes back with more episodes.
_policy_texts = st.builds(
    lambda thresholds, action: " ".join(
        [f"if s[0] > {thresholds[0]} then {action}"]
        + [f"elif s[1] < {t} then {1 - action}" for t in thresholds[1:]]
        + ["else 0"]
    ),
    st.lists(st.sampled_from([-1.5, -0.5, 0.0, 0.25, 1.0, 1.75]), min_size=1, max_size=3),
    st.integers(0, 1),
)
_candidates = st.lists(
    st.tuples(
        _policy_texts,
        st.floats(-1e6, 1e6, allow_subnormal=False) | st.sampled_from([0.1, 1e-9]),
        st.integers(1, 20),
    ),
    max_size=40,
)


@settings(max_examples=60, deadline=None)
@given(_candidates, st.floats(-500, 500), st.integers(0, 40))
def test_stats_are_kept_current_and_batched_add_is_sequential(candidates, offset, clear_at):
    policies = [evaluated(text, f, episodes) for text, f, episodes in candidates]
    batched, one_by_one = make_archive(offset), make_archive(offset)
    statuses = batched.add(policies[:clear_at])
    assert statuses == [one_by_one.add_single(p) for p in policies[:clear_at]]
    assert same_stats(batched.stats, recomputed(batched))
    batched.clear()
    one_by_one.clear()
    rest = policies[clear_at:]
    assert batched.add(rest) == [one_by_one.add_single(p) for p in rest]
    assert batched == one_by_one and same_stats(batched.stats, one_by_one.stats)
    assert same_stats(batched.stats, recomputed(batched))
    if not batched.empty:
        ranked = sorted(batched.items(), key=lambda kv: (-kv[1].fitness.values[0], kv[0]))
        assert batched.best_elite is ranked[0][1]
        # Rebuilt from its elites in another order (as on resume), the stats are the same.
        rebuilt = MapElites.from_dict(batched.to_dict(), descriptor=StructureDescriptor())
        assert rebuilt.stats == batched.stats and rebuilt.best_elite == batched.best_elite


def test_data_in_each_return_type(archive):
    archive.add_single(evaluated("if s[0] > 0.5 then 1 else 0", 4.0))
    archive.add_single(evaluated("if s[0] > 1.5 then 1 elif s[1] < 0 then 0 else 1", 2.0))
    archive.best_elite.test = {"mean": 3.5, "std": 0.5}
    data = archive.data()
    assert list(data) == list(bg.search.archive.FIELDS)
    assert data["index"].tolist() == [1, 5]  # cells (0, 1) and (1, 1) of a 3 x 4 grid
    assert data["cell"].tolist() == [[0, 1], [1, 1]]
    assert data["descriptor"].tolist() == [[1.0, 0.5], [2.0, 0.75]]
    assert data["fitness"].tolist() == [4.0, 2.0]
    assert (data["rules"].tolist(), data["complexity"].tolist()) == ([1, 2], [1, 2])
    assert data["test_mean"][0] == 3.5 and math.isnan(data["test_mean"][1])
    assert [bg.parse(t) for t in data["text"]] == [e for _, e in archive.items()]
    fitness, cell = archive.data(["fitness", "cell"], return_type="tuple")
    assert fitness.tolist() == [4.0, 2.0] and cell.shape == (2, 2)
    assert archive.data("episodes").tolist() == [5, 5]
    assert len(archive.data(["fitness", "fitness"], "tuple")) == 2  # repeats kept, as pyribs
    empty = make_archive().data()
    assert empty["cell"].shape == (0, 2) and empty["index"].shape == (0,)
    with pytest.raises(ValueError, match="unknown field 'objective'"):
        archive.data(["objective"])
    with pytest.raises(ValueError, match="return_type"):
        archive.data(return_type="list")


def test_data_as_a_dataframe(archive):
    pd = pytest.importorskip("pandas")
    archive.add_single(evaluated("if s[0] > 0.5 then 1 else 0", 4.0))
    frame = archive.data(return_type="pandas")
    assert isinstance(frame, pd.DataFrame) and len(frame) == 1
    assert ["index", "cell_0", "cell_1", "descriptor_0", "descriptor_1", "fitness"] == list(
        frame.columns[:6]
    )
    assert frame["text"][0] == bg.unparse(archive.best_elite)
    assert list(archive.data(["rules"], return_type="pandas").columns) == ["rules"]


def test_data_without_pandas_says_what_to_install(archive, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("No module named 'pandas'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(bg.MissingExtraError, match=r'pip install "basil-gp\[pandas\]"'):
        archive.data(return_type="pandas")


def test_deap_tools_work_on_the_archive(archive):
    archive.add(
        evaluated(f"if s[0] > {0.5 * i} then 1 else 0", float(f)) for i, f in enumerate([1, 5, 3])
    )
    stats = tools.Statistics(key=lambda ind: ind.fitness.values[0])
    stats.register("max", max)
    stats.register("n", len)
    assert stats.compile(archive) == {"max": 5.0, "n": 3}
    hof = tools.HallOfFame(2)
    hof.update(archive)
    assert [ind.fitness.values[0] for ind in hof] == [5.0, 3.0]


def test_pickle_and_json_round_trip(archive, tmp_path):
    archive.add_single(evaluated("if s[0] > 0.5 then 1 else 0", 4.0))
    archive.add_single(evaluated("if s[0] > 1.5 then 1 elif s[1] < 0 then 0 else 1", 2.0))
    again = pickle.loads(pickle.dumps(archive))
    assert again == archive and again.stats == archive.stats
    path = tmp_path / "archive.json"
    archive.save(path)
    loaded = MapElites.load(path, descriptor=StructureDescriptor())
    assert loaded == archive and loaded.stats == archive.stats
    assert loaded.best_elite.n_episodes == 5
    entry = loaded.to_dict()["elites"][0]
    assert set(entry) >= {"cell", "text", "fitness", "mean_return", "complexity", "descriptor"}
    old = copy.deepcopy(archive.to_dict())  # the format of basil-gp 0.1.0
    old["bins"], old["qd_offset"], old["version"] = old.pop("dims"), 5.0, 1
    del old["qd_score_offset"]
    older = MapElites.from_dict(old, descriptor=StructureDescriptor())
    assert older.dims == archive.dims and older.qd_score_offset == 5.0


def test_heatmap_draws_into_a_given_axes(archive, tmp_path):
    from matplotlib.figure import Figure

    archive.add_single(evaluated("if s[0] > 0.5 then 1 else 0", 4.0))
    archive.add_single(evaluated("if s[0] > 1.5 then 1 elif s[1] < 0 then 0 else 1", 2.0))
    figure = Figure()
    left, right, bar = figure.subplots(1, 3)
    assert bg.plots.archive_heatmap(archive, left, title="mine", vmin=0, vmax=10, cbar=bar) is left
    assert left.get_title() == "mine: 2 elites" and left.images[0].get_clim() == (0, 10)
    assert len(figure.axes) == 3  # the colour bar went into the Axes given for it
    shown = left.images[0].get_array()
    assert shown[1, 0] == 4.0 and shown[1, 1] == 2.0 and np.ma.is_masked(shown[0, 0])  # [y, x]
    assert not right.images  # nothing else drawn on
    bg.plots.archive_heatmap(archive, right, title=None)
    assert right.get_title() == "" and len(figure.axes) == 4  # "auto": a bar of its own
    with pytest.raises(ValueError, match="save your own"):
        bg.plots.archive_heatmap(archive, right, path=tmp_path / "a.png")
    with pytest.raises(TypeError, match="path="):
        bg.plots.archive_heatmap(archive, tmp_path / "a.png")
    fig = bg.plots.archive_heatmap(archive, path=tmp_path / "a.png")
    assert isinstance(fig, Figure) and (tmp_path / "a.png").stat().st_size > 0
