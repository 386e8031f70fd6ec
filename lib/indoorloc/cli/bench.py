"""``indoorloc bench``: speed and memory benchmarks, as rates and ratios from one run."""

from __future__ import annotations

import json

from .. import benchmarks


def add_command(sub) -> None:
    p = sub.add_parser("bench", help="run the benchmarks", description=__doc__)
    p.add_argument("--only", nargs="*", help="run only these benchmarks")
    p.add_argument("--list", action="store_true", help="list the benchmarks")
    p.add_argument("--quick", action="store_true", help="short runs (noisier numbers)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=handle)


def handle(args) -> int:
    if args.list:
        print("\n".join(benchmarks.names()))
        return 0
    result = benchmarks.run_all(args.only, quick=args.quick)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:36s} {value:.4g}" if isinstance(value, float) else f"{key:36s} {value}")
    return 0
