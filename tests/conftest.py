import logging
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
logging.getLogger().addFilter(lambda record: record.levelno >= logging.WARNING)


def pytest_configure(config: pytest.Config) -> None:
    """The suite runs on two workers (make test): tests solving in this process compile the
    same forms as the other worker's, so they wait for its JIT as the command line does."""
    from fem.cli import patient_jit

    patient_jit()


def cli(*args: str, cwd: Path | None = None, ranks: int = 1, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``python -m fem ...`` (optionally under mpirun) as a user would."""
    from fem.launch import run_fem

    return run_fem(*args, ranks=ranks, cwd=cwd or ROOT, timeout=timeout)


@pytest.fixture
def root() -> Path:
    return ROOT
