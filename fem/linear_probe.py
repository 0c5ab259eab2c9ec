"""One tangent solve of a scene at a given mesh size, as a run would make it: the scaling probe.

``python -m fem.linear_probe SCENE --mesh-size-mm H --solver mumps|gamg|bddc [--load T] --json OUT``
meshes the scene's geometry at H (its default fidelity's element, quadrature and cell, without
that fidelity's own meshing keys such as the bending presets' graded zones, so that the records
at every H are one uniform grid family), assembles its tangent K and residual R at u = 0 with the load at T (the
small-strain tangent plus the follower pressure's load stiffness: the conditioning a run's first
Newton iteration meets), and solves K du = -R with the options a run of ``[solver] linear =
SOLVER`` uses (``fem.petsc_options``; ``--petsc`` adds or overrides).  ``bddc`` assembles the tangent
as subdomain matrices (``fem.matis``) and solves it by FGMRES on BDDC, one subdomain per rank
(``fem.petsc_options.bddc_options``), as a run's Newton iterations do.  It writes one JSON record:
DOFs, ranks, the assembly, set-up (factorization / multigrid hierarchy) and solve times, the
Krylov iterations and reason, the true relative residual, the resident memory before the solver
and at its peak (per rank and summed), and the energy du . R and ||du||, by which the solvers'
answers are compared.  ``studies/scaling.py`` runs it once per process so each record's memory
is its own.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import sys
import time
from pathlib import Path

from mpi4py import MPI


def _rss_MiB() -> tuple[float, float]:
    """(current, peak) resident set size of this process in MiB (Linux)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    current = peak
    try:
        with open("/proc/self/statm") as fh:
            current = int(fh.read().split()[1]) * resource.getpagesize() / 2**20
    except OSError:
        pass
    return current, peak


