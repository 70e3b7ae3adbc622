"""The `railsim` command line. Each subcommand lives in its own module under
`railsim_node.commands` and registers itself through `register(subparsers)`."""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from .commands import CommandError
from .commands.numbers import OneLineParser
from .sim.accuracy import AccuracyWarning
from .sim.params import ParameterError
from .viz.allocator import configure_rerun_allocator

COMMANDS = [
    "railsim_node.commands.simulate",
    "railsim_node.commands.replay",
    "railsim_node.commands.recover",
    "railsim_node.commands.view",
    "railsim_node.commands.snapshot",
    "railsim_node.commands.report",
]


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="railsim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def _warnings_as_lines(command: str) -> None:
    """railsim's own warnings (AccuracyWarning) as one line on stderr, like its errors; others as usual."""
    show = warnings.showwarning

    def one_line(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, AccuracyWarning):
            print(f"railsim {command}: warning: {message}", file=sys.stderr)
        else:
            show(message, category, filename, lineno, file, line)

    warnings.showwarning = one_line


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # a usage error (one line, see OneLineParser) or --help: its code
        return int(exc.code or 0)
    _warnings_as_lines(args.command)
    try:
        return int(args.func(args) or 0)
    except (ParameterError, CommandError) as exc:
        print(f"railsim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output path that cannot be written, a file that vanished, ...
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"railsim {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def console_main() -> None:
    """The `railsim` console script. A run whose .rrd writer failed (a full disk) ends at once:
    rerun's handler at the interpreter's exit would wait on that writer forever (viz/rrd_file.py)."""
    configure_rerun_allocator()
    code = main()
    rrd_file = sys.modules.get("railsim_node.viz.rrd_file")  # loaded only by commands that write an .rrd
    if rrd_file is not None:
        rrd_file.exit_now_if_stuck(code)
    sys.exit(code)


if __name__ == "__main__":
    console_main()
