"""The exercise registry and the machinery that runs a check on a student's file."""

from __future__ import annotations

import importlib.util
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["CheckResult", "Exercise", "check_file", "exercise", "exercise_names", "get_exercise"]

REPO = Path(__file__).resolve().parents[3]
"""The repository checkout: the stubs and the reference solutions live there, not in the
installed package, so that a wheel handed to students carries no answers."""


@dataclass
class CheckResult:
    exercise: str
    seed: int
    cases: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.problems and self.cases > 0

    def report(self) -> str:
        if self.passed:
            return f"{self.exercise}: ok ({self.cases} cases agree; seed {self.seed})"
        lines = [f"{self.exercise}: {len(self.problems)} problem(s) (seed {self.seed}):"]
        lines += [f"  - {p}" for p in self.problems]
        return "\n".join(lines)


@dataclass(frozen=True)
class Exercise:
    name: str
    function: str
    chapter: str
    label: str
    summary: str
    check: Callable[[Callable, np.random.Generator, CheckResult], None]

    @property
    def stub_path(self) -> Path:
        return REPO / "notebooks" / "exercises" / f"{self.name.replace('-', '_')}.py"

    @property
    def solution_path(self) -> Path:
        """The reference solution, ``solutions/<name>.py`` in the repository checkout."""
        path = REPO / "solutions" / f"{self.name.replace('-', '_')}.py"
        if not path.is_file():
            raise FileNotFoundError(
                f"{path}: no reference solution for {self.name!r} (the reference solutions"
                " are in the repository's solutions/ folder, not in the installed package)"
            )
        return path


_EXERCISES: dict[str, Exercise] = {}


def exercise(name: str, function: str, chapter: str, label: str, summary: str):
    """Register ``check(student_function, rng, result)`` for an exercise."""

    def wrap(check):
        _EXERCISES[name] = Exercise(name, function, chapter, label, summary, check)
        return check

    return wrap


def _load_all() -> None:
    from . import exercises  # noqa: F401  (registers the checks)


def exercise_names() -> list[str]:
    _load_all()
    return sorted(_EXERCISES)


def get_exercise(name: str) -> Exercise:
    _load_all()
    try:
        return _EXERCISES[name]
    except KeyError:
        raise KeyError(f"no exercise {name!r}; known: {', '.join(sorted(_EXERCISES))}") from None


class StudentError(Exception):
    """The student's code raised; carries a short, readable account of where."""


def call_student(func: Callable, *args, case: str = ""):
    """Call the student's function; turn an exception into a message naming the case."""
    try:
        return func(*args)
    except NotImplementedError:
        raise StudentError(
            "the function is not implemented yet (it raises NotImplementedError)"
        ) from None
    except Exception as exc:
        frames = traceback.extract_tb(exc.__traceback__)
        where = frames[-1] if frames else None
        at = f" at {Path(where.filename).name}:{where.lineno} ({where.line})" if where else ""
        raise StudentError(
            f"on case {case!r} your function raised {type(exc).__name__}: {exc}{at}"
        ) from None


def check_file(name: str, path: str | Path, seed: int | None = None) -> CheckResult:
    """Load ``path``, find the exercise's function in it and run the check."""
    ex = get_exercise(name)
    if seed is None:
        seed = int(np.random.SeedSequence().generate_state(1)[0] % 100_000)
    result = CheckResult(name, seed)
    path = Path(path)
    if not path.exists():
        result.problems.append(f"{path}: no such file")
        return result
    spec = importlib.util.spec_from_file_location(f"student_{ex.function}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        result.problems.append(f"{path} does not import: {type(exc).__name__}: {exc}")
        return result
    func = getattr(module, ex.function, None)
    if not callable(func):
        result.problems.append(f"{path} defines no function {ex.function}()")
        return result
    try:
        ex.check(func, np.random.default_rng(seed), result)
    except StudentError as exc:
        result.problems.append(str(exc))
    return result