def probe(scene_path: str, mesh_size_mm: float, solver: str, load: float = 0.05,
          petsc: dict[str, str] | None = None, comm: MPI.Comm = MPI.COMM_WORLD, mesh_only: bool = False,
          fidelity: str | None = None) -> dict:
    """The record of one tangent solve (module docstring); with ``mesh_only`` only the mesh's
    cells and DOFs (for sizes whose solve is projected, not run); ``fidelity`` the scene's
    fidelity whose element it takes (its default one if None)."""
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc
    from petsc4py import PETSc

    from geometry import create_mesh
    from materials.resolve import resolve_material

    from .errors import SceneError
    from .matis import SubdomainTangent, dof_coordinates
    from .mumps_memory import analysis_memory_MiB, subdomain_memory_MiB
    from .nullspace import field_split, rigid_body_modes
    from .output import versions
    from .petsc_options import base_petsc_options
    from .problem import build_mechanics
    from .scene import load_scene

    if solver not in ("mumps", "gamg", "bddc"):
        raise SceneError(f"--solver {solver!r}: must be mumps, gamg or bddc")
    if not mesh_size_mm > 0:
        raise SceneError(f"--mesh-size-mm {mesh_size_mm}: must be > 0")
    scene = load_scene(scene_path)
    fid = dataclasses.replace(scene.fidelity(fidelity), mesh_size_mm=mesh_size_mm, mesh={})
    if fid.element == "serendipity" and solver != "mumps":  # GAMG's modes, BDDC's corners: nodal (scenes.load)
        raise SceneError(f"--solver {solver}: the fidelity '{fidelity or scene.default_fidelity}' is serendipity "
                         "bricks, which take MUMPS only; give --fidelity with a Lagrange element (the free bending "
                         "scenes: fast_tet)")
    spec = dataclasses.replace(scene.solver, linear=solver, petsc={**scene.solver.petsc, **(petsc or {})})
    materials = {name: resolve_material(name, m) for name, m in scene.materials.items()}
    t0 = time.perf_counter()
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.mesh_geometry(fid), fid.mesh_size_mm,
                                     fid.geometry_order, comm, refine=fid.refine, cell=fid.cell)
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags, materials)
    mech.set_load(load)
    t_mesh = time.perf_counter()
    ncells = comm.allreduce(mesh.topology.index_map(3).size_local, op=MPI.SUM)
    if mesh_only:
        return {"scene": scene.name, "scene_file": str(scene_path), "mesh_size_mm": mesh_size_mm, "cells": ncells,
                "dofs": mech.dofs, "element": mech.element, "mesh_and_forms_s": round(t_mesh - t0, 3)}
    if solver == "bddc" and mech.mixed:
        raise SceneError("--solver bddc: the displacement formulation only (the scene is mixed)")
    R, dR = fem.form(mech.R), fem.form(mech.dR)
    A = fpetsc.create_matrix(dR)
    fpetsc.assemble_matrix(A, dR, mech.bcs)
    A.assemble()
    matis_vs_aij = None
    if solver == "bddc":
        tangent = SubdomainTangent(dR, mech.u.function_space, mech.bcs)
        A_aij, A = A, tangent.assemble()
        # The subdomain matrices must sum to the assembled tangent: K x, both ways, on a random x.
        xr, y1, y2 = A_aij.createVecRight(), A_aij.createVecLeft(), A_aij.createVecLeft()
        xr.setRandom()
        A_aij.mult(xr, y1)
        A.mult(xr, y2)
        y2.axpy(-1.0, y1)
        matis_vs_aij = y2.norm() / y1.norm()
        A_aij.destroy()
    b = fpetsc.create_vector(R)
    fpetsc.assemble_vector(b, R)
    fpetsc.apply_lifting(b, [dR], bcs=[mech.bcs])
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    fpetsc.set_bc(b, mech.bcs)
    b.scale(-1.0)
    t_asm = time.perf_counter()
    if solver in ("gamg", "bddc") and not mech.mixed:
        # GAMG coarsens with them; BDDC makes its face constraints from them.
        A.setNearNullSpace(rigid_body_modes(mech.u.function_space))
    rss_before = comm.allreduce(_rss_MiB()[0], op=MPI.SUM)
    prefix = "probe_"
    opts = PETSc.Options()
    options = base_petsc_options(spec, mixed=mech.mixed)
    options = {k: v for k, v in options.items() if not k.startswith("snes_")}
    for k, v in options.items():
        opts[prefix + k] = v
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(A)
    ksp.setFromOptions()
    if solver == "bddc":
        ksp.getPC().setCoordinates(dof_coordinates(mech.u.function_space))
    if ksp.getPC().getType() == "fieldsplit":
        ksp.getPC().setFieldSplitIS(*field_split(mech.field_dofs(), mech.state.function_space))
    x = A.createVecRight()
    t1 = time.perf_counter()
    ksp.setUp()
    t_setup = time.perf_counter()
    ksp.solve(b, x)
    t_solve = time.perf_counter()
    r = b.copy()
    A.mult(x, r)
    r.axpy(-1.0, b)
    peak = _rss_MiB()[1]
    rec = {
        "scene": scene.name, "scene_file": str(scene_path), "solver": solver, "load_t": load,
        "mesh_size_mm": mesh_size_mm, "cells": ncells, "dofs": mech.dofs, "ranks": comm.size,
        "element": mech.element, "quadrature_degree": fid.quadrature_degree,
        "mesh_and_forms_s": round(t_mesh - t0, 3), "assemble_s": round(t_asm - t_mesh, 3),
        "setup_s": round(t_setup - t1, 3), "solve_s": round(t_solve - t_setup, 3),
        "linear_s": round(t_solve - t1, 3),
        "krylov_iterations": ksp.getIterationNumber(), "reason": int(ksp.getConvergedReason()),
        "converged": ksp.getConvergedReason() > 0,
        "residual_rel": r.norm() / b.norm(), "energy_Nmm": x.dot(b), "du_norm_mm": x.norm(),
        "rss_before_solver_MiB_sum": round(rss_before, 1),
        "rss_peak_MiB_sum": round(comm.allreduce(peak, op=MPI.SUM), 1),
        "rss_peak_MiB_max_rank": round(comm.allreduce(peak, op=MPI.MAX), 1),
        "petsc_options": {k: str(v) for k, v in options.items()}, "versions": versions(),
    }
    if matis_vs_aij is not None:
        rec["matis_vs_aij_rel"] = matis_vs_aij
    rec["solver_MiB_sum"] = round(rec["rss_peak_MiB_sum"] - rss_before, 1)
    rec["solver_KiB_per_dof"] = round(1024.0 * rec["solver_MiB_sum"] / mech.dofs, 3)
    rec["rss_peak_KiB_per_dof"] = round(1024.0 * rec["rss_peak_MiB_sum"] / mech.dofs, 3)
    for k in options:
        opts.delValue(prefix + k)
    ksp.destroy()
    if solver == "mumps":
        # what linear = "auto" reads (fem.mumps_memory): MUMPS's analysis of the same tangent, after
        # the measurement so that it cannot move it, and after the probe's options left the database
        rec["mumps_estimate_MiB_sum"] = round(analysis_memory_MiB(A, spec.petsc)[0], 1)
    elif solver == "bddc":
        # what linear = "auto" reads for BDDC: MUMPS's analysis of the subdomain factorizations
        rec["bddc_estimate_MiB_sum"] = round(
            subdomain_memory_MiB(A, tangent.interface_blocks, tangent.block_size, spec.petsc)[0], 1)
    return rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fem.linear_probe", description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--mesh-size-mm", type=float, required=True)
    ap.add_argument("--solver", default="mumps")
    ap.add_argument("--load", type=float, default=0.05, help="load parameter t of the tangent (default 0.05)")
    ap.add_argument("--petsc", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", type=Path, help="write the record here (rank 0), else print it")
    ap.add_argument("--mesh-only", action="store_true", help="only the mesh's cells and DOFs")
    ap.add_argument("--fidelity", help="the fidelity whose element, quadrature and cell it takes (default: the "
                    "scene's own; the free bending scenes' P2 tetrahedra: fast_tet)")
    args = ap.parse_args(argv)
    from geometry import GeometryError
    from materials.errors import MaterialError

    from .cli import _petsc_pairs, patient_jit
    from .errors import SceneError

    patient_jit()
    comm = MPI.COMM_WORLD
    try:
        rec = probe(args.scene, args.mesh_size_mm, args.solver, args.load, _petsc_pairs(args.petsc), comm,
                    args.mesh_only, args.fidelity)
    except (SceneError, GeometryError, MaterialError) as exc:
        if comm.rank == 0:
            print(f"error: {exc}", file=sys.stderr)
        return 2
    if comm.rank == 0:
        text = json.dumps(rec, indent=1)
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            tmp = args.json.with_name(args.json.name + ".tmp")
            tmp.write_text(text)
            tmp.replace(args.json)
        else:
            print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
