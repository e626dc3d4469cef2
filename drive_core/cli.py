"""`drive`: the command-line front end. Each command group lives in drive_core/commands/ and
registers its sub-commands; errors reach the user as one line on stderr with exit status 2.
Warnings are one line each too: the product's own (a BVH with extra rows, a mesh placed as
trimesh places it) as "drive: warning: ...", those of the libraries underneath (numpy overflow,
deprecations) only with --verbose."""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from drive_core.commands import COMMAND_MODULES
from drive_core.atomic import exit_on_sigterm
from drive_core.errors import DriveError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drive", description="DRiVE Studio: rig and render 3D Gaussian characters.")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="also show the warnings of the libraries underneath (numpy, torch)")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    exit_on_sigterm()  # a killed command removes its temporary files as Ctrl-C does
    warnings.showwarning = _one_line_warnings(args.verbose)
    if getattr(args, "size", None) is not None and min(args.size) < 1:
        print("drive: error: --size must be positive", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except DriveError as exc:
        print(f"drive: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print("drive: error: out of memory: the input asks for more memory than this machine has", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("drive: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `drive info FILE | head`: the reader left; stop quietly, as SIGPIPE would
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


def _one_line_warnings(verbose: bool):
    """A `warnings.showwarning` printing each warning as one line on stderr: the product's own
    (raised from drive_core, naming their file) always, others only when `verbose`."""
    package = os.path.dirname(os.path.abspath(__file__)) + os.sep

    def show(message, category, filename, lineno, file=None, line=None):
        if verbose or os.path.abspath(filename).startswith(package):
            text = " ".join(str(message).split())
            print(f"drive: warning: {text}" if not verbose else f"drive: warning: {text} ({category.__name__}, "
                  f"{os.path.basename(filename)}:{lineno})", file=sys.stderr)

    return show


if __name__ == "__main__":
    sys.exit(main())
