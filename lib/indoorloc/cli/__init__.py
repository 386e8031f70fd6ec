"""The ``indoorloc`` command line.

Each module in this package that defines ``add_command(subparsers)`` contributes one
subcommand; :mod:`indoorloc.cli.main` discovers them, so a new command needs no edit
elsewhere. A command's handler returns the process exit code.
"""
