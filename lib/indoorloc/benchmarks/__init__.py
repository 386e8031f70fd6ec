"""Benchmarks behind ``indoorloc bench``: each reports ratios or rates measured in one run.

Speed targets live here, never in timed tests. A module in this package registers a
function returning a dict of numbers; ``indoorloc bench --json`` merges them all::

    @register_bench("ekf")
    def ekf_rates(quick: bool = False) -> dict: ...
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable

__all__ = ["names", "register_bench", "run_all"]

_BENCHES: dict[str, Callable[..., dict]] = {}


def register_bench(name: str):
    def wrap(func):
        _BENCHES[name] = func
        return func

    return wrap


def _discover() -> None:
    for mod in pkgutil.iter_modules(__path__):
        importlib.import_module(f"{__name__}.{mod.name}")


def names() -> list[str]:
    _discover()
    return sorted(_BENCHES)


def run_all(only: list[str] | None = None, quick: bool = False) -> dict:
    """Run every benchmark (or those named in ``only``) and merge their results."""
    _discover()
    unknown = sorted(set(only or []) - set(_BENCHES))
    if unknown:
        raise KeyError(f"no benchmark {', '.join(unknown)}; known: {', '.join(sorted(_BENCHES))}")
    out: dict = {}
    for name in sorted(_BENCHES):
        if only and name not in only:
            continue
        out.update(_BENCHES[name](quick=quick))
    return out
