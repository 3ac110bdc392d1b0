"""Shared paths and settings of the imstwin Python tests."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FLAT = ROOT / "scenarios" / "flat-ground.toml"
CLI = ROOT / "target" / "release" / "imstwin"
# Short runs keep the suite fast; the scenario's snapshots lie past 2 s.
SHORT = {"duration": 2.0, "snapshots.times": []}


@pytest.fixture
def flat():
    return FLAT


@pytest.fixture
def short():
    return dict(SHORT)


@pytest.fixture
def cli():
    if not CLI.exists():
        pytest.fail(f"{CLI} is missing: build it first with `cargo build --release`")
    return CLI


def without_wall_clock(m):
    """The metrics without the fields that depend on the machine's speed."""
    m = dict(m)
    m.pop("wall_s")
    m.pop("realtime_factor")
    return m
