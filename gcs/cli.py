"""The `gcs` command line: one entry point, a subcommand per job."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from planner.area import AreaError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from gcs import demo_cmd, plan_cmd, serve_cmd, upload_cmd

    parser = argparse.ArgumentParser(prog="gcs", description="MAVLink ground-control planning")
    sub = parser.add_subparsers(dest="command", required=True)
    plan_cmd.add_arguments(sub.add_parser("plan", help="plan full-coverage missions and verify"))
    sub.add_parser("sitl", help="run mock autopilots (see gcs sitl --help)", add_help=False)
    upload_cmd.add_arguments(sub.add_parser("upload", help="upload a plan and verify it"))
    serve_cmd.add_arguments(sub.add_parser("serve", help="run the REST service"))
    demo_cmd.add_arguments(sub.add_parser(
        "demo", help="service + mock fleet: plan, upload and fly paper-20x20"))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the `gcs` command; returns the process exit status."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] == "sitl":
        from sitl_mock.cli import main as sitl_main

        return sitl_main(args_list[1:])
    parser = build_parser()
    args = parser.parse_args(args_list)
    from gcs import demo_cmd, plan_cmd, serve_cmd, upload_cmd

    commands = {"plan": plan_cmd.run, "upload": upload_cmd.run, "serve": serve_cmd.run,
                "demo": demo_cmd.run}
    try:
        return commands[args.command](args, sys.stdout, sys.stderr)
    except AreaError as exc:
        print(f"gcs {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gcs {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
