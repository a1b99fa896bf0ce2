"""Fixtures shared by the mock autopilot's socket tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from sitl_raw_gcs import RawGcs


@pytest.fixture
def gcs_for() -> Iterator:
    """Open raw GCS clients and close every one of them, even when the test fails."""
    opened: list[RawGcs] = []

    def make(url: str, **kw: object) -> RawGcs:
        g = RawGcs(url, **kw)
        opened.append(g)
        return g

    try:
        yield make
    finally:
        for g in opened:
            g.close()
