import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
logging.getLogger().addFilter(lambda record: record.levelno >= logging.WARNING)


def cli(*args: str, cwd: Path | None = None, ranks: int = 1, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``python -m fem ...`` (optionally under mpirun) as a user would."""
    cmd = [sys.executable, "-m", "fem", *args]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMPI_ALLOW_RUN_AS_ROOT": "1",
           "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1", "OMPI_MCA_rmaps_base_oversubscribe": "1"}
    return subprocess.run(cmd, cwd=cwd or ROOT, capture_output=True, text=True, env=env, timeout=timeout)


@pytest.fixture
def root() -> Path:
    return ROOT
