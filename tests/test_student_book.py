"""The student edition of the book hides every solution and changes nothing else."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from indoorloc.teaching.student_book import student_config, write_student_config

REPO = Path(__file__).resolve().parents[1]
MAIN = REPO / "book" / "_config.yml"

PAGE = """# A page

```{exercise}
:label: ex-tiny-1

Derive the midpoint rule.
```

```{solution} ex-tiny-1
The SECRET-ANSWER is the chord.
```
"""


def final_sphinx_config(path: Path) -> dict:
    """The Sphinx configuration jupyter-book derives from a ``_config.yml``."""
    from jupyter_book.config import get_final_config

    config, _ = get_final_config(
        user_yaml=path, cli_config={"latex_individualpages": False}, sourcedir=REPO
    )
    return config


def test_student_config_hides_solutions_and_keeps_the_rest(tmp_path):
    out = write_student_config(MAIN, tmp_path / "_config.yml")
    main = final_sphinx_config(MAIN)
    student = final_sphinx_config(out)
    assert not main.get("hide_solutions", False)
    assert student.pop("hide_solutions") is True
    main.pop("hide_solutions", None)
    # the sources hold the solutions: the student edition neither copies nor offers them
    assert main.get("html_copy_source", True)
    assert student.pop("html_copy_source") is False
    assert student["html_theme_options"].pop("use_download_button") is False
    assert student == main


def test_student_config_leaves_its_input_alone():
    config = yaml.safe_load(MAIN.read_text())
    before = copy.deepcopy(config)
    student_config(config)
    assert config == before


def test_unreadable_config_names_the_file(tmp_path):
    bad = tmp_path / "_config.yml"
    bad.write_text("sphinx: [unclosed\n")
    with pytest.raises(ValueError, match=r"_config\.yml: cannot read"):
        write_student_config(bad, tmp_path / "out.yml")


def build_page(tmp_path: Path, hide_solutions: bool) -> str:
    from sphinx.application import Sphinx

    src = tmp_path / f"src-{hide_solutions}"
    src.mkdir()
    (src / "index.md").write_text(PAGE)
    out = tmp_path / f"html-{hide_solutions}"
    app = Sphinx(
        srcdir=str(src),
        confdir=None,
        outdir=str(out),
        doctreedir=str(tmp_path / f"doctrees-{hide_solutions}"),
        buildername="html",
        confoverrides={
            "extensions": ["myst_parser", "sphinx_exercise"],
            "hide_solutions": hide_solutions,
        },
        status=None,
        warning=None,
        freshenv=True,
    )
    app.build()
    return (out / "index.html").read_text()


def test_student_build_drops_the_solution_text(tmp_path):
    hide = final_sphinx_config(write_student_config(MAIN, tmp_path / "_config.yml"))
    student = build_page(tmp_path, hide["hide_solutions"])
    teacher = build_page(tmp_path, final_sphinx_config(MAIN).get("hide_solutions", False))
    assert "midpoint rule" in student and "midpoint rule" in teacher
    assert "SECRET-ANSWER" in teacher
    assert "SECRET-ANSWER" not in student
