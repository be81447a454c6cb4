"""``MapElites``: the quality-diversity archive that replaces DEAP's population.

Its surface follows pyribs' ``GridArchive`` (``add`` on a batch, ``add_single``,
``best_elite``, ``sample_elites``, a ``stats`` property kept current, ``data``); the
class docstring says where, and why, it differs.
"""

from __future__ import annotations

import enum
import json
import math
import random
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from ..base.errors import MissingExtraError
from ..language.policy import Policy

Cell = tuple[int, ...]
DataReturn = Literal["dict", "tuple", "pandas"]

# The fields of :meth:`MapElites.data`, in their default order: the keys of an elite's
# entry in ``archive.json``, plus its flat cell index and its held-out test figures.
FIELDS = (
    "index",
    "cell",
    "descriptor",
    "fitness",
    "mean_return",
    "episodes",
    "rules",
    "complexity",
    "test_mean",
    "test_std",
    "text",
)


class AddStatus(enum.IntEnum):
    """What :meth:`MapElites.add_single` did with a candidate (pyribs' statuses, plus one).

    ``NOT_ADDED`` (0) is false and every other status true, so ``if status:`` asks whether
    the archive changed. ``REFRESHED`` is BASIL's own: the candidate *is* its cell's elite,
    evaluated on at least as many episodes, and replaced it (its fitness may be lower).

    Example:
        >>> from basil_gp import parse
        >>> archive = MapElites(descriptor=lambda p: (len(p),), dims=(2,), ranges=((0.5, 2.5),))
        >>> a, b = parse("if s[0] > 0 then 1 else 0"), parse("if s[0] > 1 then 1 else 0")
        >>> a.fitness.values, b.fitness.values = (1.0,), (2.0,)
        >>> [status.name for status in archive.add([a, b, a])]
        ['NEW', 'IMPROVE_EXISTING', 'NOT_ADDED']
    """

    NOT_ADDED = 0
    IMPROVE_EXISTING = 1
    NEW = 2
    REFRESHED = 3


@dataclass(frozen=True)
class ArchiveStats:
    """Summary of an archive, as pyribs' ``ArchiveStats`` (``nan``, not ``None``, when empty).

    Attributes:
        num_elites: occupied cells.
        coverage: occupied fraction of the grid.
        qd_score: sum over elites of ``fitness - qd_score_offset``.
        norm_qd_score: ``qd_score`` divided by the number of cells.
        obj_max: best fitness, or ``nan`` when empty.
        obj_mean: mean fitness, or ``nan`` when empty.

    Example:
        >>> from basil_gp import parse
        >>> archive = MapElites(descriptor=lambda p: (len(p),), dims=(2,), ranges=((0.5, 2.5),))
        >>> p = parse("if s[0] > 0 then 1 else 0")
        >>> p.fitness.values = (3.0,)
        >>> _ = archive.add_single(p)
        >>> archive.stats
        ArchiveStats(num_elites=1, coverage=0.5, qd_score=3.0, norm_qd_score=1.5, obj_max=3.0, obj_mean=3.0)
    """  # noqa: E501

    num_elites: int
    coverage: float
    qd_score: float
    norm_qd_score: float
    obj_max: float
    obj_mean: float


