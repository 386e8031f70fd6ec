"""The calibration chapter's implementation exercise: its check names the usual mistake."""

from indoorloc.teaching import check_file, get_exercise


def test_one_sigma_instead_of_three_is_named(tmp_path):
    solution = get_exercise("gyro-settle").solution_path.read_text()
    one_sigma = solution.replace("3.0 * noise.adev(length)", "noise.adev(length)")
    assert one_sigma != solution
    path = tmp_path / "mine.py"
    path.write_text(one_sigma)
    report = check_file("gyro-settle", path, seed=4).report()
    assert "one standard error is used, not three" in report
