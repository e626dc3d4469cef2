"""`drive`: the command-line front end. Each command group lives in drive_core/commands/ and
registers its sub-commands; errors reach the user as one line on stderr with exit status 2."""

from __future__ import annotations

import argparse
import os
import sys

from drive_core.commands import COMMAND_MODULES
from drive_core.errors import DriveError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drive", description="DRiVE Studio: rig and render 3D Gaussian characters.")
    sub = parser.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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


if __name__ == "__main__":
    sys.exit(main())
