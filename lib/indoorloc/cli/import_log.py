"""``indoorloc import FORMAT SRC --out DIR``: turn another group's log into this project's format.

The written log is read back through the same checks as ``indoorloc validate``; the
command fails if the importer produced anything they reject.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..logs.importers import FORMATS  # light: pandas is imported by run_importer
from ..logs.schema import STREAMS


def _pairs(items: list[str] | None, what: str) -> dict[str, str]:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise ValueError(f"{what} {item!r}: expected NAME=VALUE")
        out[key.strip()] = value.strip()
    return out


def add_command(sub) -> None:
    p = sub.add_parser("import", help="import a log from another format", description=__doc__)
    p.add_argument("format", choices=sorted(FORMATS), help="source format")
    p.add_argument("src", help="source file or directory")
    p.add_argument("--out", required=True, help="log directory to write")
    p.add_argument("--force", action="store_true", help="replace a log already in --out")
    p.add_argument(
        "--add", action="store_true", help="add the imported streams to the log in --out"
    )
    g = p.add_argument_group("mrclam / ucsd")
    g.add_argument("--robot", type=int, default=3, help="MRCLAM robot number (default 3)")
    g.add_argument("--run", type=int, default=20, help="UCSD run number (default 20)")
    g = p.add_argument_group("rosbag")
    g.add_argument(
        "--topic", action="append", metavar="STREAM=TOPIC", help="topic feeding a stream"
    )
    g = p.add_argument_group("csv")
    g.add_argument("--stream", choices=sorted(STREAMS), help="stream the CSV holds")
    g.add_argument(
        "--column", action="append", metavar="COL=SOURCE", help="schema column <- source column"
    )
    g.add_argument("--unit", action="append", metavar="COL=UNIT", help="unit of a source column")
    g.add_argument("--delimiter", default=",", help="CSV field separator (default ',')")
    p.set_defaults(handler=handle)


def _options(args) -> dict:
    if args.format == "mrclam":
        return {"robot": args.robot}
    if args.format == "ucsd":
        return {"run": args.run}
    if args.format == "rosbag":
        return {"topics": _pairs(args.topic, "--topic")}
    if args.format == "csv":
        if not args.stream or not args.column:
            raise ValueError("csv needs --stream and at least one --column COL=SOURCE")
        return {
            "stream": args.stream,
            "columns": _pairs(args.column, "--column"),
            "units": _pairs(args.unit, "--unit"),
            "delimiter": args.delimiter,
        }
    return {}


def handle(args) -> int:
    from ..logs.importers import run_importer
    from ..logs.io import read_log, write_log

    out = Path(args.out)
    existing = [out / s.file for s in STREAMS.values() if (out / s.file).exists()]
    has_log = (out / "meta.toml").exists() or bool(existing)
    if args.add and args.force:
        raise ValueError("--add and --force exclude each other")
    if has_log and not (args.add or args.force):
        raise ValueError(f"{out} already holds a log: use --force to replace it or --add")
    log = run_importer(args.format, args.src, **_options(args))
    if args.add:
        if not has_log:
            raise ValueError(f"--add: {out} holds no log to add to")
        base = read_log(out) if existing else None
        clash = [s for s in log.streams if base is not None and s in base.streams]
        if clash:
            raise ValueError(f"--add: {out} already has {', '.join(clash)}")
        if base is not None:
            old, new = base.meta.setdefault("source", {}), log.meta.get("source", {})
            old.setdefault("notes", []).extend(new.get("notes", []))
            old.setdefault("files", {}).update(new.get("files", {}))
            log.meta, log.streams = base.meta, {**base.streams, **log.streams}
    elif args.force:
        for f in [*existing, out / "meta.toml"]:
            f.unlink(missing_ok=True)
    write_log(log, out)
    written = read_log(out)  # raises LogFormatError naming every problem
    rows = ", ".join(f"{name} {len(frame)}" for name, frame in written.streams.items())
    print(f"{out}: imported {args.format} ({rows})", file=sys.stdout)
    return 0
