"""Shared fixtures: the repository, the `servo` binary and `rerun` of CI.

`SERVO25D_SERVO` names the `servo` binary and `SERVO25D_RERUN` the official
`rerun` CLI; tests that need one skip without it, unless
`SERVO25D_REQUIRE_TOOLS=1` (as `.ci/run` sets) makes its absence a failure.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def _tool(variable: str, fallback: "str | None") -> "str | None":
    path = os.environ.get(variable) or fallback
    if path and (Path(path).is_file() or shutil.which(path)):
        return path
    if os.environ.get("SERVO25D_REQUIRE_TOOLS") == "1":
        pytest.fail(f"{variable} is required (SERVO25D_REQUIRE_TOOLS=1) and not found")
    return None


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def servo_cli() -> str:
    target = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))
    path = _tool("SERVO25D_SERVO", str(Path(target) / "release" / "servo"))
    if path is None:
        pytest.skip("no servo binary (SERVO25D_SERVO)")
    return path


@pytest.fixture(scope="session")
def rerun_cli() -> str:
    path = _tool("SERVO25D_RERUN", shutil.which("rerun"))
    if path is None:
        pytest.skip("no rerun CLI (SERVO25D_RERUN)")
    return path
