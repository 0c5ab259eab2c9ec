"""The PETSc options of the solvers: the deliberate defaults a scene's [solver.petsc] table
and ``--petsc`` override, and the check that PETSc read every key given (typos are refused)."""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable
from typing import Any

from petsc4py import PETSc

from scenes import SolverSpec

from .errors import SceneError

# GMRES with classical Gram-Schmidt refined where needed (PETSc's default never refines): over a
# 300-vector basis the unrefined one lost orthogonality (bddc_options); with GAMG on the actuator's
# tangent at 4 mm the residual after 300 iterations fell from 6.8e-4 to 6.1e-5 with it (566 to
# converge), and the tube's counts stayed 82 / 86 at 1.6 / 0.8 mm.
KRYLOV: dict[str, Any] = {"ksp_type": "gmres", "ksp_pc_side": "right", "ksp_rtol": 1e-8, "ksp_max_it": 300,
                          "ksp_gmres_restart": 300, "ksp_gmres_cgs_refinement_type": "refine_ifneeded"}


def gamg_options(prefix: str = "", threshold: float = 0.05) -> dict[str, Any]:
    """Smoothed-aggregation AMG for elasticity (block size 3, the rigid-body near-nullspace).

    Tuned by hand on the tube, the actuator and the cuff chamber (docs/cluster.md): a 0.05
    strength threshold, 4 Chebyshev/Jacobi sweeps per level on the eigenvalue bounds [0.05, 1.1]
    x the estimate of 30 GMRES steps.  Measured: the PETSc defaults (threshold -1, 2 sweeps,
    GAMG's own bounds) did not converge in 300 iterations on the actuator; point-block Jacobi and
    SOR smoothers broke down on the coarse levels (singular 6 x 6 blocks); BoomerAMG (nodal)
    did worse than GAMG.  The mixed formulation's displacement block (no volumetric stiffness)
    takes 0.01: at 0.05 its coarse grids stayed large (tube, 28k DOFs: 20 s and 60 iterations
    against 2.4 s and 42), at 0.1 it did not converge in 300."""
    opts = {"pc_type": "gamg", "pc_gamg_type": "agg", "pc_gamg_threshold": threshold,
            "mg_levels_ksp_type": "chebyshev", "mg_levels_pc_type": "jacobi", "mg_levels_ksp_max_it": 4,
            "mg_levels_ksp_chebyshev_esteig": "0,0.05,0,1.1", "mg_levels_esteig_ksp_max_it": 30}
    return {prefix + k: v for k, v in opts.items()}


def bddc_options() -> dict[str, Any]:
    """BDDC as measured on the actuator and the tube (docs/cluster.md, "BDDC"):

    - FGMRES: with GMRES the true residual stayed at 0.08-0.18 while GMRES reported convergence
      (tube, 2 ranks), so the preconditioner is not a fixed linear operator here;
    - corner selection from the dof coordinates, and face constraints: without them the floating
      subdomains' Neumann problems were singular (no primal vertex was found on 4 ranks);
    - MUMPS for the subdomain solves (PETSc's own LU broke down in MatMatSolve), not symmetric
      (the follower pressure's load stiffness);
    - deluxe scaling, the interface averaged by the neighbours' Schur complements instead of by
      the multiplicity: the actuator at 4 mm took 22 / 36 / 54 iterations on 2 / 4 / 8
      subdomains against 41 / 60 / 162 or none.  PETSc factors those Schur complements as
      symmetric positive definite unless told otherwise (``sub_schurs_*``): on this tangent that
      Cholesky hit a zero pivot, so they are factored by LU;
    - classical Gram-Schmidt with a second pass where it is needed (``ksp_gmres_cgs_refinement_type``;
      PETSc's default is one pass, never refined).  The Krylov basis lost its orthogonality on the
      actuator at 4 mm on 8 subdomains: FGMRES stagnated at a true residual of 2e-7 and took
      85-300 iterations from one run to the next (300 = not converged in 4 of 8 runs), where the
      refined basis takes 66 in every run.  On 2 and 4 subdomains, and on the cuff chamber, the
      counts are unchanged (21 / 43-44, 21 / 30)."""
    # KRYLOV's bounds, basis and refinement, with FGMRES
    return {**KRYLOV, "ksp_type": "fgmres", "ksp_norm_type": "unpreconditioned", "pc_type": "bddc",
            "pc_bddc_symmetric": 0, "pc_bddc_corner_selection": 1, "pc_bddc_use_faces": 1,
            "pc_bddc_dirichlet_pc_factor_mat_solver_type": "mumps",
            "pc_bddc_neumann_pc_factor_mat_solver_type": "mumps",
            "pc_bddc_use_deluxe_scaling": 1, "sub_schurs_symmetric": 0, "sub_schurs_hermitian": 0,
            "sub_schurs_posdef": 0}


