"""The compiled kernels and the residual's assembly: what the speed-ups must not change.

* ``fem.jit``'s flags (-O2 -fno-math-errno) give the same tangent and residual as dolfinx's
  own (-O2), bitwise on the actuator (measured: 0.0 difference).
* The square fiber wall's hoop direction is decided by a comparison that ties on the
  diagonals of the square, where quadrature points sit.  Without the margin of
  ``fem.fibers._square_hoop_x`` rounding decided it, so a build that contracts to fused
  multiply-adds moved the actuator's residual by 3.2e-3 relative; with it, by 3e-13.
* ``NewtonSolver`` skips the lifting of the Dirichlet values only where it is exactly zero.
"""

from pathlib import Path

import numpy as np
import pytest

from helpers import variant


def _actuator():
    from fem.bench_jit import deformed_mechanics

    return deformed_mechanics("bending/8-10-16_dragon_skin_10_free")[0]


def _residual(mech, flags):
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc

    R = fem.form(mech.R, jit_params={"cffi_extra_compile_args": flags})
    b = fpetsc.create_vector(R)
    fpetsc.assemble_vector(b, R)
    return b


def _has_fma() -> bool:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return False
    return any("fma" in line.split(":", 1)[-1].split() for line in lines if line.startswith("flags"))


@pytest.mark.slow
def test_the_project_flags_leave_the_actuator_kernels_unchanged():
    from fem.bench_jit import kernel_record
    from fem.jit import COMPILE_ARGS, compile_args

    assert compile_args() == list(COMPILE_ARGS)
    # the P2 tetrahedra: bitwise (1e-14 is a few ulps of the norm)
    rec = kernel_record("bending/8-10-16_dragon_skin_10_free", repeats=1, fidelity="fast_tet")
    assert rec["project"]["flags"] == "-O2 -fno-math-errno -g0"
    assert rec["tangent_diff_rel"] < 1e-14 and rec["residual_diff_rel"] < 1e-14, rec
    # the serendipity bricks of the fast: the tangent bitwise, the residual not quite (measured
    # 3.3e-13 relative; the fast's path under both flags: the same 22 steps and 147 iterations, tip
    # angles equal to 1.8e-8 deg, docs/fidelity.md)
    rec = kernel_record("bending/8-10-16_dragon_skin_10_free", repeats=1, fidelity="fast")
    assert rec["element"] == "S2"
    assert rec["tangent_diff_rel"] < 1e-14 and rec["residual_diff_rel"] < 1e-12, rec


@pytest.mark.slow
@pytest.mark.skipif(not _has_fma(), reason="the CPU has no FMA instructions")
def test_the_fiber_wall_direction_does_not_depend_on_rounding():
    """Fused multiply-adds round differently from -O2's separate multiply and add: the
    actuator's residual must agree to rounding (it moved by 3.2e-3 while a tie on the square's
    diagonals was decided by rounding)."""
    mech = _actuator()
    plain, fused = _residual(mech, ["-O2", "-g0"]), _residual(mech, ["-O2", "-mfma", "-ffp-contract=fast", "-g0"])
    fused.axpy(-1.0, plain)
    assert fused.norm() / plain.norm() < 1e-10


