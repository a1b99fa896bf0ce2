"""The `gcs` command line: one entry point, a subcommand per job."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from planner.area import AreaError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from gcs import plan_cmd

    parser = argparse.ArgumentParser(prog="gcs", description="MAVLink ground-control planning")
    sub = parser.add_subparsers(dest="command", required=True)
    plan = sub.add_parser("plan", help="plan full-coverage missions and verify them")
    plan_cmd.add_arguments(plan)
    sub.add_parser("sitl", help="run mock autopilots (see gcs sitl --help)", add_help=False)
    from gcs import serve_cmd

    serve = sub.add_parser("serve", help="run the REST service")
    from gcs import upload_cmd

    upload = sub.add_parser("upload", help="upload a plan's missions and verify them")
    upload_cmd.add_arguments(upload)
    serve_cmd.add_arguments(serve)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `gcs` command; returns the process exit status."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] == "sitl":
        from sitl_mock.cli import main as sitl_main

        return sitl_main(args_list[1:])
    parser = build_parser()
    args = parser.parse_args(args_list)
    try:
        if args.command == "plan":
            from gcs import plan_cmd

            return plan_cmd.run(args, sys.stdout, sys.stderr)
        if args.command == "upload":
            from gcs import upload_cmd

            return upload_cmd.run(args, sys.stdout, sys.stderr)
        if args.command == "serve":
            from gcs import serve_cmd

            return serve_cmd.run(args, sys.stdout, sys.stderr)
    except AreaError as exc:
        print(f"gcs {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gcs {args.command}: interrupted", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
