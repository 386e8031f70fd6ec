"""Any CSV with one stream's data -> that stream, by a column mapping and unit conversions.

``columns`` maps each of the stream's columns (``indoorloc.logs.schema``) to a column of
the source file; ``units`` gives the source unit of any column that is not already in
the schema's unit. Conversions (to SI and radians) are exact factors, listed in
:data:`UNITS`; a unit of the wrong kind (``deg`` for a length) is an error.

Example (a robot logging milliseconds, millimetres per second and degrees per second)::

    import_csv(path, "odometry", columns={"t": "stamp", "v": "speed", "omega": "turn"},
               units={"t": "ms", "v": "mm/s", "omega": "deg/s"})
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from ..io import Log
from ..schema import STREAMS
from . import read_table, source_meta

__all__ = ["UNITS", "import_csv"]

_DEG = math.pi / 180.0
UNITS: dict[str, tuple[str, float]] = {
    # unit: (schema unit it converts to, factor)
    "s": ("s", 1.0),
    "ms": ("s", 1e-3),
    "us": ("s", 1e-6),
    "ns": ("s", 1e-9),
    "m": ("m", 1.0),
    "cm": ("m", 1e-2),
    "mm": ("m", 1e-3),
    "m/s": ("m/s", 1.0),
    "cm/s": ("m/s", 1e-2),
    "mm/s": ("m/s", 1e-3),
    "rad": ("rad", 1.0),
    "deg": ("rad", _DEG),
    "rad/s": ("rad/s", 1.0),
    "deg/s": ("rad/s", _DEG),
    "m^2": ("m^2", 1.0),
    "cm^2": ("m^2", 1e-4),
    "mm^2": ("m^2", 1e-6),
    "rad^2": ("rad^2", 1.0),
    "deg^2": ("rad^2", _DEG**2),
    "ticks": ("ticks", 1.0),
    "-": ("-", 1.0),
}
"""Source units accepted, with the schema unit each converts to and the factor."""


def import_csv(
    src: Path,
    stream: str,
    columns: dict[str, str],
    units: dict[str, str] | None = None,
    delimiter: str = ",",
) -> Log:
    """Read ``src`` as stream ``stream``; see the module docstring."""
    try:
        spec = STREAMS[stream]
    except KeyError:
        raise ValueError(f"no stream {stream!r}; known: {', '.join(STREAMS)}") from None
    units = dict(units or {})
    for col in [*columns, *units]:
        if spec.column(col) is None:
            known = ", ".join(c.name for c in spec.columns)
            raise ValueError(f"{stream} has no column {col!r}; its columns: {known}")
    for col in units:
        if col not in columns:
            raise ValueError(f"unit given for {col!r}, which is not mapped to a source column")
    frame = read_table(src, sep=delimiter, skipinitialspace=True)
    frame.columns = [str(c).strip() for c in frame.columns]
    missing = [f"{dst}={s}" for dst, s in columns.items() if s not in frame.columns]
    if missing:
        raise ValueError(
            f"{src}:1: no source column for {', '.join(missing)}; header: {list(frame.columns)!r}"
        )
    out, notes = {}, []
    for col, source in columns.items():
        target = spec.column(col)
        unit = units.get(col, target.unit)
        if unit not in UNITS:
            raise ValueError(f"unknown unit {unit!r} for {col}; known: {', '.join(UNITS)}")
        to, factor = UNITS[unit]
        if to != target.unit:
            raise ValueError(f"{col} is in {target.unit}; {unit!r} converts to {to}")
        values = frame[source]
        if factor != 1.0:
            # Integers (ns stamps) stay exact until this one multiplication.
            values = pd.to_numeric(values, errors="coerce").to_numpy(dtype=float) * factor
            notes.append(f"{col} <- {source} [{unit}] x {factor:.12g}")
        else:
            notes.append(f"{col} <- {source}")
        out[col] = values
    result = pd.DataFrame(out)
    meta = {"source": source_meta("csv", [src], [f"{stream}.csv: {', '.join(notes)}"])}
    return Log(meta, {stream: result})