class MapElites:
    """A grid of cells over descriptor space; each cell keeps its best policy.

    A candidate enters its cell when the cell is empty or when its fitness is strictly
    higher than the incumbent's (the paper's rule). A candidate that *is* the incumbent
    (structurally equal) and was evaluated on at least as many episodes replaces it
    (``REFRESHED``), so that re-evaluation refines, rather than freezes, a lucky estimate.

    Reading the archive:

    - as a sequence, the population DEAP's tools (``Statistics``, ``HallOfFame``) read:
      ``for elite in archive``, ``archive[i]`` (the i-th best), ``len(archive)`` and
      ``policy in archive``, best first, ties broken by cell; :meth:`top` and
      :attr:`best_elite` rank the same way;
    - by grid cell, a tuple of ints: :meth:`elite_at`, :meth:`items`, :meth:`cell_of`
      (``archive[cell]`` is refused, so an index is never read as a cell);
    - :meth:`sample_elites`: drawn from the archive's own RNG; :meth:`data`: every elite
      as a table.

    How it differs from pyribs' ``GridArchive``, which it otherwise follows (``dims``,
    ``ranges``, ``cells``, ``empty``, ``qd_score_offset``, ``stats``, ``best_elite``,
    ``add``/``add_single``, ``sample_elites``, ``data``, ``clear``):

    - it stores DEAP individuals (:class:`~basil_gp.policy.Policy`, copied in), not
      solution arrays: there is no ``solution_dim``, as a rule list has no fixed size;
      an elite's fitness changes only through an add, which keeps the stats and ranks;
    - the descriptor (pyribs' measures) is a function of the policy given to the
      constructor, so ``add`` takes evaluated policies alone, not ``(solution,
      objective, measures)`` arrays; the objective is the policy's DEAP fitness;
    - ``add`` returns a list of :class:`AddStatus` (``add_single`` one status), not a
      dict of arrays; a batch is offered in order, exactly as ``add_single`` one by one,
      and :meth:`update` (DEAP's container method) counts the new and improved cells;
    - a cell is a tuple of grid indices (pyribs' ``int_to_grid_index``); ``data`` gives
      the flat index too (``"index"``, pyribs' integer index);
    - empty statistics are ``nan`` rather than ``None``, so they stay floats;
      ``qd_score`` is exact (the sum is kept as a fraction), so an archive rebuilt from
      its elites, as on resume, has bit-identical statistics;
    - no thresholds or learning rate (CMA-MAE): the archive is elitist, but for
      ``REFRESHED``, which may lower a cell's fitness and the archive's ``obj_max``.

    Args:
        descriptor: maps an evaluated policy to a tuple of floats.
        dims: number of cells along each descriptor axis.
        ranges: ``(low, high)`` of each axis; values outside are clipped to the edge cells.
        labels: a name per axis, for reports and plots.
        qd_score_offset: subtracted from each fitness in the QD score (use the lowest
            return).
        seed: seed of the archive's own RNG (a ``random.Random``), used by
            :meth:`sample_elites`.

    Example:
        >>> from basil_gp import parse, unparse
        >>> def by_rules(p): return (len(p),)
        >>> archive = MapElites(descriptor=by_rules, dims=(3,), ranges=((0.5, 3.5),))
        >>> a, b = parse("if s[0] > 0 then 1 else 0"), parse("if s[0] > 1 then 1 else 0")
        >>> a.fitness.values, b.fitness.values = (1.0,), (2.0,)
        >>> archive.update([a, b]), len(archive), unparse(archive.best_elite)
        (2, 1, 'if s[0] > 1.0 then 1\\nelse 0\\n')
        >>> archive[0] == archive.elite_at((0,)) == b, a in archive, archive.stats.coverage
        (True, False, 0.3333333333333333)
    """

    def __init__(
        self,
        *,
        descriptor: Callable[[Policy], Sequence[float]],
        dims: Sequence[int],
        ranges: Sequence[tuple[float, float]],
        labels: Sequence[str] | None = None,
        qd_score_offset: float = 0.0,
        seed: int | None = None,
    ):
        if len(dims) != len(ranges):
            raise ValueError(f"dims has {len(dims)} axes but ranges has {len(ranges)}")
        if any(int(n) < 1 for n in dims):
            raise ValueError(f"every axis needs at least one cell, got dims={tuple(dims)}")
        if any(not hi > lo for lo, hi in ranges):
            raise ValueError(f"every range needs high > low, got {tuple(ranges)}")
        if not math.isfinite(qd_score_offset):
            raise ValueError(f"qd_score_offset must be finite, got {qd_score_offset}")
        self.descriptor = descriptor
        self.dims = tuple(int(n) for n in dims)
        self.ranges = tuple((float(lo), float(hi)) for lo, hi in ranges)
        if labels is None:
            labels = getattr(descriptor, "labels", None) or [f"d{i}" for i in range(len(dims))]
        self.labels = tuple(labels)
        self.qd_score_offset = float(qd_score_offset)
        self._rng = random.Random(seed)
        self._elites: dict[Cell, Policy] = {}
        self._fitness_sum = 0  # exact (see _exact): the stats do not depend on the order
        self._best_cell: Cell | None = None
        self._ranked: list[Cell] | None = None  # the cells best first, until the next change
        self._stats: ArchiveStats | None = None  # made when read, until the next change

    # -- the container ---------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._elites)

    def __iter__(self) -> Iterator[Policy]:
        """The elites, best first (ties broken by cell, so the order is deterministic)."""
        return iter(self.top(len(self._elites)))

    @overload
    def __getitem__(self, i: int) -> Policy: ...

    @overload
    def __getitem__(self, i: slice) -> list[Policy]: ...

    def __getitem__(self, i: int | slice) -> Policy | list[Policy]:
        """``archive[i]``: the i-th best elite, as DEAP's tools index a population."""
        if not isinstance(i, (int, np.integer, slice)):
            raise TypeError(
                f"archive[i] takes the rank of an elite (an int), got {type(i).__name__}: "
                "the elite of a cell is archive.elite_at(cell)"
            )
        return self.top(len(self._elites))[i]

    def __contains__(self, individual: object) -> bool:
        """``policy in archive``: whether an elite is structurally equal to ``policy``."""
        return any(elite == individual for elite in self._elites.values())

    def elite_at(self, cell: Sequence[int]) -> Policy | None:
        """The elite of a grid cell (a tuple of ints), or ``None`` when the cell is empty."""
        if not isinstance(cell, (tuple, list, np.ndarray)) or len(cell) != len(self.dims):
            raise TypeError(
                f"a cell is a tuple of {len(self.dims)} int(s), such as {(0,) * len(self.dims)}"
                f", got {cell!r:.60}; a policy's cell is archive.cell_of(policy)"
            )
        return self._elites.get(tuple(int(c) for c in cell))

    def items(self) -> list[tuple[Cell, Policy]]:
        """``(cell, elite)`` pairs in cell order."""
        return sorted(self._elites.items())

    @property
    def cells(self) -> int:
        """Number of cells of the grid."""
        return math.prod(self.dims)

    @property
    def empty(self) -> bool:
        """Whether the archive holds no elite."""
        return not self._elites

    @property
    def stats(self) -> ArchiveStats:
        """Number of elites, coverage, QD scores, best and mean fitness. The sums behind
        them are kept current by every add and clear, so reading costs no pass over the
        elites (the record is made once after each change)."""
        if self._stats is None:
            self._stats = self._current_stats()
        return self._stats

    # -- insertion -------------------------------------------------------------------
    def cell_of(self, individual: Policy) -> Cell:
        """The grid cell of an evaluated policy."""
        return self._place(individual)[0]

    def _place(self, individual: Policy) -> tuple[Cell, tuple[float, ...]]:
        values = tuple(float(v) for v in self.descriptor(individual))
        if len(values) != len(self.dims):
            raise ValueError(f"the descriptor gave {len(values)} values for {len(self.dims)} axes")
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"the descriptor gave {values}: every value must be finite")
        cell = []
        for value, n, (lo, hi) in zip(values, self.dims, self.ranges):
            index = math.floor((value - lo) / (hi - lo) * n)
            cell.append(min(max(index, 0), n - 1))
        return tuple(cell), values

    def add_single(self, individual: Policy) -> AddStatus:
        """Offer one evaluated policy to its cell (it is copied in when it enters)."""
        if not individual.fitness.valid:
            raise ValueError("only evaluated policies (with a valid fitness) enter the archive")
        fitness = individual.fitness.values[0]
        if not math.isfinite(fitness):
            raise ValueError(f"a policy's fitness must be finite to enter the archive: {fitness}")
        cell, values = self._place(individual)
        incumbent = self._elites.get(cell)
        if incumbent is None:
            status = AddStatus.NEW
        elif incumbent == individual:
            if _episodes(individual) < _episodes(incumbent):
                return AddStatus.NOT_ADDED
            status = AddStatus.REFRESHED
        elif fitness > incumbent.fitness.values[0]:
            status = AddStatus.IMPROVE_EXISTING
        else:
            return AddStatus.NOT_ADDED
        elite = individual.clone()
        elite.cell = cell
        elite.descriptor = values
        self._put(elite)
        return status

    def add(self, individuals: Iterable[Policy]) -> list[AddStatus]:
        """Offer a batch of evaluated policies, in order; one status per policy."""
        if isinstance(individuals, Policy):
            raise TypeError(
                "add takes a batch of policies: use add_single(policy) or add([policy])"
            )
        return [self.add_single(individual) for individual in individuals]

    def update(self, individuals: Iterable[Policy]) -> int:
        """DEAP's container method: :meth:`add`, then how many entered a new or better cell."""
        statuses = self.add(individuals)
        return sum(s in (AddStatus.NEW, AddStatus.IMPROVE_EXISTING) for s in statuses)

    def clear(self) -> None:
        """Empty the archive."""
        self._elites.clear()
        self._fitness_sum = 0
        self._best_cell = None
        self._ranked = None
        self._stats = None

    def _put(self, elite: Policy) -> None:
        """Store ``elite`` in its ``cell`` (already checked) and bring the stats up to date."""
        cell = elite.cell
        old = self._elites.get(cell)
        self._elites[cell] = elite
        self._fitness_sum += _exact(elite.fitness.values[0])
        if old is not None:
            self._fitness_sum -= _exact(old.fitness.values[0])
        if self._best_cell == cell:
            if old is not None and elite.fitness.values[0] < old.fitness.values[0]:
                self._best_cell = min(self._elites, key=self._rank)  # a refresh lowered it
        elif self._best_cell is None or self._rank(cell) < self._rank(self._best_cell):
            self._best_cell = cell
        self._ranked = None
        self._stats = None  # made again when next read

    def _rank(self, cell: Cell) -> tuple[float, Cell]:
        return (-self._elites[cell].fitness.values[0], cell)

    def _current_stats(self) -> ArchiveStats:
        n = len(self._elites)
        if n == 0 or self._best_cell is None:
            return ArchiveStats(0, 0.0, 0.0, 0.0, math.nan, math.nan)
        total = Fraction(self._fitness_sum, _TINY_INVERSE)
        qd_score = total - n * Fraction(self.qd_score_offset)
        return ArchiveStats(
            num_elites=n,
            coverage=n / self.cells,
            qd_score=float(qd_score),
            norm_qd_score=float(qd_score / self.cells),
            obj_max=float(self._elites[self._best_cell].fitness.values[0]),
            obj_mean=float(total / n),
        )

    # -- queries ---------------------------------------------------------------------
    @property
    def best_elite(self) -> Policy | None:
        """The elite with the highest fitness, ties by cell (``None`` when empty)."""
        return None if self._best_cell is None else self._elites[self._best_cell]

    def top(self, k: int) -> list[Policy]:
        """The ``k`` best elites, best first."""
        if self._ranked is None:
            self._ranked = sorted(self._elites, key=self._rank)
        return [self._elites[cell] for cell in self._ranked[: max(k, 0)]]

    def sample_elites(self, n: int, replace: bool = True) -> list[Policy]:
        """``n`` elites drawn uniformly from the archive's own RNG.

        Raises:
            IndexError: the archive is empty.
            ValueError: ``replace=False`` and ``n`` is more than the number of elites.
        """
        elites = [elite for _, elite in self.items()]
        if not elites:
            raise IndexError("the archive is empty: add elites before sampling them")
        if replace:
            return self._rng.choices(elites, k=n)
        if n > len(elites):
            raise ValueError(
                f"cannot draw {n} distinct elites from {len(elites)}: pass replace=True"
            )
        return self._rng.sample(elites, n)

    @overload
    def data(  # type: ignore[overload-overlap]  # a str is also a Collection[str]
        self, fields: str, return_type: DataReturn = "dict"
    ) -> np.ndarray: ...

    @overload
    def data(
        self, fields: Collection[str] | None = None, return_type: Literal["dict"] = "dict"
    ) -> dict[str, np.ndarray]: ...

    @overload
    def data(
        self, fields: Collection[str] | None = ..., return_type: Literal["tuple"] = ...
    ) -> tuple[np.ndarray, ...]: ...

    @overload
    def data(
        self, fields: Collection[str] | None = ..., return_type: Literal["pandas"] = ...
    ) -> Any: ...

    def data(
        self, fields: Collection[str] | str | None = None, return_type: DataReturn = "dict"
    ) -> np.ndarray | dict[str, np.ndarray] | tuple[np.ndarray, ...] | Any:
        """Every elite's record, in cell order, as arrays (pyribs' ``data``).

        The fields (all by default) are ``index`` (flat cell index), ``cell`` and
        ``descriptor`` (one column per axis), ``fitness``, ``mean_return``, ``episodes``,
        ``rules``, ``complexity`` (predicates), ``test_mean`` and ``test_std`` (``nan``
        for an elite without a held-out test) and ``text`` (the policy, canonical).

        Args:
            fields: the fields to give, or one field's name for its array alone.
            return_type: ``"dict"`` (name → array), ``"tuple"`` (arrays in the order of
                ``fields``) or ``"pandas"`` (a ``DataFrame``, columns ``cell_0``,
                ``cell_1``, ... for the fields with one value per axis); ignored when
                ``fields`` is one name.

        Raises:
            ValueError: an unknown field or return type.
            MissingExtraError: ``"pandas"`` without pandas installed.

        Example:
            >>> from basil_gp import parse
            >>> archive = MapElites(descriptor=lambda p: (len(p),), dims=(3,),
            ...                     ranges=((0.5, 3.5),))
            >>> p = parse("if s[0] > 0 then 1 else 0")
            >>> p.fitness.values = (2.5,)
            >>> _ = archive.add_single(p)
            >>> archive.data("fitness"), archive.data(["index", "rules"], return_type="tuple")
            (array([2.5]), (array([0]), array([1])))
            >>> archive.data(return_type="pandas")[["cell_0", "fitness", "text"]]
               cell_0  fitness                            text
            0       0      2.5  if s[0] > 0.0 then 1\\nelse 0\\n
        """
        if isinstance(fields, str):
            return self._field(fields)
        names = list(FIELDS if fields is None else fields)
        if return_type not in ("dict", "tuple", "pandas"):
            raise ValueError(
                f"return_type must be 'dict', 'tuple' or 'pandas', got {return_type!r}"
            )
        arrays = [self._field(name) for name in names]
        if return_type == "tuple":
            return tuple(arrays)
        if return_type == "dict":
            return dict(zip(names, arrays))
        try:
            import pandas as pd
        except ImportError:
            raise MissingExtraError(
                'the archive as a DataFrame needs pandas: pip install "basil-gp[pandas]"'
            ) from None
        columns: dict[str, np.ndarray] = {}
        for name, array in zip(names, arrays):
            if array.ndim == 2:
                columns.update({f"{name}_{i}": array[:, i] for i in range(array.shape[1])})
            else:
                columns[name] = array
        return pd.DataFrame(columns)

    def _field(self, name: str) -> np.ndarray:
        """One field of :meth:`data`: an array with a row per elite, in cell order."""
        elites = [elite for _, elite in self.items()]
        axes = len(self.dims)
        if name == "index":
            cells = [elite.cell for elite in elites]
            flat = np.ravel_multi_index(np.array(cells).T, self.dims) if cells else []
            return np.asarray(flat, dtype=np.int64)
        if name == "cell":
            return np.array([elite.cell for elite in elites], dtype=np.int64).reshape(-1, axes)
        if name == "descriptor":
            rows = [getattr(elite, "descriptor", ()) or (math.nan,) * axes for elite in elites]
            return np.array(rows, dtype=float).reshape(-1, axes)
        if name == "text":
            from ..language.syntax import unparse

            return np.array([unparse(elite) for elite in elites], dtype=object)
        columns: dict[str, tuple[Callable[[Policy], Any], type]] = {
            "fitness": (lambda e: e.fitness.values[0], float),
            "mean_return": (lambda e: math.nan if e.mean_return is None else e.mean_return, float),
            "episodes": (_episodes, np.int64),
            "rules": (len, np.int64),
            "complexity": (lambda e: e.complexity, np.int64),
            "test_mean": (lambda e: _test(e, "mean"), float),
            "test_std": (lambda e: _test(e, "std"), float),
        }
        if name not in columns:
            raise ValueError(f"unknown field {name!r}; the fields are {', '.join(FIELDS)}")
        read, dtype = columns[name]
        return np.array([read(elite) for elite in elites], dtype=dtype)

    # -- persistence -----------------------------------------------------------------
    def to_dict(self) -> dict:
        """A JSON-ready description: the grid and every elite with its policy as text."""
        from ..language.syntax import unparse

        return {
            **self.grid(),
            "elites": [
                {
                    "cell": list(cell),
                    "text": unparse(elite),
                    "fitness": elite.fitness.values[0],
                    "mean_return": elite.mean_return,
                    "episodes": _episodes(elite),
                    "rules": len(elite),
                    "complexity": elite.complexity,
                    "descriptor": list(getattr(elite, "descriptor", ())),
                    **({"test": elite.test} if getattr(elite, "test", None) else {}),
                }
                for cell, elite in self.items()
            ],
        }

    def grid(self) -> dict:
        """:meth:`to_dict` without the elites: the format and the grid."""
        return {
            "format": "basil-gp archive",
            "version": 2,
            "labels": list(self.labels),
            "dims": list(self.dims),
            "ranges": [list(r) for r in self.ranges],
            "qd_score_offset": self.qd_score_offset,
        }

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_dict` as JSON, atomically (temporary file, then rename)."""
        from ..base.files import write_atomic

        write_atomic(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def from_dict(cls, data: dict, *, descriptor: Callable[[Policy], Sequence[float]]):
        """Rebuild an archive from :meth:`to_dict` output (policies parsed from text).

        Version 1 files (``bins`` and ``qd_offset``, basil-gp 0.1.0) are read too.
        """
        from ..language.syntax import parse

        archive = cls(
            descriptor=descriptor,
            dims=data["dims"] if "dims" in data else data["bins"],
            ranges=[tuple(r) for r in data["ranges"]],
            labels=data.get("labels"),
            qd_score_offset=data.get("qd_score_offset", data.get("qd_offset", 0.0)),
        )
        for entry in data["elites"]:
            elite = parse(entry["text"])
            elite.fitness.values = (float(entry["fitness"]),)
            if not math.isfinite(elite.fitness.values[0]):
                raise ValueError(f"an elite's fitness must be finite, got {entry['fitness']}")
            elite.mean_return = entry.get("mean_return")
            elite.n_episodes = int(entry.get("episodes", 0))
            elite.cell = tuple(entry["cell"])
            elite.descriptor = tuple(entry.get("descriptor", ()))
            if "test" in entry:
                elite.test = entry["test"]
            archive._put(elite)
        return archive

    @classmethod
    def load(cls, path: str | Path, *, descriptor: Callable[[Policy], Sequence[float]]):
        """Read an archive written by :meth:`save`."""
        return cls.from_dict(
            json.loads(Path(path).read_text(encoding="utf-8")), descriptor=descriptor
        )

    def __eq__(self, other) -> bool:
        if not isinstance(other, MapElites):
            return NotImplemented
        mine, theirs = self.items(), other.items()
        return (
            self.dims == other.dims
            and self.ranges == other.ranges
            and self.qd_score_offset == other.qd_score_offset
            and [c for c, _ in mine] == [c for c, _ in theirs]
            and all(
                a == b and a.fitness.values == b.fitness.values
                for (_, a), (_, b) in zip(mine, theirs)
            )
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"MapElites(dims={self.dims}, labels={self.labels}, elites={len(self)})"


def _episodes(policy: Policy) -> int:
    return int(getattr(policy, "n_episodes", 0))


def _test(policy: Policy, key: str) -> float:
    test = getattr(policy, "test", None) or {}
    return float(test.get(key, math.nan))


# Every finite float is a whole multiple of the smallest positive one, 2**-1074, so a sum
# of fitnesses kept as an integer count of it is exact (and fast: one integer addition).
_TINY_INVERSE = 1 << 1074


def _exact(value: float) -> int:
    """``value`` as a whole number of 2**-1074 (exactly)."""
    numerator, denominator = value.as_integer_ratio()  # denominator: a power of two
    return numerator * (_TINY_INVERSE // denominator)
