"""Importers: other groups' log formats -> the project's log format (:mod:`indoorloc.logs`).

Each importer is a function ``import_<format>(src, **options) -> Log`` that reads the
source files, handles the format's known traps (the datasets' README lists them) and
records what it did in ``meta["source"]``, so a reader of the log can tell measured
data from what the importer decided. ``indoorloc import FORMAT SRC --out DIR`` runs one.
"""

from __future__ import annotations

import hashlib
import importlib
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pandas is imported where a table is read: `indoorloc --help` lists
    # FORMATS without it
    import pandas as pd

    from ..io import Log

__all__ = ["FORMATS", "file_sha256", "need", "read_table", "run_importer", "source_meta"]

FORMATS = {
    "mrclam": ("mrclam", "import_mrclam"),
    "rosbag": ("rosbag", "import_rosbag"),
    "csv": ("csv_generic", "import_csv"),
    "enmt482": ("enmt482", "import_enmt482"),
    "ucsd": ("ucsd", "import_ucsd"),
}
"""Format name on the command line -> (module, function)."""


def run_importer(fmt: str, src: str | Path, **options) -> Log:
    """Import ``src`` with the importer of format ``fmt``."""
    try:
        module, func = FORMATS[fmt]
    except KeyError:
        raise KeyError(f"no importer {fmt!r}; known: {', '.join(FORMATS)}") from None
    mod = importlib.import_module(f"{__name__}.{module}")
    return getattr(mod, func)(Path(src), **options)


def file_sha256(path: Path) -> str:
    """sha256 of a source file, recorded in ``meta["source"]`` for provenance."""
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def source_meta(fmt: str, files: list[Path], notes: list[str], **extra) -> dict:
    """The ``[source]`` table: importer, input files with sha256, and what was done."""
    return {
        "importer": fmt,
        "files": {p.name: file_sha256(p) for p in files},
        "notes": list(notes),
        **extra,
    }


def need(path: Path) -> Path:
    """``path`` if it exists, else a FileNotFoundError naming it."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: not found")
    return path


def read_table(path: Path, **options) -> pd.DataFrame:
    """``pandas.read_csv`` whose errors (bad quoting, encoding, no columns) name the file."""
    import pandas as pd

    need(path)
    try:
        return pd.read_csv(path, **options)
    except (ValueError, pd.errors.ParserError) as exc:
        raise ValueError(f"{path}: {exc}") from None
