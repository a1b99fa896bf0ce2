"""`gcs sitl`: run mock autopilots until Ctrl-C or SIGTERM."""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from typing import NoReturn

from sitl_mock.fleet import DEFAULT_HOME, Fleet
from sitl_mock.link import Faults

PROG = "gcs sitl"


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit with status 2."""

    def error(self, message: str) -> NoReturn:
        """Print a one-line error and exit with status 2."""
        print(f"{PROG}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _probability(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text} is not a probability in [0, 1]")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is negative")
    return value


def _positive(text: str) -> float:
    value = float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text} is not positive")
    return value


def _key(text: str) -> bytes:
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise argparse.ArgumentTypeError("the signing key must be hexadecimal") from None
    if len(key) != 32:
        raise argparse.ArgumentTypeError(
            f"the signing key must be 32 bytes (64 hex digits), got {len(key)}")
    return key


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError("--home takes LAT,LON,ALT_AMSL") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"{text} is not a position on Earth")
    return lat, lon, alt


def build_parser() -> argparse.ArgumentParser:
    """The `gcs sitl` argument parser."""
    p = _Parser(prog=PROG, description="Mock MAVLink autopilots (vehicle k is sysid k).")
    p.add_argument("--vehicles", type=int, default=1, help="number of vehicles (1-255)")
    p.add_argument("--base-port", type=int, default=5760,
                   help="vehicle k listens on base + k - 1 (0: free ports)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind")
    p.add_argument("--udp", action="store_true", help="listen on UDP instead of TCP")
    p.add_argument("--shared-port", action="store_true",
                   help="all vehicles on the base port, told apart by sysid")
    p.add_argument("--flavour", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument("--time-scale", type=_positive, default=1.0,
                   help="simulated seconds per wall second")
    p.add_argument("--home", type=_home, default=DEFAULT_HOME, metavar="LAT,LON,ALT",
                   help="start position of every vehicle")
    p.add_argument("--loss", type=_probability, default=0.0)
    p.add_argument("--delay-ms", type=_non_negative, default=0.0)
    p.add_argument("--duplicate", type=_probability, default=0.0)
    p.add_argument("--reorder", type=_probability, default=0.0)
    p.add_argument("--seed", type=int, default=0, help="seed of the link faults")
    p.add_argument("--boot-delay-s", type=_non_negative, default=0.0,
                   help="seconds after start during which mission storage is not ready")
    p.add_argument("--silent-after-items", type=int, default=None, metavar="N",
                   help="a vehicle stops answering after receiving N mission items")
    p.add_argument("--signing-key", type=_key, default=None, metavar="HEX",
                   help="MAVLink 2 signing key (32 bytes as hex); unsigned input is refused")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run `gcs sitl` with these arguments; return the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if not 1 <= args.vehicles <= 255:
        return _fail(f"--vehicles must be 1..255, got {args.vehicles}")
    if args.silent_after_items is not None and args.silent_after_items < 0:
        return _fail("--silent-after-items must be >= 0")
    last_port = args.base_port + (0 if args.shared_port else args.vehicles - 1)
    if not 0 <= args.base_port <= 65535 or (args.base_port and last_port > 65535):
        return _fail(f"ports {args.base_port}..{last_port} are not valid")
    faults = Faults(loss=args.loss, delay_ms=args.delay_ms, duplicate=args.duplicate,
                    reorder=args.reorder, seed=args.seed,
                    silent_after_items=args.silent_after_items)
    fleet = Fleet(args.vehicles, args.base_port, transport="udp" if args.udp else "tcp",
                  flavour=args.flavour, time_scale=args.time_scale, faults=faults,
                  host=args.host, boot_delay_s=args.boot_delay_s, home=args.home,
                  signing_key=args.signing_key, shared_port=args.shared_port)
    try:
        return asyncio.run(_serve(fleet))
    except KeyboardInterrupt:
        return 0


async def _serve(fleet: Fleet) -> int:
    try:
        await fleet.start()
    except OSError as exc:
        return _fail(f"cannot listen on {fleet.host} port {fleet.base_port}: {exc.strerror}")
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        for sysid, url in enumerate(fleet.urls, start=1):
            print(f"vehicle sysid={sysid} {fleet.flavour.value} {url}", flush=True)
        await stop.wait()
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        await fleet.stop()
    return 0


def _fail(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
