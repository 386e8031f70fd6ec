"""The project's log format: a directory of CSV streams plus ``meta.toml``.

See :mod:`indoorloc.logs.schema` for the streams and their columns, and the book's
appendix "The log format", which is rendered from the same schema.
"""

from .errors import LogFormatError, LogProblem
from .io import Log, Message, read_log, write_log
from .schema import FORMAT_VERSION, STREAMS

__all__ = [
    "FORMAT_VERSION",
    "STREAMS",
    "Log",
    "LogFormatError",
    "LogProblem",
    "Message",
    "read_log",
    "write_log",
]
