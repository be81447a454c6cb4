"""The checkpoint of a run as plain JSON data: nothing in it can run code when read.

A checkpoint holds the run's config, the next population and the archive (each policy as
its canonical text with its evaluation figures), the logbook's records and the states of
the random generators. Every field is checked before use, so a crafted or damaged file
gives a :class:`CheckpointError`, never an action of its author's choosing.

Example:
    >>> from basil_gp.language.syntax import parse
    >>> p = parse("if s[0] > 0.5 then 1 else 0")
    >>> p.fitness.values, p.mean_return, p.n_episodes = (3.5,), 3.5, 10
    >>> q = policy_from_data(policy_to_data(p))
    >>> q == p, q.fitness.values, q.mean_return, q.n_episodes
    (True, (3.5,), 3.5, 10)
"""

from __future__ import annotations

import itertools
import json
import math
import random
from collections.abc import Callable
from typing import Any

from deap import tools

from ..base.errors import BasilError
from ..language.policy import Policy
from ..language.syntax import parse, unparse
from ..search.archive import MapElites

FORMAT = "basil-gp checkpoint"
VERSION = 2
CHECKPOINT = "checkpoint.json"
OLD_CHECKPOINT = "checkpoint.pkl"  # the pickle of earlier versions: never read


class CheckpointError(BasilError, ValueError):
    """A checkpoint whose content is not a valid basil-gp checkpoint.

    Example:
        >>> decode('{"format": "basil-gp checkpoint", "version": 1}')
        Traceback (most recent call last):
        ...
        basil_gp.app.checkpoint.CheckpointError: version 1 is not supported (this basil-gp reads 2)
    """


# -- policies --------------------------------------------------------------------------


def _float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CheckpointError(f"expected a number, got {value!r:.60}")
    return float(value)


def _int(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise CheckpointError(f"expected a whole number, got {value!r:.60}")
    return value


def _optional(read: Callable) -> Callable:
    return lambda value: None if value is None else read(value)


def _tuple_of(read: Callable) -> Callable:
    def convert(value: Any) -> tuple:
        if not isinstance(value, list):
            raise CheckpointError(f"expected a list, got {value!r:.60}")
        return tuple(read(v) for v in value)

    return convert


def _str(value: Any) -> str:
    if not isinstance(value, str):
        raise CheckpointError(f"expected a string, got {value!r:.60}")
    return value


def _figures(value: Any) -> dict:
    if not isinstance(value, dict):
        raise CheckpointError(f"expected an object, got {value!r:.60}")
    return {_str(k): _float(v) for k, v in value.items()}


# The attributes a policy carries through a run, and how each is read back.
_FIELDS: dict[str, Callable] = {
    "mean_return": _optional(_float),
    "n_episodes": _int,
    "behaviour": _optional(_tuple_of(_float)),
    "signature": _optional(_str),
    "cell": _tuple_of(_int),
    "descriptor": _tuple_of(_float),
    "validation": _float,
    "test": _figures,
}
# A population's policies also keep the index of the elite each child was bred from
# (algorithms._breed): a resumed generation's children follow their parents' paths, as
# the uninterrupted run's do (the same results either way, in less time)
_IN_POPULATION: dict[str, Callable] = {**_FIELDS, "parent": _optional(_int)}


def _plain(value: Any) -> Any:
    """``value`` as JSON data (tuples become lists, NumPy scalars Python numbers)."""
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        return value.item()  # a NumPy scalar
    return value


def policy_to_data(policy: Policy) -> dict:
    """A policy as JSON data: its canonical text, fitness and evaluation figures."""
    data = {"text": unparse(policy), "fitness": [float(v) for v in policy.fitness.values]}
    for name in _FIELDS:
        if name in policy.__dict__:
            data[name] = _plain(policy.__dict__[name])
    return data


def policy_from_data(data: Any, fields: dict[str, Callable] = _FIELDS) -> Policy:
    """The policy :func:`policy_to_data` described, with ``fields`` read back;
    :class:`CheckpointError` if invalid."""
    if not isinstance(data, dict) or not isinstance(data.get("text"), str):
        raise CheckpointError("a policy entry needs its text")
    policy = parse(data["text"])
    values = _tuple_of(_float)(data.get("fitness", []))
    if len(values) > 1:
        raise CheckpointError(f"a fitness has one value, got {len(values)}")
    if values:
        policy.fitness.values = values
    for name, read in fields.items():
        if name in data:
            setattr(policy, name, read(data[name]))
    return policy


# -- archive, logbook, random state -----------------------------------------------------


def archive_to_data(archive) -> dict:
    """The archive's grid (as in ``archive.json``), its elites in full and its RNG state."""
    return {
        **archive.grid(),
        "elites": [policy_to_data(elite) for _, elite in archive.items()],
        "rng": rng_to_data(archive._rng),
    }


def archive_from_data(data: Any, empty: MapElites) -> MapElites:
    """Fill ``empty`` (a new archive of the run's toolbox) with the elites of ``data``."""
    if not isinstance(data, dict) or not isinstance(data.get("elites"), list):
        raise CheckpointError("the archive needs a list of elites")
    dims = data["dims"] if "dims" in data else data.get("bins")  # "bins" in format 1
    if not isinstance(dims, list) or dims != list(empty.dims):
        raise CheckpointError(f"the archive's grid {dims} is not the run's")
    for entry in data["elites"]:
        elite = policy_from_data(entry)
        if not elite.fitness.valid or "cell" not in entry:
            raise CheckpointError("an elite needs its fitness and cell")
        if not math.isfinite(elite.fitness.values[0]):
            raise CheckpointError(f"an elite's fitness is {elite.fitness.values[0]}")
        if len(elite.cell) != len(empty.dims) or any(
            not 0 <= c < n for c, n in zip(elite.cell, empty.dims)
        ):
            raise CheckpointError(f"cell {list(elite.cell)} is outside the archive's grid")
        empty._put(elite)
    empty._rng.setstate(rng_from_data(data.get("rng")))
    return empty


def logbook_to_data(logbook) -> dict:
    """The logbook's header and records."""
    return {"header": list(logbook.header or ()), "records": [_plain(dict(r)) for r in logbook]}


def logbook_from_data(data: Any) -> tools.Logbook:
    """A DEAP logbook with the records of ``data``."""
    if not isinstance(data, dict) or not isinstance(data.get("records"), list):
        raise CheckpointError("the logbook needs its records")
    logbook = tools.Logbook()
    logbook.header = tuple(_str(h) for h in _tuple_of(_str)(data.get("header", [])))
    for record in data["records"]:
        if not isinstance(record, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in record.values()
        ):
            raise CheckpointError("a logbook record holds numbers only")
        if not isinstance(record.get("gen"), int):
            raise CheckpointError("a logbook record needs its generation")
        logbook.record(**record)
    return logbook


def rng_to_data(rng: random.Random) -> list:
    """``rng.getstate()`` as JSON data.

    Example:
        >>> rng = random.Random(3)
        >>> again = random.Random()
        >>> again.setstate(rng_from_data(json.loads(json.dumps(rng_to_data(rng)))))
        >>> again.random() == rng.random()
        True
    """
    return _state_to_data(rng.getstate())


def _state_to_data(state: tuple) -> list:
    version, internal, gauss = state
    return [version, list(internal), gauss]


def rng_from_data(data: Any) -> tuple:
    """The state :func:`rng_to_data` described, checked for ``random.Random.setstate``."""
    if not isinstance(data, list) or len(data) != 3:
        raise CheckpointError("a random state is [version, [625 numbers], gauss]")
    version, internal, gauss = data
    if version != 3 or not isinstance(internal, list) or len(internal) != 625:
        raise CheckpointError("a random state is [3, [625 numbers], gauss]")
    if not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**32 for v in internal):
        raise CheckpointError("a random state holds 32-bit numbers")
    return version, tuple(internal), _optional(_float)(gauss)


