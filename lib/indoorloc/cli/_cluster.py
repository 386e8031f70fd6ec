"""``--workers N`` / ``--scheduler ADDR``: where the commands that run many trials run them."""

from __future__ import annotations


def add_cluster_options(parser) -> None:
    """Add the two options to ``parser``; :func:`cluster_executor` turns them into an executor."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="run on a local Dask cluster of N single-threaded worker processes",
    )
    group.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run on the Dask cluster of this scheduler (started with `dask scheduler`)",
    )


def cluster_executor(args):
    """Context manager: the Dask executor the options ask for, or None (the local default)."""
    from ..experiments.montecarlo import dask_executor

    return dask_executor(workers=args.workers, scheduler=args.scheduler)
