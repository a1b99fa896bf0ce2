"""`gcs sitl` arguments, errors and a real run stopped by SIGTERM."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from sitl_raw_gcs import RawGcs

from sitl_mock.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("argv,fragment", [
    (["--vehicles", "0"], "--vehicles must be 1..255"),
    (["--loss", "1.5"], "not a probability"),
    (["--delay-ms", "-3"], "is negative"),
    (["--time-scale", "0"], "not positive"),
    (["--signing-key", "zz"], "hexadecimal"),
    (["--signing-key", "00" * 31], "32 bytes"),
    (["--flavour", "inav"], "invalid choice"),
    (["--base-port", "65534", "--vehicles", "4"], "not valid"),
    (["--home", "95,0,0"], "not a position"),
    (["--bogus"], "unrecognized arguments"),
])
def test_bad_arguments_exit_2_with_one_line(argv: list[str], fragment: str, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gcs sitl: error: ")
    assert fragment in err


def test_port_in_use_exits_2(capsys) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["--base-port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"port {port}" in err


def test_parser_reads_every_option() -> None:
    args = build_parser().parse_args(
        ["--vehicles", "4", "--base-port", "5760", "--udp", "--flavour", "px4",
         "--time-scale", "50", "--loss", "0.1", "--delay-ms", "20", "--duplicate", "0.05",
         "--reorder", "0.05", "--boot-delay-s", "3", "--silent-after-items", "7",
         "--signing-key", "ab" * 32])
    assert (args.vehicles, args.base_port, args.udp, args.flavour, args.time_scale) == (
        4, 5760, True, "px4", 50.0)
    assert (args.loss, args.delay_ms, args.duplicate, args.reorder) == (0.1, 20.0, 0.05, 0.05)
    assert (args.boot_delay_s, args.silent_after_items, args.signing_key) == (
        3.0, 7, bytes([0xAB]) * 32)


def _read_lines(proc: subprocess.Popen, n: int, timeout_s: float) -> list[str]:
    """Up to n lines of the process's output, waiting at most timeout_s."""
    lines: list[str] = []

    def reader() -> None:
        assert proc.stdout is not None
        for _ in range(n):
            line = proc.stdout.readline()
            if not line:
                return
            lines.append(line.strip())

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    t.join(timeout_s)
    return lines


def test_runs_prints_one_line_per_vehicle_and_stops_on_sigterm() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from sitl_mock.cli import main; "
         "sys.exit(main(sys.argv[1:]))", "--vehicles", "2", "--base-port", "0",
         "--time-scale", "10"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = None
    try:
        lines = _read_lines(proc, 2, timeout_s=10.0)
        assert len(lines) == 2, lines
        assert lines[0].startswith("vehicle sysid=1 ardupilot tcp:127.0.0.1:")
        assert lines[1].startswith("vehicle sysid=2 ardupilot tcp:127.0.0.1:")
        url = lines[1].split()[-1]
        client = RawGcs(url)
        assert client.expect("HEARTBEAT", timeout_s=3.0).get_srcSystem() == 2
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5.0) == 0
    finally:
        if client is not None:
            client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5.0)
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