def validated_to_data(key: tuple, episodes: int, mean: float) -> list:
    """One validation mean as JSON data: ``[policy text, episodes, mean]``
    (``key``: the policy's :meth:`~basil_gp.Policy.key`).

    Example:
        >>> from basil_gp.language.syntax import parse
        >>> p = parse("if s[0] > 0.5 then 1 else 0")
        >>> validated_to_data(p.key(), 1000, 12.5)
        ['if s[0] > 0.5 then 1\\nelse 0\\n', 1000, 12.5]
        >>> validated_from_data([validated_to_data(p.key(), 1000, 12.5)]) == {(p.key(), 1000): 12.5}
        True
    """
    rules, fallback = key
    return [unparse(Policy(rules, fallback)), int(episodes), float(mean)]


def validated_from_data(data: Any) -> dict:
    """The validation means :func:`validated_to_data` described, by ``(key, episodes)``."""
    if not isinstance(data, list):
        raise CheckpointError("its validation means are not a list")
    out = {}
    for entry in data:
        if not isinstance(entry, list) or len(entry) != 3:
            raise CheckpointError("a validation mean is [policy text, episodes, mean]")
        text, episodes, mean = _str(entry[0]), _int(entry[1]), _float(entry[2])
        if episodes < 1 or not math.isfinite(mean):
            raise CheckpointError(f"a validation mean of {mean} on {episodes} episodes")
        out[parse(text).key(), episodes] = mean
    return out


# -- the whole checkpoint ---------------------------------------------------------------


def snapshot(*, config: dict, generation: int, population, archive, logbook, rng,
             elapsed: float, cpu: float, finished: bool = False,
             validated: dict | None = None) -> dict:
    """The run's state as JSON data (policies as text: later changes do not reach it);
    ``validated``: the toolbox's validation means (``toolbox.validated``)."""
    return freeze(config=config, generation=generation, population=population,
                  archive=archive, logbook=logbook, rng=rng, elapsed=elapsed, cpu=cpu,
                  finished=finished, validated=validated).data()


