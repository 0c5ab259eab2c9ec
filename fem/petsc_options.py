"""The PETSc options of the solvers: the deliberate defaults a scene's [solver.petsc] table
and ``--petsc`` override, and the check that PETSc read every key given (typos are refused)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

from petsc4py import PETSc

from scenes import SolverSpec


def base_petsc_options(spec: SolverSpec) -> dict[str, Any]:
    """The deliberate defaults; the scene's [solver.petsc] table overrides any of them."""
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
    else:
        # The follower-pressure tangent is not symmetric: GMRES, not CG.  GAMG uses the
        # rigid-body near-nullspace attached to the matrix.
        opts.update({"ksp_type": "gmres", "ksp_rtol": 1e-10, "ksp_max_it": 500, "pc_type": "gamg",
                     "pc_gamg_type": "agg", "mg_levels_ksp_type": "chebyshev", "mg_levels_pc_type": "jacobi"})
    opts.update(spec.petsc)
    return opts


def unused_petsc_options(prefix: str, keys: list[str]) -> list[str]:
    """The keys (without prefix) whose ``prefix + key`` PETSc has not read from the options
    database.  petsc4py 3.18 does not expose PetscOptionsUsed, so it is called from libpetsc
    (the library petsc4py itself loaded); [] if that library cannot be queried."""
    used = _options_used()
    if used is None or not keys:
        return []
    import ctypes

    out = []
    for k in keys:
        flag = ctypes.c_int(0)
        if used(None, (prefix + k).encode(), ctypes.byref(flag)) == 0 and not flag.value:
            out.append(k)
    return out


@functools.cache
def _options_used() -> Callable | None:
    import ctypes

    major, minor, _ = PETSc.Sys.getVersion()
    try:
        lib = ctypes.CDLL(f"libpetsc_real.so.{major}.{minor}")
    except OSError:
        return None
    f = lib.PetscOptionsUsed
    f.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
    return f

