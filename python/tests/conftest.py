"""Shared fixtures: the CLI binary the Python API is compared with, and which envs exist."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

import coadapt

ROOT = Path(__file__).resolve().parents[2]


def cli_binary() -> Path:
    """The `coadapt` binary: $COADAPT_BIN, else the newest of target/{release,debug}/coadapt
    (`cargo test --workspace`, run before pytest by the test command, builds the debug one)."""
    if "COADAPT_BIN" in os.environ:
        return Path(os.environ["COADAPT_BIN"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    found = [p for p in (target / "release" / "coadapt", target / "debug" / "coadapt") if p.exists()]
    if not found:
        pytest.fail(f"no coadapt binary under {target}: run `cargo build -p coadapt-cli` or set COADAPT_BIN")
    return max(found, key=lambda p: p.stat().st_mtime)


@pytest.fixture(scope="session")
def cli():
    """Runs the CLI with the given arguments; returns the completed process (text output)."""
    binary = cli_binary()

    def call(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
        return subprocess.run([str(binary), *args], capture_output=True, text=True, cwd=cwd)

    return call


def env_ids() -> list:
    """Every registered id. (Bug: an id whose env kind failed to build was skipped, a relic of
    a build without the Gymnasium-range cheetah, so a broken env passed as skipped.)"""
    return list(coadapt.ENV_IDS)
