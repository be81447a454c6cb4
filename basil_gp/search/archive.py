"""``MapElites``: the quality-diversity archive that replaces DEAP's population."""

from __future__ import annotations

import copy
import enum
import json
import math
import random
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..language.policy import Policy

Cell = tuple[int, ...]


class AddStatus(enum.IntEnum):
    """What :meth:`MapElites.add` did with a candidate.

    Example:
        >>> from basil_gp import parse
        >>> archive = MapElites(descriptor=lambda p: (len(p),), bins=(2,), ranges=((0.5, 2.5),))
        >>> a, b = parse("if s[0] > 0 then 1 else 0"), parse("if s[0] > 1 then 1 else 0")
        >>> a.fitness.values, b.fitness.values = (1.0,), (2.0,)
        >>> archive.add(a).name, archive.add(b).name, archive.add(a).name
        ('NEW', 'IMPROVED', 'NOT_ADDED')
    """

    NOT_ADDED = 0
    IMPROVED = 1
    NEW = 2
    REFRESHED = 3  # the same policy, better estimated: its entry was updated


@dataclass(frozen=True)
class ArchiveStats:
    """Summary of an archive.

    Attributes:
        num_elites: occupied cells.
        coverage: occupied fraction of the grid.
        qd_score: sum over elites of ``fitness - qd_offset``.
        obj_max: best fitness, or ``nan`` when empty.
        obj_mean: mean fitness, or ``nan`` when empty.

    Example:
        >>> from basil_gp import parse
        >>> archive = MapElites(descriptor=lambda p: (len(p),), bins=(2,), ranges=((0.5, 2.5),))
        >>> p = parse("if s[0] > 0 then 1 else 0")
        >>> p.fitness.values = (3.0,)
        >>> _ = archive.add(p)
        >>> archive.stats()
        ArchiveStats(num_elites=1, coverage=0.5, qd_score=3.0, obj_max=3.0, obj_mean=3.0)
    """

    num_elites: int
    coverage: float
    qd_score: float
    obj_max: float
    obj_mean: float


