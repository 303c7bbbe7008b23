"""Shared fixtures: the HDR corpus, the CLI binary, small synthetic images."""

from __future__ import annotations

import os
from pathlib import Path
from typing import NoReturn

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[3]


def _need(what: str) -> NoReturn:
    """Skips a test whose input is missing, or fails it under CI (env CI set)."""
    if os.environ.get("CI"):
        pytest.fail(f"{what} is missing, and CI is set: the test must not be skipped")
    pytest.skip(f"{what} is missing")


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Appends `test<TAB>reason` of each skipped test to $HDRTM_SKIP_LOG, when set
    (scripts/test.sh counts them per reason at the end, with the Rust tests' skips)."""
    log = os.environ.get("HDRTM_SKIP_LOG")
    if not (log and report.skipped):
        return
    longrepr = report.longrepr
    reason = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
    reason = reason.removeprefix("Skipped: ")
    with open(log, "a", encoding="utf-8") as f:
        f.write(f"python::{report.nodeid}\t{reason}\n")


@pytest.fixture(scope="session")
def corpus() -> Path:
    """The shared HDR corpus: $HDRTM_CORPUS, else ../shared/hdr beside the repository."""
    env = os.environ.get("HDRTM_CORPUS")
    root = Path(env) if env else REPO.parent / "shared" / "hdr"
    if not (root / "MANIFEST.tsv").is_file():
        if os.environ.get("CI"):
            pytest.fail(f"HDR corpus not found at {root}, and CI is set: the test must not skip")
        # The same reason as the Rust tests give, so that the summary counts them together.
        pytest.skip(f"HDR corpus not found at {env if env else '../shared/hdr'}")
    return root


@pytest.fixture(scope="session")
def hdrtm_bin() -> Path:
    """The CLI binary: $HDRTM_BIN, else target/debug/hdrtm or target/release/hdrtm."""
    env = os.environ.get("HDRTM_BIN")
    candidates = (
        [Path(env)]
        if env
        else [REPO / "target" / "debug" / "hdrtm", REPO / "target" / "release" / "hdrtm"]
    )
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    tried = ", ".join(map(str, candidates))
    _need(f"the hdrtm binary ({tried}; build it with cargo build -p hdrtm-cli)")


@pytest.fixture(scope="session")
def scene() -> np.ndarray:
    """A synthetic (37, 53, 3) float32 scene over about five decades of luminance."""
    rng = np.random.default_rng(7)
    y, x = np.mgrid[0:37, 0:53].astype(np.float32)
    base = np.exp((x / 52.0) * 11.0 - 5.0).astype(np.float32)[..., None]
    tint = rng.uniform(0.2, 1.0, size=(37, 53, 3)).astype(np.float32)
    return np.ascontiguousarray(base * tint * (1.0 + 0.1 * np.sin(y))[..., None])


@pytest.fixture(scope="session")
def ffmpeg() -> str:
    """ffmpeg (with ffprobe) on PATH: skips without it, fails under CI."""
    import shutil

    path = shutil.which("ffmpeg")
    if path is None or shutil.which("ffprobe") is None:
        _need("ffmpeg")
    return path