def test_the_residual_skips_the_lifting_only_where_it_is_zero():
    """The lifting -K[:, bc] (g - x) vanishes where x holds the Dirichlet values: NewtonSolver's
    residual then skips it and equals the residual with it; where x misses them, it lifts."""
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc
    from petsc4py import PETSc

    from fem.newton import NewtonSolver
    from fem.problem import build_mechanics
    from geometry import create_mesh

    scene = variant("tube_neohooke", mesh_size_mm=5.0)
    fid = scene.fidelity(None)
    mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.geometry, fid.mesh_size_mm, fid.geometry_order)
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags)
    mech.set_load(0.7)
    mech.u.interpolate(lambda x: np.stack([0.08 * x[0] + 0.02 * x[1], 0.05 * x[1] + 0.01 * x[0], 0.01 * x[2]]))
    mech.u.x.scatter_forward()
    solver = NewtonSolver(mech.R, mech.dR, mech.u, mech.bcs, scene.solver)
    x_off = mech.u.vector.copy()  # misses g = 0 on the Dirichlet dofs (the residual syncs u to its x)

    def with_lifting(x):
        b = solver.b.duplicate()
        with b.localForm() as bl:
            bl.set(0.0)
        fpetsc.assemble_vector(b, solver.R)
        fpetsc.apply_lifting(b, [solver.dR], bcs=[mech.bcs], x0=[x], scale=-1.0)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fpetsc.set_bc(b, mech.bcs, x, -1.0)
        return b

    for holds_bc in (False, True):
        x = x_off.copy()
        if holds_bc:
            fpetsc.set_bc(x, mech.bcs)  # x = g = 0 on the Dirichlet dofs
        assert solver._lifting_needed(x) is not holds_bc
        b = solver.b.duplicate()
        solver._residual(None, x, b)
        ref = with_lifting(x)
        lift = ref.copy()
        lift.axpy(-1.0, b)
        assert lift.norm() <= 1e-14 * ref.norm(), holds_bc
    # the lifting is not nothing where x misses g: without it the residual differs
    x = x_off
    bare = solver.b.duplicate()
    with bare.localForm() as bl:
        bl.set(0.0)
    fpetsc.assemble_vector(bare, fem.form(mech.R))
    bare.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    fpetsc.set_bc(bare, mech.bcs, x, -1.0)
    ref = with_lifting(x)
    bare.axpy(-1.0, ref)
    assert bare.norm() > 1e-6 * ref.norm()


def test_the_compile_counter_counts_a_cache_miss_and_not_a_hit(tmp_path):
    """``fem.jit.compiled`` counts the C build of a module the cache does not hold, and nothing
    for one it does: the benchmark subtracts it from the wall time (studies.pareto.record)."""
    import ufl
    from dolfinx import fem, mesh
    from mpi4py import MPI

    from fem.jit import compiled, configure

    configure()
    domain = mesh.create_unit_cube(MPI.COMM_SELF, 1, 1, 1)
    # a literal no other form holds: a new signature, so a miss in a fresh cache directory
    a = float(np.random.default_rng().uniform(1.0, 2.0))
    form = a * ufl.dx(domain=domain)
    params = {"cache_dir": str(tmp_path)}
    before = compiled()
    value = fem.assemble_scalar(fem.form(form, jit_params=params))
    after_miss = compiled()
    assert value == pytest.approx(a, rel=1e-12)
    assert after_miss["jit_compiled_modules"] == before["jit_compiled_modules"] + 1
    assert after_miss["jit_compile_s"] > before["jit_compile_s"]
    fem.form(form, jit_params=params)  # the same form, now in the cache: a hit
    assert compiled() == after_miss


@pytest.mark.slow
def test_a_run_records_only_the_compiles_it_made(tmp_path, monkeypatch):
    """Two runs of one scene in one process on an empty cache: the first records its compiles,
    the second only its own, which are fewer (the first left its kernels in the cache; one form
    built anew in a process has a new signature), not the first's added to them."""
    import json

    from dolfinx import jit

    from fem.run import run_scene

    from helpers import ROOT

    _, doc = jit.DOLFINX_DEFAULT_JIT_PARAMETERS["cache_dir"]
    monkeypatch.setitem(jit.DOLFINX_DEFAULT_JIT_PARAMETERS, "cache_dir", (str(tmp_path / "cache"), doc))
    walls = []
    for name in ("cold", "warm"):
        run_scene(ROOT / "cases" / "tube_neohooke.toml", out=tmp_path / name, quiet=True, fields=False, render=False)
        walls.append(json.loads((tmp_path / name / "sidecar.json").read_text())["wall_s"])
    assert walls[0]["jit_compiled_modules"] > 0 and 0.0 < walls[0]["jit_compile_s"] < walls[0]["total_s"]
    assert walls[1]["jit_compiled_modules"] < walls[0]["jit_compiled_modules"]
    assert walls[1]["jit_compile_s"] < walls[0]["jit_compile_s"]
    # the solve's share (make bench's stability ratio leaves it out) is part of the run's
    assert all(0.0 <= w["jit_compile_solve_s"] <= w["jit_compile_s"] for w in walls)
