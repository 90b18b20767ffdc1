"""`main`, the `pfs-drake` entry point: parse, run the command, and turn every
failure into one line on stderr and an exit code (0, 1, 2 or 130)."""

from __future__ import annotations

import sys
import traceback

from pfs_drake.app.cli.parser import build_parser
from pfs_drake.outputs import BadOutput, check_output_dir


def _one_line(text: str) -> str:
    """`text` on one line (multi-line messages joined with "; ")."""
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


def main(argv=None) -> int:
    """Entry point of the `pfs-drake` console script; returns the exit code.

    Every failure ends here as one line on stderr: bad input (a
    `ScenarioError` naming the field, or an unusable `--out`) is exit 2 and
    is detected before any work; anything else is an internal error, exit 1,
    with the traceback printed only under `--debug`. Nothing is written to
    `--out` unless the command succeeds (`OutputDir`).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    # `--debug` anywhere on the line (argparse would accept it only before
    # the subcommand).
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    args = build_parser().parse_args(argv)
    prefix = f"pfs-drake {args.command}"
    from pfs_drake.config import ScenarioErrors
    from pfs_drake.scenario import ScenarioError

    try:
        if getattr(args, "out", None) is not None:
            check_output_dir(args.out)
        return args.func(args)
    except ScenarioErrors as e:
        # Several errors of one file: the count, then one line each, so that
        # the file is fixed in one pass.
        first, *rest = str(e).splitlines()
        print(f"{prefix}: error: {first}", file=sys.stderr)
        for line in rest:
            print(f"  {_one_line(line)}", file=sys.stderr)
        return 2
    except (ScenarioError, BadOutput) as e:
        print(f"{prefix}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # every other failure is internal
        if debug:
            traceback.print_exc()
        hint = "" if debug else " (rerun with --debug for the traceback)"
        print(
            f"{prefix}: internal error: {type(e).__name__}: {_one_line(e)}{hint}",
            file=sys.stderr,
        )
        return 1


def console_main() -> None:
    """Console-script wrapper: exit with `main`'s code."""
    sys.exit(main())
