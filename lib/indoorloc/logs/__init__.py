"""The project's log format: a directory of CSV streams plus ``meta.toml``.

See :mod:`indoorloc.logs.schema` for the streams and their columns, and the book's
appendix "The log format", which is rendered from the same schema.
"""

import importlib

from .errors import LogFormatError, LogProblem
from .schema import FORMAT_VERSION, STREAMS

__all__ = [
    "FORMAT_VERSION",
    "STREAMS",
    "Log",
    "LogFormatError",
    "LogProblem",
    "Message",
    "read_log",
    "write_csv",
    "write_log",
]

_FROM_IO = ("Log", "Message", "read_log", "write_csv", "write_log")
"""Names loaded from :mod:`.io` on first use (PEP 562): it imports pandas, which would
cost every ``indoorloc`` command its start-up time, even ``--help``."""


def __getattr__(name: str):
    if name in _FROM_IO:
        return getattr(importlib.import_module(".io", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
