"""``indoorloc check EXERCISE FILE``: check your solution of an implementation exercise."""

from __future__ import annotations


def add_command(sub) -> None:
    p = sub.add_parser("check", help="check an exercise solution", description=__doc__)
    p.add_argument("exercise", nargs="?", help="exercise name (see --list)")
    p.add_argument("file", nargs="?", help="your Python file")
    p.add_argument("--seed", type=int, help="random cases seed (default: fresh each run)")
    p.add_argument("--list", action="store_true", help="list the exercises")
    p.set_defaults(handler=handle)


def handle(args) -> int:
    from ..teaching import check_file, exercise_names, get_exercise

    if args.list or not (args.exercise and args.file):
        for name in exercise_names():
            ex = get_exercise(name)
            print(f"{name:22s} {ex.label:18s} {ex.summary}  [stub: {ex.stub_path.name}]")
        return 0 if args.list else 2
    result = check_file(args.exercise, args.file, seed=args.seed)
    print(result.report())
    return 0 if result.passed else 1
