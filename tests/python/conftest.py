"""Shared fixtures for the host-side Python tests.

Build first: cargo build --release && target/release/myofem fmu
"""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FMU_PATH = ROOT / "target" / "fmu" / "MyoFEM.fmu"
MYOFEM_BIN = ROOT / "target" / "release" / "myofem"
EXAMPLES = ROOT / "examples"
PYTHON = Path(sys.executable)


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def fmu_path() -> Path:
    """target/fmu/MyoFEM.fmu; fails clearly when it has not been built."""
    if not FMU_PATH.is_file():
        pytest.fail(f"{FMU_PATH} missing: run `cargo build --release && target/release/myofem fmu`")
    return FMU_PATH


@pytest.fixture(scope="session")
def myofem_bin() -> Path:
    """target/release/myofem; fails clearly when it has not been built."""
    if not MYOFEM_BIN.is_file():
        pytest.fail(f"{MYOFEM_BIN} missing: run `cargo build --release`")
    return MYOFEM_BIN


_exit_status = 0


def pytest_sessionfinish(session, exitstatus):
    global _exit_status
    _exit_status = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """After the summary: if a test loaded a PythonFMU helper FMU into this process, end it
    without the libraries' exit handlers (PythonFMU 0.7.0 frees its state twice at exit;
    see examples/gait/cosim.py). The session's exit status is kept."""
    cosim = sys.modules.get("cosim")
    if cosim is not None and getattr(cosim, "pythonfmu_loaded", False):
        cosim.exit_skipping_library_teardown(_exit_status)
