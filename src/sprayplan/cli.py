"""The ``sprayplan`` command line: one subcommand per job, one line per error.

Exit codes: 0 success, 1 a failure while planning or flying, 2 bad input (mission file or
arguments), 130 interrupted. ``--debug`` shows the traceback of a failure.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sprayplan.commands import register_all
from sprayplan.errors import MissionError, SprayplanError
from sprayplan.version import __version__

EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The parser with every subcommand registered, the one ``argv`` asks for whole."""
    parser = argparse.ArgumentParser(
        prog="sprayplan",
        description="Plan, upload and fly pesticide-spraying missions for multicopters.",
    )
    parser.add_argument("--version", action="version", version=f"sprayplan {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show tracebacks of failures (for bug reports)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    register_all(sub, list(argv))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; return its exit code (also used by ``python -m sprayplan``)."""
    words = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(words).parse_args(words)
    try:
        code: int = args.run(args)
    except MissionError as exc:
        if args.debug:
            raise
        for problem in exc.problems:
            if problem.severity == "error":
                print(problem.format(), file=sys.stderr)
        return EXIT_BAD_INPUT
    except SprayplanError as exc:
        if args.debug:
            raise
        print(f"sprayplan: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print("sprayplan: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
