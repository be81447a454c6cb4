"""Every docstring example in the package runs as a doctest, and every public name has one."""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import inspect
import pkgutil
import re

import pytest

import basil_gp

MODULES = ["basil_gp"] + sorted(
    name for _, name, _ in pkgutil.walk_packages(basil_gp.__path__, prefix="basil_gp.")
)

# Modules that import an optional dependency, with the module it is.
NEEDS = {"basil_gp.engine.fast_lander": "Box2D"}

# Public names whose example is still to be written, with where it goes. The test below
# fails as soon as one of them gains an example, so that this list only shrinks.
PENDING: dict[str, str] = {}


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    if name in NEEDS and importlib.util.find_spec(NEEDS[name]) is None:
        pytest.skip(f"{name} needs {NEEDS[name]}")
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def _runnable_examples(obj) -> list[doctest.Example]:
    """The doctest examples of ``obj``'s docstring that are not skipped."""
    examples = doctest.DocTestParser().get_examples(inspect.getdoc(obj) or "")
    return [e for e in examples if not e.options.get(doctest.SKIP)]


@pytest.mark.parametrize("name", sorted(basil_gp.__all__))
def test_public_name_has_an_example(name):
    obj = getattr(basil_gp, name)
    examples = _runnable_examples(obj)
    if name in PENDING:
        assert not examples, f"{name} has an example now: remove it from PENDING"
        pytest.xfail(f"{name} needs an Example: section in {PENDING[name]}")
    doc = inspect.getdoc(obj) or ""
    assert re.search(r"^Examples?:$", doc, re.M), f"{name}'s docstring has no 'Example:' section"
    assert examples, f"{name}'s docstring has no doctest example that runs (>>> lines)"
    module = obj if inspect.ismodule(obj) else inspect.getmodule(obj)
    assert module.__name__ in MODULES, f"{name} is defined outside the doctested modules"


def test_pending_names_are_public():
    assert set(PENDING) <= set(basil_gp.__all__)
