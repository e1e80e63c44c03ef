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


def env_exists(name: str) -> bool:
    try:
        coadapt.design_space(name)
        return True
    except ValueError:
        return False


def env_ids() -> list:
    """Every registered id; the Gymnasium-range cheetah is skipped until this build has it."""
    ids = []
    for env_id, name in coadapt.ENV_IDS.items():
        marks = [] if env_exists(name) else [pytest.mark.skip(reason=f"this build has no env kind {name!r} yet (the lead's joint-range change adds it)")]
        ids.append(pytest.param(env_id, id=env_id, marks=marks))
    return ids
