"""Registered experiments: what the book's chapters and ``indoorloc run NAME`` both call.

A chapter figure and a number on the command line come from the same function. To add
one, put a module in this package and decorate a function::

    @register("northstar-accuracy", "Northstar error against distance (Sec. 4.7)")
    def northstar_accuracy(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
        ...

The function returns a JSON-serialisable dict. Modules here are discovered
automatically, so registering needs no edit elsewhere.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Experiment", "get", "names", "register", "run"]


@dataclass(frozen=True)
class Experiment:
    name: str
    description: str
    func: Callable[..., dict]


_REGISTRY: dict[str, Experiment] = {}


def register(name: str, description: str):
    """Decorator registering ``func(seed=, seeds=, quick=) -> dict`` under ``name``."""

    def wrap(func):
        if name in _REGISTRY and _REGISTRY[name].func is not func:
            raise ValueError(f"experiment {name!r} registered twice")
        _REGISTRY[name] = Experiment(name, description, func)
        return func

    return wrap


def _discover() -> None:
    for mod in pkgutil.iter_modules(__path__):
        importlib.import_module(f"{__name__}.{mod.name}")


def names() -> list[str]:
    _discover()
    return sorted(_REGISTRY)


def get(name: str) -> Experiment:
    _discover()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"no experiment {name!r}; known: {', '.join(sorted(_REGISTRY))}") from None


def run(name: str, seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    """Run a registered experiment by name."""
    return get(name).func(seed=seed, seeds=seeds, quick=quick)
