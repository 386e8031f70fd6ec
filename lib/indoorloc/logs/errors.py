"""Problems found in a log, each naming the file, the line and the field."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LogProblem:
    """One thing wrong with a log. ``line`` is 1-based (the CSV header is line 1).

    A ``warning`` is worth a look but does not stop the log being read (an unknown key in
    ``[sensors.*]``, a sensor whose stream the log lacks).
    """

    file: str
    line: int | None
    field: str | None
    message: str
    warning: bool = False

    def __str__(self) -> str:
        where = self.file if self.line is None else f"{self.file}:{self.line}"
        if self.warning:
            where += ": warning"
        return (
            f"{where}: {self.field}: {self.message}" if self.field else f"{where}: {self.message}"
        )


class LogFormatError(ValueError):
    """A log that cannot be read as it is; carries every problem found, not only the first."""

    def __init__(self, problems: list[LogProblem]):
        self.problems = [p for p in problems if not p.warning]
        super().__init__("\n".join(str(p) for p in self.problems))
