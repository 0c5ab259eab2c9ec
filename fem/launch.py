"""Starting ``python -m fem ...`` in a process of its own, under ``mpirun -n N`` when N > 1.

The one place for the command line and the environment mpirun needs here (as root it refuses
to start without the two OMPI_ALLOW variables; more ranks than cores needs oversubscribe):
the study runner, the benchmark and the tests all launch runs through it.  Imports no FEM code.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1"}


def fem_command(*args: str, ranks: int = 1, module: str = "fem") -> list[str]:
    cmd = [sys.executable, "-m", module, *args]
    return [shutil.which("mpirun") or "mpirun", "-n", str(ranks), *cmd] if ranks > 1 else cmd


# What a running MPI process's launcher put in its environment (an in-process MPI_Init, e.g. a
# test or a notebook that imported dolfinx, is a singleton job with these set).  An mpirun started
# from that environment takes itself for part of that job and exits 1 without a word (measured:
# the pytest workers), so they are not handed on; a user's own OMPI_MCA_* settings are.
_LAUNCHER_KEYS = ("PMIX_", "OMPI_COMM_WORLD_", "OMPI_APP_CTX_", "OMPI_MCA_orte_", "OMPI_MCA_ess", "OMPI_MCA_pmix",
                  "OMPI_UNIVERSE_SIZE", "OMPI_FILE_LOCATION", "OMPI_MCA_initial_wdir", "OMPI_FIRST_RANKS",
                  "OMPI_NUM_APP_CTX", "OMPI_ARGV", "OMPI_COMMAND")


def fem_env() -> dict[str, str]:
    """This environment without an MPI launcher's variables, the mpirun variables, and this
    checkout on PYTHONPATH."""
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    own = {k: v for k, v in os.environ.items() if not k.startswith(_LAUNCHER_KEYS)}
    return {**own, **MPI_ENV, "PYTHONPATH": path}


def run_fem(*args: str, ranks: int = 1, cwd: Path | None = None, timeout: float | None = None,
            module: str = "fem", env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``python -m MODULE ARGS`` (``fem`` by default) on ``ranks`` ranks, its output captured;
    ``env`` adds variables (mpirun hands a local launch's environment to its ranks)."""
    return subprocess.run(fem_command(*args, ranks=ranks, module=module), cwd=cwd, capture_output=True, text=True,
                          env={**fem_env(), **(env or {})}, timeout=timeout)


# mpirun's account of a rank that a signal ended (OpenMPI 4.1): "mpirun noticed that process rank
# 0 with PID 0 on node vm exited on signal 9 (Killed)."
_SIGNALLED = re.compile(r"process rank (\d+) with PID \d+ on node \S+ exited on signal (\d+) \((\w+)\)")


def failure_line(stderr: str) -> str:
    """The one line that says why a launched run failed: its own ``error:`` line; else, for a rank
    a signal ended (no Python error to print), which rank and signal; else its last line that is
    not one of mpirun's separators."""
    lines = [ln.strip() for ln in stderr.strip().splitlines()]
    own = next((ln for ln in lines if ln.startswith("error:")), None)
    if own is not None:
        return own
    for ln in lines:
        if m := _SIGNALLED.search(ln):
            rank, num, name = m.groups()
            oom = " (SIGKILL: the kernel's out-of-memory killer sends it when the ranks exhaust memory)" \
                if num == "9" else ""
            return f"error: rank {rank} was killed by signal {num} ({name}){oom}"
    return next((ln for ln in reversed(lines) if ln and set(ln) != {"-"}), "?")