class MapElites:
    """A grid of cells over descriptor space; each cell keeps its best policy.

    A candidate enters its cell when the cell is empty or when its fitness is strictly
    higher than the incumbent's (the paper's rule). A candidate that *is* the incumbent
    (structurally equal) and was evaluated on more episodes replaces it, so that
    re-evaluation refines, rather than freezes, a lucky estimate.

    Args:
        descriptor: maps an evaluated policy to a tuple of floats.
        bins: number of cells along each descriptor axis.
        ranges: ``(low, high)`` of each axis; values outside are clipped to the edge cells.
        labels: a name per axis, for reports and plots.
        qd_offset: subtracted from each fitness in the QD score (use the lowest return).
        seed: seed of the archive's own RNG, used by :meth:`sample`.

    Example:
        >>> from basil_gp import parse, unparse
        >>> def by_rules(p): return (len(p),)
        >>> archive = MapElites(descriptor=by_rules, bins=(3,), ranges=((0.5, 3.5),))
        >>> a, b = parse("if s[0] > 0 then 1 else 0"), parse("if s[0] > 1 then 1 else 0")
        >>> a.fitness.values, b.fitness.values = (1.0,), (2.0,)
        >>> archive.update([a, b]), len(archive), unparse(archive.best)
        (2, 1, 'if s[0] > 1.0 then 1\\nelse 0\\n')
    """

    def __init__(
        self,
        *,
        descriptor: Callable[[Policy], Sequence[float]],
        bins: Sequence[int],
        ranges: Sequence[tuple[float, float]],
        labels: Sequence[str] | None = None,
        qd_offset: float = 0.0,
        seed: int | None = None,
    ):
        if len(bins) != len(ranges):
            raise ValueError(f"bins has {len(bins)} axes but ranges has {len(ranges)}")
        if any(int(b) < 1 for b in bins):
            raise ValueError(f"every axis needs at least one bin, got {tuple(bins)}")
        if any(not hi > lo for lo, hi in ranges):
            raise ValueError(f"every range needs high > low, got {tuple(ranges)}")
        self.descriptor = descriptor
        self.bins = tuple(int(b) for b in bins)
        self.ranges = tuple((float(lo), float(hi)) for lo, hi in ranges)
        if labels is None:
            labels = getattr(descriptor, "labels", None) or [f"d{i}" for i in range(len(bins))]
        self.labels = tuple(labels)
        self.qd_offset = float(qd_offset)
        self._rng = random.Random(seed)
        self._elites: dict[Cell, Policy] = {}

    # -- the container ---------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._elites)

    def __iter__(self) -> Iterator[Policy]:
        """The elites, best first (ties broken by cell, so the order is deterministic)."""
        return iter(self.top(len(self._elites)))

    def __getitem__(self, key: int | Cell) -> Policy:
        """``archive[i]``: the i-th best elite (as DEAP's tools expect of a population);
        ``archive[cell]``: the elite of a grid cell."""
        if isinstance(key, int):
            return self.top(len(self._elites))[key]
        return self._elites[tuple(key)]

    def __contains__(self, cell) -> bool:
        return tuple(cell) in self._elites

    def items(self) -> list[tuple[Cell, Policy]]:
        """``(cell, elite)`` pairs in cell order."""
        return sorted(self._elites.items())

    @property
    def size(self) -> int:
        """Number of cells of the grid."""
        return math.prod(self.bins)

    # -- insertion -------------------------------------------------------------------
    def cell_of(self, individual: Policy) -> Cell:
        """The grid cell of an evaluated policy."""
        values = tuple(self.descriptor(individual))
        if len(values) != len(self.bins):
            raise ValueError(f"the descriptor gave {len(values)} values for {len(self.bins)} axes")
        cell = []
        for value, n, (lo, hi) in zip(values, self.bins, self.ranges):
            index = int(np.floor((float(value) - lo) / (hi - lo) * n))
            cell.append(min(max(index, 0), n - 1))
        return tuple(cell)

    def add(self, individual: Policy) -> AddStatus:
        """Offer one evaluated policy to its cell (it is copied in when it enters)."""
        if not individual.fitness.valid:
            raise ValueError("only evaluated policies (with a valid fitness) enter the archive")
        cell = self.cell_of(individual)
        incumbent = self._elites.get(cell)
        if incumbent is None:
            status = AddStatus.NEW
        elif incumbent == individual:
            if _episodes(individual) < _episodes(incumbent):
                return AddStatus.NOT_ADDED
            status = AddStatus.REFRESHED
        elif individual.fitness.values[0] > incumbent.fitness.values[0]:
            status = AddStatus.IMPROVED
        else:
            return AddStatus.NOT_ADDED
        elite = copy.deepcopy(individual)
        elite.cell = cell
        elite.descriptor = tuple(float(v) for v in self.descriptor(individual))
        self._elites[cell] = elite
        return status

    def update(self, individuals) -> int:
        """Offer every policy in turn; returns how many entered a cell (new or better)."""
        return sum(self.add(ind) in (AddStatus.NEW, AddStatus.IMPROVED) for ind in individuals)

    def clear(self) -> None:
        """Empty the archive."""
        self._elites.clear()

    # -- queries ---------------------------------------------------------------------
    @property
    def best(self) -> Policy | None:
        """The elite with the highest fitness (``None`` when empty)."""
        top = self.top(1)
        return top[0] if top else None

    def top(self, k: int) -> list[Policy]:
        """The ``k`` best elites, best first."""
        ranked = sorted(self._elites.items(), key=lambda kv: (-kv[1].fitness.values[0], kv[0]))
        return [elite for _, elite in ranked[: max(k, 0)]]

    def sample(self, k: int) -> list[Policy]:
        """``k`` elites drawn uniformly with replacement, from the archive's own RNG."""
        elites = [e for _, e in self.items()]
        return [self._rng.choice(elites) for _ in range(k)] if elites else []

    def stats(self) -> ArchiveStats:
        """Number of elites, coverage, QD score, best and mean fitness."""
        values = np.array([e.fitness.values[0] for e in self._elites.values()], dtype=float)
        if values.size == 0:
            return ArchiveStats(0, 0.0, 0.0, math.nan, math.nan)
        return ArchiveStats(
            num_elites=int(values.size),
            coverage=values.size / self.size,
            qd_score=float(np.sum(values - self.qd_offset)),
            obj_max=float(values.max()),
            obj_mean=float(values.mean()),
        )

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
            "version": 1,
            "labels": list(self.labels),
            "bins": list(self.bins),
            "ranges": [list(r) for r in self.ranges],
            "qd_offset": self.qd_offset,
        }

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_dict` as JSON, atomically (temporary file, then rename)."""
        from ..base.files import write_atomic

        write_atomic(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def from_dict(cls, data: dict, *, descriptor: Callable[[Policy], Sequence[float]]):
        """Rebuild an archive from :meth:`to_dict` output (policies parsed from text)."""
        from ..language.syntax import parse

        archive = cls(
            descriptor=descriptor,
            bins=data["bins"],
            ranges=[tuple(r) for r in data["ranges"]],
            labels=data.get("labels"),
            qd_offset=data.get("qd_offset", 0.0),
        )
        for entry in data["elites"]:
            elite = parse(entry["text"])
            elite.fitness.values = (float(entry["fitness"]),)
            elite.mean_return = entry.get("mean_return")
            elite.n_episodes = int(entry.get("episodes", 0))
            elite.cell = tuple(entry["cell"])
            elite.descriptor = tuple(entry.get("descriptor", ()))
            if "test" in entry:
                elite.test = entry["test"]
            archive._elites[elite.cell] = elite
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
            self.bins == other.bins
            and self.ranges == other.ranges
            and [c for c, _ in mine] == [c for c, _ in theirs]
            and all(
                a == b and a.fitness.values == b.fitness.values
                for (_, a), (_, b) in zip(mine, theirs)
            )
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"MapElites(bins={self.bins}, labels={self.labels}, elites={len(self)})"


def _episodes(policy: Policy) -> int:
    return int(getattr(policy, "n_episodes", 0))
