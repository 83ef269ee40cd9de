"""The docstring examples run: every module of the installed package whose docstrings hold a
``>>>`` example is run by :mod:`doctest` (the package as installed, so the examples are those
users read through ``help()``)."""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import pkgutil

import pytest

import handeye

#: Modules whose examples need an optional dependency, and that dependency.
NEEDS = {"handeye.io.bags": "rosbags", "handeye.vision": "cv2"}


def modules_with_examples() -> list[str]:
    names = ["handeye"]
    names += [m.name for m in pkgutil.walk_packages(handeye.__path__, "handeye.")]
    with_examples = []
    for name in names:
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec else None
        if origin and origin.endswith(".py"):
            with open(origin, encoding="utf-8") as source:
                if ">>> " in source.read():
                    with_examples.append(name)
    return sorted(with_examples)


MODULES = modules_with_examples()


def test_examples_are_found() -> None:
    assert "handeye.solvers.daniilidis" in MODULES and len(MODULES) >= 5


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name: str) -> None:
    for prefix, dependency in NEEDS.items():
        if name.startswith(prefix):
            pytest.importorskip(dependency)
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"
    assert result.attempted > 0, f"{name} holds '>>> ' but doctest found no example"
