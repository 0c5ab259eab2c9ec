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

import numpy as np
from petsc4py import PETSc

from .petsc_options import libpetsc

MB_TO_MiB = 1e6 / 2**20


def analysis_memory_MiB(A: PETSc.Mat, petsc: dict[str, str] | None = None,
                        schur: PETSc.IS | None = None) -> tuple[float, float]:
    """(sum over the ranks, largest rank) of the memory MUMPS's numeric LU of the assembled ``A``
    would take in core, in MiB, from its analysis alone.  ``petsc``: the run's PETSc options
    (``[solver] petsc``, ``--petsc``); their MUMPS ICNTL / CNTL keys (``mat_mumps_icntl_7``, ...) go
    into the analysis, since the ordering changes the estimate, all but ICNTL(14).  That is the
    workspace margin: the estimate is taken at MUMPS's default 20 %, not at the 80 % the runs
    reserve, which is address space that stays untouched (resident growth 0.96-1.10x the estimate
    at 20 %, 0.65-0.75x at 80 %, six sizes; docs/cluster.md).  ``schur``: the rows, ordered last,
    whose dense Schur complement the factorization is to return (MUMPS's ICNTL(19), as BDDC's
    deluxe scaling asks on a sequential ``A``).  Collective on A's communicator; nothing is kept.
    RuntimeError if the analysis fails.

    No ordering goes in (NULL row and column permutations), as PCLU passes none for MUMPS: a
    sequential ``A`` given PETSc's natural ordering is analysed in that ordering (ICNTL(7) = 1)
    instead of MUMPS's own (PORD here), which on the cuff chamber's subdomain at 2 mm (44,157
    DOFs) meant 3.5x the factor entries and 8.6x the operations."""
    options = {k: v for k, v in (petsc or {}).items() if k.startswith("mat_mumps_") and k != "mat_mumps_icntl_14"}
    pc = PETSc.PC().create(A.getComm())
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
        lib = libpetsc()
        if schur is not None:  # petsc4py 3.18 has no MatFactorSetSchurIS
            lib.MatFactorSetSchurIS.argtypes = [ctypes.c_void_p] * 2
            if lib.MatFactorSetSchurIS(F.handle, schur.handle) != 0:
                raise RuntimeError("MatFactorSetSchurIS failed")
        info = (ctypes.c_double * 64)()  # MatFactorInfo: a struct of PetscReal, fewer than 64
        lib.MatFactorInfoInitialize.argtypes = [ctypes.c_void_p]
        lib.MatLUFactorSymbolic.argtypes = [ctypes.c_void_p] * 5
        if lib.MatFactorInfoInitialize(ctypes.addressof(info)) != 0:
            raise RuntimeError("MatFactorInfoInitialize failed")
        ierr = lib.MatLUFactorSymbolic(F.handle, A.handle, None, None, ctypes.addressof(info))
        if ierr != 0 or F.getMumpsInfog(1) < 0:  # INFOG is global: every rank raises or none
            raise RuntimeError(f"PETSc error {ierr}, MUMPS INFOG(1) = {F.getMumpsInfog(1)}")
        total, largest = F.getMumpsInfog(17) * MB_TO_MiB, F.getMumpsInfog(16) * MB_TO_MiB
    finally:
        pc.destroy()
    return total, largest


def subdomain_memory_MiB(matrix: PETSc.Mat, interface_blocks: np.ndarray, block_size: int,
                         petsc: dict[str, str] | None = None) -> tuple[float, float]:
    """(sum over the ranks, largest rank) of the memory BDDC with deluxe scaling takes on the MATIS
    ``matrix`` (``fem.matis.SubdomainTangent``), in MiB, from MUMPS's analysis.  PETSc's BDDC
    (``sub_schurs``) factors each rank's Neumann matrix once, its interior first and its interface
    last, with the interface's dense Schur complement returned (MUMPS's ICNTL(19)); the interior
    (Dirichlet) and correction (Neumann) solves reuse that one factorization.  So each rank's part
    is MUMPS's analysis of that factorization plus the dense complement, 8 n_G^2 bytes.  With a
    Schur complement MUMPS orders by AMD whatever ICNTL(7) asks (measured: 2.9x the operations of
    PORD on the cuff chamber's subdomain at 2 mm), which this analysis sees as the solver will.
    ``interface_blocks``: the subdomain's interface block dofs in its local numbering.  Collective."""
    from mpi4py import MPI

    comm = matrix.getComm().tompi4py()
    local = matrix.getISLocalMat()
    n = local.getSize()[0]
    gamma = (np.asarray(interface_blocks, dtype=np.int64)[:, None] * block_size + np.arange(block_size)).ravel()
    interior = np.ones(n, dtype=bool)
    interior[gamma] = False
    order = PETSc.IS().createGeneral(np.concatenate([np.flatnonzero(interior), gamma]).astype(PETSc.IntType),
                                     comm=PETSc.COMM_SELF)
    last = PETSc.IS().createStride(gamma.size, first=n - gamma.size, step=1, comm=PETSc.COMM_SELF)
    permuted = local.createSubMatrix(order, order)
    try:
        factor = analysis_memory_MiB(permuted, petsc, schur=last if gamma.size else None)[0]
    finally:
        for obj in (permuted, order, last):
            obj.destroy()
        matrix.restoreISLocalMat(local)
    mine = factor + 8.0 * gamma.size**2 / 2**20
    return comm.allreduce(mine, op=MPI.SUM), comm.allreduce(mine, op=MPI.MAX)
