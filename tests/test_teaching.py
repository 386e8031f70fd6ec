"""Exercise checks: reference solutions pass, stubs fail, mistakes get a useful message."""

from __future__ import annotations

import pytest

from indoorloc.teaching import check_file, exercise_names, get_exercise

NAMES = exercise_names()


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reference_solution_passes(name, seed):
    result = check_file(name, get_exercise(name).solution_path, seed=seed)
    assert result.passed, result.report()


@pytest.mark.parametrize("name", NAMES)
def test_student_stub_fails_and_says_why(name):
    result = check_file(name, get_exercise(name).stub_path, seed=0)
    assert not result.passed
    assert "not implemented" in result.report()


@pytest.mark.parametrize("name", NAMES)
def test_exercise_is_in_its_chapter(name):
    ex = get_exercise(name)
    chapter = (ex.stub_path.parents[1] / f"{ex.chapter}.md").read_text()
    assert f":label: {ex.label}" in chapter
    assert ex.stub_path.name in chapter or name in chapter


def test_a_common_mistake_gets_a_specific_hint(tmp_path):
    solution = get_exercise("odometry-ticks").solution_path.read_text()
    no_unwrap = solution.replace(" + half) % (2 * half) - half", ")")
    assert no_unwrap != solution
    path = tmp_path / "mine.py"
    path.write_text(no_unwrap)
    report = check_file("odometry-ticks", path, seed=3).report()
    assert "16-bit counter roll-over is not unwrapped" in report


def test_euler_instead_of_the_arc_is_named(tmp_path):
    solution = get_exercise("odometry-ticks").solution_path.read_text()
    euler = solution.replace("mid = theta[:-1] + dth / 2.0", "mid = theta[:-1]").replace(
        "chord = dp * np.sinc(dth / (2.0 * np.pi))", "chord = dp"
    )
    path = tmp_path / "euler.py"
    path.write_text(euler)
    assert "exact arc" in check_file("odometry-ticks", path, seed=4).report()


def test_broken_files_are_reported_not_raised(tmp_path, cli):
    bad = tmp_path / "bad.py"
    bad.write_text("def my_odometry(:\n")
    code, out, _ = cli("check", "odometry-ticks", bad)
    assert code == 1 and "does not import: SyntaxError" in out
    other = tmp_path / "other.py"
    other.write_text("def something_else():\n    pass\n")
    code, out, _ = cli("check", "odometry-ticks", other)
    assert code == 1 and "defines no function my_odometry()" in out
    raises = tmp_path / "raises.py"
    raises.write_text("def my_odometry(a, b, p):\n    return 1 / 0\n")
    code, out, _ = cli("check", "odometry-ticks", raises)
    assert code == 1 and "ZeroDivisionError" in out and "raises.py:2" in out
