"""``indoorloc simulate``: drive a scenario in the simulated lab and write its log.

The same scenario, seed and engine always write byte-identical files.
"""

from __future__ import annotations

import sys

from ..simulation import ENGINES


def add_command(sub) -> None:
    p = sub.add_parser("simulate", help="simulate a scenario, write a log", description=__doc__)
    p.add_argument("--scenario", help="scenario name (see --list)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--engine", choices=ENGINES, default="kinematic", help="default kinematic")
    p.add_argument("--out", help="log directory to write (created if needed)")
    p.add_argument("--list", action="store_true", help="list the scenarios")
    p.set_defaults(handler=handle)


def handle(args) -> int:
    from ..logs import write_log
    from ..simulation.scenarios import SCENARIOS, run_scenario

    if args.list:
        for name, sc in SCENARIOS.items():
            print(f"{name:12s} {sc.description}")
        return 0
    if not args.scenario or not args.out:
        raise ValueError("give --scenario NAME and --out DIR (or --list)")
    try:
        log = run_scenario(args.scenario, seed=args.seed, engine=args.engine)
    except RuntimeError as exc:  # the follower did not finish: say where, no traceback
        print(f"indoorloc simulate: {exc}", file=sys.stderr)
        return 1
    path = write_log(log, args.out)
    rows = ", ".join(f"{name} {len(frame)}" for name, frame in log.streams.items())
    t_end = float(log.ground_truth["t"].iloc[-1])
    print(f"{path}: {args.scenario} ({args.engine}, seed {args.seed}), {t_end:.1f} s: {rows}")
    return 0
