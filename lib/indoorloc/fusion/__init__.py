"""Localization by fusion: the thesis's gyrodometry and methods 1 and 2, and filters beyond them.

Every method is an online :class:`~indoorloc.fusion.base.Estimator` registered by
name; :func:`localize` replays a log through one. Importing this package imports every
method module so that the registry is complete.
"""

import importlib
import pkgutil

from .base import Estimator, localize, make, method_names, register_method

__all__ = ["DEFAULT_METHOD", "Estimator", "localize", "make", "method_names", "register_method"]

DEFAULT_METHOD = "ekf"
"""The method a command runs when none is named (``indoorloc batch``). A stand-in until
the recommended estimator (issue 16) sets it; commands read it from here only."""

for _mod in pkgutil.iter_modules(__path__):
    if _mod.name != "base":
        importlib.import_module(f"{__name__}.{_mod.name}")
