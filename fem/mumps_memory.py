"""MUMPS's own estimate of its memory, from its analysis phase, for ``[solver] linear = "auto"``.

The analysis (MUMPS JOB = 1: ordering and symbolic factorization) sees the tangent's sparsity and
the ranks it runs on, and reports the memory the numeric factorization will take in core:
INFOG(17), summed over the ranks, and INFOG(16), the largest rank, in MB (1e6 bytes).  That is
the matrix's own figure, where ``fem.petsc_options.MEMORY_FITS`` is a power law fitted on the bending
actuator: on the cuff chamber at 868,941 DOFs (2 ranks) the fit says 31.4 GiB, the analysis 16.4
GiB, and the factorization took 17.1 GiB (docs/cluster.md).  The analysis costs a fraction of a
factorization (6.6 s against 97 s there).

petsc4py 3.18 has no ``Mat.factorSymbolicLU`` for MUMPS (NotImplementedError), so
MatLUFactorSymbolic is called from the libpetsc petsc4py loaded, as
``fem.petsc_options.unused_petsc_options`` calls PetscOptionsUsed.
"""

from __future__ import annotations

import ctypes

from petsc4py import PETSc

MB_TO_MiB = 1e6 / 2**20


def _libpetsc() -> ctypes.CDLL:
    major, minor, _ = PETSc.Sys.getVersion()
    return ctypes.CDLL(f"libpetsc_real.so.{major}.{minor}")


def analysis_memory_MiB(A: PETSc.Mat, options: dict[str, str] | None = None) -> tuple[float, float]:
    """(sum over the ranks, largest rank) of the memory MUMPS's numeric LU of the assembled ``A``
    would take in core, in MiB, from its analysis alone.  ``options``: MUMPS ICNTL / CNTL
    values as ``{"mat_mumps_icntl_14": "40"}`` (the ones given to the run: the ordering and the
    workspace margin change the estimate).  Collective on A's communicator; nothing is kept.
    RuntimeError if the analysis fails."""
    pc = PETSc.PC().create(A.getComm())
    try:
        pc.setOperators(A)
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        pc.setFactorSetUpSolverType()
        F = pc.getFactorMatrix()
        for key, value in (options or {}).items():
            kind, _, number = key.removeprefix("mat_mumps_").partition("_")
            if kind == "icntl":
                F.setMumpsIcntl(int(number), int(value))
            elif kind == "cntl":
                F.setMumpsCntl(int(number), float(value))
        row, col = A.getOrdering("natural")  # MUMPS orders by itself (ICNTL(7)); PETSc wants the two
        info = (ctypes.c_double * 64)()  # MatFactorInfo: a struct of PetscReal, fewer than 64
        lib = _libpetsc()
        lib.MatFactorInfoInitialize.argtypes = [ctypes.c_void_p]
        lib.MatLUFactorSymbolic.argtypes = [ctypes.c_void_p] * 5
        if lib.MatFactorInfoInitialize(ctypes.addressof(info)) != 0:
            raise RuntimeError("MatFactorInfoInitialize failed")
        ierr = lib.MatLUFactorSymbolic(F.handle, A.handle, row.handle, col.handle, ctypes.addressof(info))
        if ierr != 0 or F.getMumpsInfog(1) < 0:  # INFOG is global: every rank raises or none
            raise RuntimeError(f"PETSc error {ierr}, MUMPS INFOG(1) = {F.getMumpsInfog(1)}")
        total, largest = F.getMumpsInfog(17) * MB_TO_MiB, F.getMumpsInfog(16) * MB_TO_MiB
        row.destroy()
        col.destroy()
    finally:
        pc.destroy()
    return total, largest
