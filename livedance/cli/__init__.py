"""The `livedance` command line: parses arguments and calls into the package. Commands are
registered by group, each next to its handlers: motion (convert, info, export-motion),
listen (devices, midi, features, beats), model (pairs, train, export, eval), show (run,
demo, replay, render, snapshot, config) and bench.

Exit codes: 0 ok, 1 failure while running, 2 bad command line, 3 bad input file or data,
4 bad config.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from livedance import __version__
from livedance.cli import bench, listen, model, motion, show
from livedance.errors import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, LivedanceError

GROUPS = (motion, listen, model, show, bench)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="livedance",
        description="Real-time music-to-dance engine: listens to music, dances a 3D "
        "skeleton to it, streams poses over OSC.",
        epilog="Exit codes: 0 ok, 1 failure, 2 bad command line, 3 bad input, 4 bad config.",
    )
    parser.add_argument("--version", action="version", version=f"livedance {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return EXIT_OK
    try:
        return func(args)
    except LivedanceError as exc:
        print(f"livedance {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:  # a file that cannot be read or written: name it, no traceback
        if isinstance(exc, BrokenPipeError):
            return EXIT_FAILURE
        if exc.filename is None:
            raise
        print(
            f"livedance {args.command}: error: {exc.filename}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return EXIT_FAILURE
