"""`gcs upload`: put a plan's missions, fences and rally points on vehicles and verify them."""

from __future__ import annotations

import argparse
import asyncio
import json
from pathlib import Path
from typing import TextIO

from mavlink_bridge.link import LinkError, parse_url
from mavlink_bridge.upload import VehicleTarget, VehicleUploadReport, upload_plan
from planner.plan import Plan, PlanFormatError


class UsageError(ValueError):
    """A command line that cannot be carried out; printed as one line, exit status 2."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the options of `gcs upload` on `parser`."""
    parser.add_argument("--plan", required=True, type=Path, help="plan.json written by gcs plan")
    parser.add_argument("--connect", action="append", required=True, metavar="[ID=]URL[#SYSID]",
                        help="one per vehicle in plan order, or ID=URL; URL#SYSID picks a "
                             "sysid on a shared URL (e.g. tcp:127.0.0.1:5760, udpin:0.0.0.0:"
                             "14550, serial:/dev/ttyUSB0:57600)")
    parser.add_argument("--sysid", action="append", type=int, default=None,
                        help="sysid of each --connect in order (default: 1, or 1, 2, ... "
                             "for vehicles sharing one URL)")
    parser.add_argument("--signing-key", default=None, metavar="HEX",
                        help="MAVLink 2 signing key, 64 hex digits")
    parser.add_argument("--timeout-s", type=float, default=1.0,
                        help="wait before resending during an upload (default 1.0)")
    parser.add_argument("--retries", type=int, default=10,
                        help="resends per step without progress (default 10)")
    parser.add_argument("--discover-timeout-s", type=float, default=5.0,
                        help="how long to wait for each vehicle's HEARTBEAT (default 5)")
    parser.add_argument("--altitude-frame", choices=("relative", "amsl"), default="relative")


def parse_targets(connects: list[str], sysids: list[int] | None,
                  vehicle_ids: list[str], signing_key: bytes | None) -> list[VehicleTarget]:
    """Map --connect / --sysid values onto the plan's vehicles; UsageError if they do not fit."""
    if sysids is not None and len(sysids) != len(connects):
        raise UsageError(f"{len(sysids)} --sysid for {len(connects)} --connect")
    named: dict[str, tuple[str, int | None]] = {}
    unnamed: list[tuple[str, int | None]] = []
    for k, entry in enumerate(connects):
        vid, eq, rest = entry.partition("=")
        url_text = rest if eq else entry
        url_text, hash_, sys_text = url_text.partition("#")
        sysid: int | None = None
        if hash_:
            try:
                sysid = int(sys_text)
            except ValueError:
                raise UsageError(f"--connect {entry!r}: sysid {sys_text!r} is not a number") \
                    from None
        if sysids is not None:
            sysid = sysids[k]
        if sysid is not None and not 1 <= sysid <= 255:
            raise UsageError(f"--connect {entry!r}: sysid {sysid} outside 1..255")
        try:
            url = str(parse_url(url_text))
        except LinkError as exc:
            raise UsageError(f"--connect {entry!r}: {exc}") from None
        if eq:
            if vid not in vehicle_ids:
                raise UsageError(f"--connect {entry!r}: no vehicle {vid!r} in the plan "
                                 f"(it has {', '.join(vehicle_ids)})")
            if vid in named:
                raise UsageError(f"vehicle {vid!r} given two --connect")
            named[vid] = (url, sysid)
        else:
            unnamed.append((url, sysid))
    free = [v for v in vehicle_ids if v not in named]
    if len(unnamed) > len(free):
        raise UsageError(f"{len(unnamed)} unnamed --connect but only {len(free)} vehicles "
                         "left in the plan")
    pairs = dict(zip(free, unnamed, strict=False))
    pairs.update(named)
    uses: dict[str, int] = {}
    targets = []
    for vid in vehicle_ids:
        if vid not in pairs:
            continue
        url, sysid = pairs[vid]
        uses[url] = uses.get(url, 0) + 1
        # Vehicles sharing a URL without an explicit sysid are 1, 2, ... as gcs sitl serves.
        targets.append(VehicleTarget(vid, url, sysid if sysid is not None else uses[url],
                                     signing_key))
    seen: set[tuple[str, int]] = set()
    for t in targets:
        if (t.url, t.sysid) in seen:
            raise UsageError(f"two vehicles on {t.url} with sysid {t.sysid}")
        seen.add((t.url, t.sysid))
    return targets


def _signing_key(text: str | None) -> bytes | None:
    if text is None:
        return None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise UsageError("--signing-key must be hex digits") from None
    if len(key) != 32:
        raise UsageError(f"--signing-key must be 64 hex digits (32 bytes), got {len(key)} bytes")
    return key


def load_plan(path: Path) -> Plan:
    """Read plan.json; UsageError naming the file and the problem."""
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path} is not JSON: {exc}") from None
    try:
        return Plan.from_json(doc)
    except (PlanFormatError, ValueError) as exc:
        raise UsageError(f"{path}: {exc}") from None


def format_report(reports: list[VehicleUploadReport]) -> str:
    """The per-vehicle table printed by `gcs upload`."""
    head = (f"{'vehicle':<10} {'url':<28} {'sysid':>5} {'items':>12} {'retries':>7} "
            f"{'time':>7}  result")
    lines = [head, "-" * len(head)]
    for r in reports:
        items = f"{r.mission_items}/{r.fence_items}/{r.rally_items}"
        result = "OK" if r.ok else f"FAILED: {r.error}"
        lines.append(f"{r.vehicle_id:<10} {r.url:<28} {r.sysid:>5} {items:>12} {r.retries:>7} "
                     f"{r.elapsed_s:>6.2f}s  {result}")
    ok = sum(r.ok for r in reports)
    lines.append(f"{ok} of {len(reports)} vehicles verified (items = mission/fence/rally)")
    return "\n".join(lines)


def run(args: argparse.Namespace, stdout: TextIO, stderr: TextIO) -> int:
    """Carry out `gcs upload`; 0 if every vehicle verified, 1 if any failed, 2 on bad input."""
    try:
        if args.timeout_s <= 0 or args.discover_timeout_s <= 0 or args.retries < 0:
            raise UsageError("--timeout-s and --discover-timeout-s must be > 0, --retries >= 0")
        plan = load_plan(args.plan)
        key = _signing_key(args.signing_key)
        targets = parse_targets(list(args.connect), args.sysid, [v.id for v in plan.vehicles],
                                key)
    except UsageError as exc:
        print(f"gcs upload: error: {exc}", file=stderr)
        return 2
    skipped = [v.id for v in plan.vehicles if v.id not in {t.vehicle_id for t in targets}]
    if skipped:
        print(f"gcs upload: not connected, skipped: {', '.join(skipped)}", file=stderr)
    reports = asyncio.run(upload_plan(plan, targets, retries=args.retries,
                                      timeout_s=args.timeout_s,
                                      discover_timeout_s=args.discover_timeout_s,
                                      altitude_frame=args.altitude_frame))
    print(format_report(reports), file=stdout)
    return 0 if all(r.ok for r in reports) else 1
