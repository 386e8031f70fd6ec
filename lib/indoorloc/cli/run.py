"""``indoorloc run NAME``: run a registered experiment (the same code the book calls).

``--workers N`` / ``--scheduler tcp://HOST:PORT`` run its Monte Carlo trials on a Dask
cluster (local, or one started with ``dask scheduler`` and ``dask worker``); the results
are the same as on the default local process pool.
"""

from __future__ import annotations

import json

from .. import experiments
from ._cluster import add_cluster_options, cluster_executor


def add_command(sub) -> None:
    p = sub.add_parser("run", help="run a registered experiment", description=__doc__)
    p.add_argument("name", nargs="?", help="experiment name (see --list)")
    p.add_argument("--list", action="store_true", help="list the registered experiments")
    p.add_argument("--seed", type=int, default=0, help="first random seed (default 0)")
    p.add_argument("--seeds", type=int, default=1, help="number of seeds for Monte Carlo runs")
    p.add_argument("--quick", action="store_true", help="a smaller, faster version")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_cluster_options(p)
    p.set_defaults(handler=handle)


def handle(args) -> int:
    if args.list or not args.name:
        for name in experiments.names():
            print(f"{name:28s} {experiments.get(name).description}")
        return 0 if args.list else 2
    if args.seeds < 1:
        raise ValueError("--seeds must be at least 1")
    from ..experiments.montecarlo import default_executor

    experiments.get(args.name)  # an unknown name fails before a cluster starts
    with cluster_executor(args) as executor, default_executor(executor):
        result = experiments.run(args.name, seed=args.seed, seeds=args.seeds, quick=args.quick)
    if args.json:
        print(json.dumps(result, indent=None, sort_keys=False, default=float))
    else:
        _print_tree(result)
    return 0


def _print_tree(obj, indent: str = "") -> None:
    for key, value in obj.items():
        if isinstance(value, dict):
            print(f"{indent}{key}:")
            _print_tree(value, indent + "  ")
        else:
            print(f"{indent}{key}: {value}")
