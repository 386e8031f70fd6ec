"""Teaching: implementation exercises with automatic checks.

Each implementation exercise of the book has three parts, kept apart:

- a **student stub** in ``notebooks/exercises/<name>.py`` (the signature and a docstring,
  raising ``NotImplementedError``);
- a **reference solution** in ``solutions/<name>.py`` of the repository (not shipped in
  the installed package, so a wheel given to students carries no answers);
- a **check** registered here, which loads a student's file, runs the function on fresh
  random cases and on targeted cases, compares it with the library's own implementation
  and says *what* is wrong, not only that something is.

Students run ``indoorloc check <name> path/to/their_file.py``. The test suite runs every
check against its reference solution (must pass) and its stub (must fail).
"""

from .checks import CheckResult, check_file, exercise_names, get_exercise

__all__ = ["CheckResult", "check_file", "exercise_names", "get_exercise"]