def base_petsc_options(spec: SolverSpec, mixed: bool = False) -> dict[str, Any]:
    """The deliberate defaults; the scene's [solver.petsc] table overrides any of them.
    ``mixed``: the tangent of the mixed (u, p) formulation, fields named u and p."""
    opts: dict[str, Any] = {
        "snes_type": "newtonls",
        # Full Newton steps by default ("basic"): on nearly incompressible solids a merit
        # function ||R|| rejects good steps (the volumetric residual of a linearized step is
        # O(kappa eps^2)), and measured on the tube, bt needed 17 iterations where basic
        # needed 4.  Inverted trial iterates are removed before any line search by the
        # domain pre-check of NewtonSolver (step halving until det F > 0 everywhere).
        "snes_linesearch_type": spec.line_search,
        "snes_linesearch_maxstep": 1e8,
        "snes_rtol": spec.rtol,
        "snes_atol": spec.atol,
        # Convergence is judged on the residual only: a small update with a large residual
        # (a stalled line search) must not count as converged.
        "snes_stol": 0.0,
        "snes_max_it": spec.max_it,
        # Divergence is judged by NewtonSolver._converged (growth past the first two residuals).
        "snes_divergence_tolerance": -1,
        "snes_max_fail": 0,
    }
    if spec.linear == "mumps":
        opts.update({"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps",
                     # Extra MUMPS workspace (percent): large 3D P2 factors overflow the default estimate.
                     "mat_mumps_icntl_14": 80})
    elif spec.linear == "bddc":
        # FGMRES on BDDC over the subdomain matrices of fem.matis (the displacement formulation)
        opts.update(bddc_options())
    elif not mixed:
        # The follower-pressure tangent is not symmetric: GMRES, not CG, right-preconditioned so
        # that ksp_rtol bounds the true residual (left: 1.3e-6 true at 1e-8, measured).
        opts.update(KRYLOV)
        opts.update(gamg_options())
    else:
        # The mixed (u, p) tangent [[A, B], [B^T, -C]] by a Schur-complement factorization:
        # GAMG on A (the isochoric and fiber stiffness only, which multigrid handles), Jacobi on
        # S ~ -C - B^T diag(A)^-1 B ("selfp").  The rigid-body modes go with the u index set.
        opts.update(KRYLOV)
        opts.update({"pc_type": "fieldsplit", "pc_fieldsplit_type": "schur", "pc_fieldsplit_schur_fact_type": "lower",
                     "pc_fieldsplit_schur_precondition": "selfp",
                     "fieldsplit_u_ksp_type": "preonly", "fieldsplit_p_ksp_type": "preonly",
                     "fieldsplit_p_pc_type": "jacobi", **gamg_options("fieldsplit_u_", threshold=0.01)})
    opts.update(spec.petsc)
    return opts


# The solvers' memory (factors, workspace, BDDC's Schur complements; the resident growth of the
# solve, summed over the ranks) against DOFs N and ranks p, MiB = c N^a p^b, fitted by least squares
# in log space on every P2 bending-actuator probe of ``make scaling`` from 45,711 to 370,971 DOFs on
# 2, 4 and 8 ranks (results/scaling/probes/8-10-16_dragon_skin_10_free-h*-{mumps,bddc}-*.json:
# 8 MUMPS and 9 BDDC points; measured / fitted within -9.6..+10.3 % for MUMPS, -6.2..+5.7 % for
# BDDC).  Fitted without the 370,971-DOF point, each law predicts it to -0.9 % (MUMPS) and
# -12 % (BDDC).  The pair before this one (MUMPS 6.44e-4 N^1.284 p^0.243, BDDC 3.29e-4 N^1.374
# p^0.053: two sizes) was 10 % above MUMPS there.  MUMPS's sum grows with the ranks (each holds its
# own fronts' workspace); BDDC's hardly (its subdomain LUs shrink as its deluxe interface blocks
# grow), and it grows faster with N (dense face Schur complements).  A grid unlike the uniform
# one fills more: the graded reference grid (0.33 mm zones beside 6 mm elements) took about 7.3 GB
# at 240,933 DOFs on 2 ranks (fem.linear_probe), some 1.2x this fit.  So a run reads MUMPS's own analysis first
# (``fem.mumps_memory``) and this fit only where that analysis fails.  Beyond 8 ranks and 3.7e5
# DOFs both are extrapolations.
MEMORY_FITS = {"mumps": (8.04e-4, 1.255, 0.306), "bddc": (2.72e-4, 1.390, 0.055)}
AUTO_MEMORY_FRACTION = 0.8  # of the memory the nodes have available when the run starts


def solver_memory_MiB(solver: str, dofs: int, ranks: int) -> float:
    """The fitted memory of ``solver`` ("mumps" or "bddc") for ``dofs`` on ``ranks``, summed."""
    c, a, b = MEMORY_FITS[solver]
    return c * dofs**a * ranks**b


def mumps_memory_MiB(dofs: int, ranks: int = 2) -> float:
    return solver_memory_MiB("mumps", dofs, ranks)