class Frozen:
    """A run's state captured cheaply (references, fitness values, random states), for
    :meth:`data` to write out later as :func:`snapshot` would have then.

    A search captures one every generation but writes one only every few: the capture
    copies what a later generation changes in place (a policy's fitness and figures,
    the archive's cells, the random states, the logbook's length) and shares the rest
    (rules are immutable; an archive keeps its own copies of its elites).
    """

    def __init__(self, *, config: dict, generation: int, population, archive, logbook, rng,
                 elapsed: float, cpu: float, finished: bool = False,
                 validated: dict | None = None):
        self.head = {
            "format": FORMAT,
            "version": VERSION,
            "config": _plain(config),
            "generation": int(generation),
            "finished": bool(finished),
            "elapsed": float(elapsed),
            "cpu": float(cpu),
        }
        self.rng = rng.getstate()
        self.population = [(p, _capture(p)) for p in population]
        self.grid = archive.grid()
        self.elites = [(cell, elite, _capture(elite)) for cell, elite in archive.items()]
        self.archive_rng = archive._rng.getstate()
        self.header = list(logbook.header or ())
        self.records = list(logbook)
        # validation means are only ever added: their number is their state
        self.validated = {} if validated is None else validated
        self.n_validated = len(self.validated)

    def data(self) -> dict:
        """The state as JSON data, exactly :func:`snapshot`'s at the capture."""
        validated = itertools.islice(self.validated.items(), self.n_validated)
        return {
            **self.head,
            "rng": _state_to_data(self.rng),
            "population": [_policy_data(p, held, _IN_POPULATION)
                           for p, held in self.population],
            "archive": {
                **self.grid,
                "elites": [_policy_data(elite, held) for _, elite, held in self.elites],
                "rng": _state_to_data(self.archive_rng),
            },
            "logbook": {"header": self.header, "records": [_plain(dict(r)) for r in self.records]},
            "validated": [validated_to_data(key, episodes, mean)
                          for (key, episodes), mean in validated],
        }


def freeze(**state) -> Frozen:
    """:class:`Frozen` of the keywords of :func:`snapshot`."""
    return Frozen(**state)


def _capture(policy: Policy) -> tuple:
    # the attributes as they are now: a later generation sets them anew, never in place
    return tuple(policy.fitness.values), dict(policy.__dict__)


def _policy_data(policy: Policy, held: tuple, fields: dict[str, Callable] = _FIELDS) -> dict:
    values, attributes = held
    data = {"text": unparse(policy), "fitness": [float(v) for v in values]}
    for name in fields:
        if name in attributes:
            data[name] = _plain(attributes[name])
    return data


def encode(state: dict) -> str:
    """The checkpoint file's text."""
    return json.dumps(state, separators=(",", ":")) + "\n"


def decode(text: str) -> dict:
    """The checkpoint's top level, checked; policies and archive are read by :func:`restore`.

    Example:
        >>> decode("[]")
        Traceback (most recent call last):
        ...
        basil_gp.app.checkpoint.CheckpointError: it is not a basil-gp checkpoint
    """
    try:
        state = json.loads(text)
    except ValueError as exc:
        raise CheckpointError(f"it is not JSON ({exc})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError("it is not a basil-gp checkpoint")
    if state.get("version") != VERSION:
        raise CheckpointError(
            f"version {state.get('version')!r} is not supported (this basil-gp reads {VERSION})"
        )
    for key, kind in (("config", dict), ("generation", int), ("finished", bool),
                      ("population", list), ("archive", dict), ("logbook", dict)):
        if not isinstance(state.get(key), kind) or (kind is int and isinstance(state[key], bool)):
            raise CheckpointError(f"its {key!r} is missing or not a {kind.__name__}")
    if state["generation"] < 0:
        raise CheckpointError("its generation is negative")
    for key in ("elapsed", "cpu"):
        value = _float(state.get(key, 0.0))
        if not math.isfinite(value) or value < 0:
            raise CheckpointError(f"its {key!r} is not a duration")
        state[key] = value
    return state


def restore(state: dict, toolbox) -> tuple[list[Policy], MapElites, tools.Logbook]:
    """The population, archive and logbook of ``state``; sets the toolbox's RNG state."""
    try:
        population = [policy_from_data(p, _IN_POPULATION) for p in state["population"]]
        archive = archive_from_data(state["archive"], toolbox.archive())
        logbook = logbook_from_data(state["logbook"])
        toolbox.rng.setstate(rng_from_data(state.get("rng")))
        if hasattr(toolbox, "validated"):  # a checkpoint of before has none: measured again
            toolbox.validated.update(validated_from_data(state.get("validated", [])))
    except CheckpointError:
        raise
    except BasilError as exc:  # a policy text that does not parse
        raise CheckpointError(f"a policy in it is invalid: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise CheckpointError(str(exc)) from None
    if not population:
        raise CheckpointError("its population is empty")
    return population, archive, logbook
