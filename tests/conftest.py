"""Shared fixtures: small valid logs to damage, and the CLI run in-process."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings
from log_fixtures import make_valid_log

from indoorloc.cli.main import main
from indoorloc.logs import write_log

# Property-based tests explore the same cases on every run, so a build is repeatable;
# HYPOTHESIS_PROFILE=explore searches fresh random cases when hunting for bugs.
settings.register_profile("repeatable", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


@pytest.fixture
def valid_log_dir(tmp_path):
    return write_log(make_valid_log(), tmp_path / "log")


@pytest.fixture
def cli(capsys):
    """Run the CLI in-process; returns (exit code, stdout, stderr)."""

    def run(*args):
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run