def choose_linear(dofs: int, available_MiB: float, ranks: int = 2, mixed: bool = False,
                  mumps_MiB: float | None = None, bddc_MiB: Callable[[], float] | None = None) -> tuple[str, str]:
    """``[solver] linear = "auto"``: MUMPS while its memory fits in 80 % of what the nodes have
    available; beyond it BDDC (one subdomain per rank, the displacement formulation on 2 or more
    ranks) if its memory fits; GAMG otherwise.  ``mumps_MiB``: MUMPS's own estimate from its
    analysis of the tangent (``fem.mumps_memory.analysis_memory_MiB``, what a run passes); without
    it, the fit.  ``bddc_MiB``: called only if MUMPS does not fit, BDDC's estimate from MUMPS's
    analysis of its subdomain factorizations (``fem.mumps_memory.subdomain_memory_MiB``); without
    it, the fit.
    Not by speed: measured by ``make scaling`` on 2 ranks BDDC is 1.4-3.7x slower than MUMPS at
    every size to 8.7e5 DOFs, and GAMG does not converge on the thin-layer scenes (the actuator,
    the cuff) at any size; on the homogeneous tube GAMG is faster only above about 4.2e5 DOFs
    (fitted; 9.5e5 in the invocation before, docs/cluster.md).
    MUMPS's memory is the limit that ends a run.  From 8e4 to 8.7e5 DOFs on 2 ranks the analyses
    read 0.88-1.04x (MUMPS) and 0.96-1.04x (BDDC) of the resident growth measured, on the actuator
    and the cuff chamber alike, where the actuator's fits overstate the cuff chamber 1.8-3.2x
    (docs/cluster.md); on small meshes and 4-8 ranks BDDC's reads 0.7-0.9x.  The 80 % leaves the
    rest of the node for that.  Returns (solver, reason)."""
    limit = AUTO_MEMORY_FRACTION * available_MiB
    if mumps_MiB is None:
        need, what = solver_memory_MiB("mumps", dofs, ranks), "projected"
    else:
        need, what = mumps_MiB, "analysis-estimated"
    if need <= limit:
        return "mumps", f"auto: MUMPS, its {what} {need / 1024:.1f} GiB fits in {limit / 1024:.1f} GiB"
    why = f"MUMPS would need about {need / 1024:.1f} GiB ({what}) of the {limit / 1024:.1f} GiB available"
    if not mixed and ranks >= 2:
        if bddc_MiB is None:
            bddc, bwhat = solver_memory_MiB("bddc", dofs, ranks), "projected"
        else:
            bddc, bwhat = bddc_MiB(), "analysis-estimated"
        if bddc <= limit:
            return "bddc", f"auto: BDDC on {ranks} subdomains ({bddc / 1024:.1f} GiB {bwhat}), {why}"
        why += f", BDDC about {bddc / 1024:.1f} GiB ({bwhat})"
    return "gamg", f"auto: GAMG, {why}"


NODE_MEMORY_ENV = "SPA_NODE_MEMORY_MIB"


def available_memory_MiB(comm) -> float:
    """MemAvailable summed over the nodes of ``comm`` (each node counted once).  The environment
    variable SPA_NODE_MEMORY_MIB, if set, replaces each node's MemAvailable: a job's share of a
    node under a scheduler (Slurm's --mem, a cgroup limit), which /proc/meminfo does not show."""
    import os

    from mpi4py import MPI

    given = os.environ.get(NODE_MEMORY_ENV, "")
    if given:
        try:
            per_node = float(given)
        except ValueError:
            per_node = -1.0
        if not per_node > 0:
            raise SceneError(f"{NODE_MEMORY_ENV}={given!r}: must be a memory in MiB > 0")
    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    mine = 0.0
    if node.rank == 0 and given:
        mine = per_node
    elif node.rank == 0:  # each node's MemAvailable, counted once
        try:
            with open("/proc/meminfo") as fh:
                mine = next(float(line.split()[1]) / 1024 for line in fh if line.startswith("MemAvailable:"))
        except (OSError, StopIteration):
            mine = 0.0
    node.Free()
    return comm.allreduce(mine, op=MPI.SUM)


def unused_petsc_options(prefix: str, keys: list[str]) -> list[str]:
    """The keys (without prefix) whose ``prefix + key`` PETSc has not read from the options
    database.  petsc4py 3.18 does not expose PetscOptionsUsed, so it is called from libpetsc
    (the library petsc4py itself loaded); [] if that library cannot be queried."""
    used = _options_used()
    if used is None or not keys:
        return []
    out = []
    for k in keys:
        flag = ctypes.c_int(0)
        if used(None, (prefix + k).encode(), ctypes.byref(flag)) == 0 and not flag.value:
            out.append(k)
    return out


@functools.cache
def libpetsc() -> ctypes.CDLL:
    """The libpetsc petsc4py loaded, for the calls petsc4py 3.18 does not expose (OSError if absent)."""
    major, minor, _ = PETSc.Sys.getVersion()
    return ctypes.CDLL(f"libpetsc_real.so.{major}.{minor}")


def _options_used() -> Callable | None:
    try:
        lib = libpetsc()
    except OSError:
        return None
    f = lib.PetscOptionsUsed
    f.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
    return f

