"""The student edition of the book: the same configuration with the solutions hidden.

``make book-student`` writes this configuration beside its output and builds the book
with it, so the two editions cannot drift apart: everything but ``hide_solutions`` (the
sphinx-exercise switch that drops every ``{solution}`` block) and the pages' downloadable
sources (which hold the solutions) comes from ``book/_config.yml``.
Run as ``python -m indoorloc.teaching.student_book MAIN OUT``.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import yaml

__all__ = ["student_config", "write_student_config"]


def student_config(config: dict) -> dict:
    """``config`` (a parsed ``_config.yml``) with sphinx-exercise's solutions hidden."""
    out = copy.deepcopy(config)
    sphinx = out.setdefault("sphinx", {})
    if not isinstance(sphinx, dict):
        raise ValueError(f"book config: 'sphinx' must be a mapping, got {type(sphinx).__name__}")
    extra = sphinx.setdefault("config", {})
    extra["hide_solutions"] = True
    # The pages' sources (.md, .ipynb) hold the solutions: no copies, no download button.
    extra["html_copy_source"] = False
    extra.setdefault("html_theme_options", {})["use_download_button"] = False
    # Merge that one theme option into jupyter-book's instead of replacing them all.
    sphinx["recursive_update"] = True
    return out


def write_student_config(main: str | Path, out: str | Path) -> Path:
    """Read the book's ``main`` configuration and write the student edition to ``out``."""
    main, out = Path(main), Path(out)
    try:
        config = yaml.safe_load(main.read_text(encoding="utf8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{main}: cannot read the book configuration: {exc}") from None
    if not isinstance(config, dict):
        raise ValueError(f"{main}: the book configuration is not a mapping")
    out.parent.mkdir(parents=True, exist_ok=True)
    header = f"# Generated from {main} by indoorloc.teaching.student_book; do not edit.\n"
    out.write_text(header + yaml.safe_dump(student_config(config), sort_keys=False))
    return out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m indoorloc.teaching.student_book MAIN_CONFIG OUT_CONFIG")
        return 2
    try:
        write_student_config(*args)
    except ValueError as exc:
        print(exc, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
