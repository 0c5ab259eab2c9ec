"""MUMPS's own estimate of its memory, from its analysis phase, for ``[solver] linear = "auto"``.

The analysis (MUMPS JOB = 1: ordering and symbolic factorization) sees the tangent's sparsity and
the ranks it runs on, and reports the memory the numeric factorization will take in core:
INFOG(17), summed over the ranks, and INFOG(16), the largest rank, in MB (1e6 bytes).  That is
the matrix's own figure, where ``fem.petsc_options.MEMORY_FITS`` is a power law fitted on the bending
actuator: on the cuff chamber at 868,941 DOFs (2 ranks) the fit says 31.4 GiB, the analysis 16.4
GiB, and the factorization took 17.1 GiB (docs/cluster.md).  The analysis costs a fraction of a
factorization (6.6 s against 97 s there).

petsc4py 3.18 has no ``Mat.factorSymbolicLU`` for MUMPS (NotImplementedError), so
MatLUFactorSymbolic is called from the libpetsc petsc4py loaded (``fem.petsc_options.libpetsc``).
"""

from __future__ import annotations

import ctypes

from petsc4py import PETSc

from .petsc_options import libpetsc

MB_TO_MiB = 1e6 / 2**20


def analysis_memory_MiB(A: PETSc.Mat, petsc: dict[str, str] | None = None) -> tuple[float, float]:
    """(sum over the ranks, largest rank) of the memory MUMPS's numeric LU of the assembled ``A``
    would take in core, in MiB, from its analysis alone.  ``petsc``: the run's PETSc options
    (``[solver] petsc``, ``--petsc``); their MUMPS ICNTL / CNTL keys (``mat_mumps_icntl_7``, ...) go
    into the analysis, since the ordering changes the estimate, all but ICNTL(14).  That is the
    workspace margin: the estimate is taken at MUMPS's default 20 %, not at the 80 % the runs
    reserve, which is address space that stays untouched (resident growth 0.96-1.10x the estimate
    at 20 %, 0.65-0.75x at 80 %, six sizes; docs/cluster.md).  Collective on A's communicator;
    nothing is kept.  RuntimeError if the analysis fails."""
    options = {k: v for k, v in (petsc or {}).items() if k.startswith("mat_mumps_") and k != "mat_mumps_icntl_14"}
    pc = PETSc.PC().create(A.getComm())
    row = col = None
    try:
        pc.setOperators(A)
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        pc.setFactorSetUpSolverType()
        F = pc.getFactorMatrix()
        for key, value in options.items():
            kind, _, number = key.removeprefix("mat_mumps_").partition("_")
            if kind == "icntl":
                F.setMumpsIcntl(int(number), int(value))
            elif kind == "cntl":
                F.setMumpsCntl(int(number), float(value))
        row, col = A.getOrdering("natural")  # MUMPS orders by itself (ICNTL(7)); PETSc wants the two
        info = (ctypes.c_double * 64)()  # MatFactorInfo: a struct of PetscReal, fewer than 64
        lib = libpetsc()
        lib.MatFactorInfoInitialize.argtypes = [ctypes.c_void_p]
        lib.MatLUFactorSymbolic.argtypes = [ctypes.c_void_p] * 5
        if lib.MatFactorInfoInitialize(ctypes.addressof(info)) != 0:
            raise RuntimeError("MatFactorInfoInitialize failed")
        ierr = lib.MatLUFactorSymbolic(F.handle, A.handle, row.handle, col.handle, ctypes.addressof(info))
        if ierr != 0 or F.getMumpsInfog(1) < 0:  # INFOG is global: every rank raises or none
            raise RuntimeError(f"PETSc error {ierr}, MUMPS INFOG(1) = {F.getMumpsInfog(1)}")
        total, largest = F.getMumpsInfog(17) * MB_TO_MiB, F.getMumpsInfog(16) * MB_TO_MiB
    finally:
        for obj in (row, col, pc):
            if obj is not None:
                obj.destroy()
    return total, largest
