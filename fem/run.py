"""Run one scene: mesh, mechanics, load ramp, quantities of interest, result folder."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import ufl
from mpi4py import MPI

from geometry import GeometryError, create_mesh
from materials.errors import MaterialError
from materials.resolve import resolve_material
from scenes import (
    ANTISYMMETRIC_EIGENVALUE_COLUMN,
    EIGENVALUE_COLUMN,
    NEGATIVE_COUNT_COLUMNS,
    Scene,
)

from .bordered import ArcLengthNewton, VolumeControlledNewton
from .checkpoint import Checkpoint, checkpoint_folder, refusal, run_identity
from .checkpoint import put as checkpoint_put
from .errors import SECONDARY, SceneError
from .imperfection import apply_imperfection
from .jit import compiled
from .locate import Locator
from .newton import MinDetF, NewtonSolver
from .output import ResultFolder, check_out, command_line, project_version, versions
from .problem import build_mechanics
from .qoi import LineDeflection, build_qois
from .record import compare_with_reference, history_rows, history_units, material_record, peak_memory, viscous_record
from .scene import builder_names, resolve_run
from .stability import StabilityMonitor
from .stepping import INTERRUPT, arc_length, ramp
from .strain_range import I1barRange


@dataclass
class RunSummary:
    status: str  # "completed" | "stopped" (stop criterion) | "incomplete" (no convergence)
    message: str
    folder: Path
    dofs: int
    ranks: int
    wall_s: dict[str, float]
    newton_iterations: int
    steps: list[dict[str, Any]] = field(default_factory=list)
    error_rel: float | None = None

    @property
    def ok(self) -> bool:
        return self.status in ("completed", "stopped")


def _say(comm: MPI.Comm, quiet: bool, msg: str) -> None:
    if comm.rank == 0 and not quiet:
        print(msg, flush=True)


def run_scene(
    scene: Scene | str | Path,
    fidelity: str | None = None,
    out: Path | None = None,
    comm: MPI.Comm = MPI.COMM_WORLD,
    quiet: bool = False,
    petsc: dict[str, Any] | None = None,
    fields: bool = True,
    render: bool = True,
    checkpoint: bool = False,
) -> RunSummary:
    """Run ``scene`` at ``fidelity`` into ``out``.  ``checkpoint``: keep the path's state after every
    converged step in ``<out>.checkpoint`` and, if one of this very run is there, resume from it
    (``fem.checkpoint``)."""
    t_start = time.perf_counter()
    compiled_before = compiled()  # a process may run several scenes (the tests): count this one's
    project = project_version()  # the code this process runs: read before a long run, not after it
    scene, fid, fid_name = resolve_run(scene, fidelity, petsc)
    # Every input check happens before anything is written.
    # A law's Drucker-unstable ranges are reported after the run, and only if its strains reached them.
    materials = {name: resolve_material(name, spec) for name, spec in scene.materials.items()}
    final_out = Path(out) if out else Path("results") / f"{scene.name}-{fid_name}"
    why = comm.bcast(check_out(final_out) if comm.rank == 0 else None, root=0)
    if why:  # before meshing: a refused --out costs nothing
        raise SceneError(why)
    if checkpoint and (why := refusal(scene)):
        raise SceneError(why)
    try:
        mesh, ct, ft, tags = create_mesh(scene.geometry_builder, scene.mesh_geometry(fid), fid.mesh_size_mm,
                                         fid.geometry_order, comm,
                                         say=None if quiet else (lambda m: _say(comm, False, m)),
                                         refine=fid.refine, cell=fid.cell)
    except GeometryError as exc:  # name the fidelity whose mesh size it is
        raise GeometryError(str(exc).replace("fidelity.", f"scene.fidelity.{fid_name}.", 1)) from None
    t_mesh = time.perf_counter()
    _say(comm, quiet, f"setting up: forms of {len(scene.materials)} region(s), {len(scene.pressures)} load(s), "
                      f"{len(scene.qois)} QoI(s) (compiled on first use, then cached)")
    mech = build_mechanics(scene, fid, mesh, ct, ft, tags, materials)
    if checkpoint and mech.mixed:
        raise SceneError("--checkpoint: the mixed formulation's pressure field is not resumable (displacement only)")
    qois = build_qois(mech)
    imperfection = None
    if scene.imperfection is not None:
        # after the set-up: named lines and points are located on the perfect geometry (the
        # seeded nose is a few um off its line), and the forms read the moved geometry when
        # they are assembled
        imperfection = apply_imperfection(mesh, scene.imperfection, Path(scene.path).parent if scene.path else Path())
        if mech.volume_control is not None:  # the cavity's initial volume is that of the seeded geometry
            mech.volume_control.measure_reference(comm)
        _say(comm, quiet, f"imperfection: {scene.imperfection.amplitude_mm:g} mm x the mode of "
                          f"{scene.imperfection.mode}")
    strain_range = I1barRange(mech, fid.quadrature_degree)
    ref = scene.reference
    if ref is not None and ref.kind not in ("radial_tube", "radial_sphere"):
        raise SceneError(f"scene.reference.kind: '{ref.kind}' must be radial_tube or radial_sphere")
    if ref is not None and len(materials) != 1:
        raise SceneError("scene.reference: the radial reference needs a single-material wall")
    cells_per_rank = comm.allgather(mesh.topology.index_map(3).size_local)  # the partition, for the record
    ncells = sum(cells_per_rank)
    _say(comm, quiet, f"{scene.name} [{fid_name}]: {ncells} cells, {mech.dofs} DOFs, {mech.element}, "
                      f"{comm.size} rank(s)")

    folder = ResultFolder(final_out, comm)
    try:
        min_j = MinDetF(mech.state, fid.quadrature_degree, ufl.split(mech.state)[0] if mech.mixed else None)
        arc = scene.solver.continuation == "arc_length"
        if arc:
            solver = ArcLengthNewton(mech.R, mech.dR, mech.u, mech.bcs, scene.solver, mech.set_load,
                                     mech.load_vector, min_jacobian=min_j)
        elif scene.solver.continuation == "volume":
            solver = VolumeControlledNewton(mech.R, mech.dR, mech.u, mech.bcs, scene.solver, mech.volume_control,
                                            min_jacobian=min_j)
        else:
            solver = NewtonSolver(mech.R, mech.dR, mech.state, mech.bcs, scene.solver, min_jacobian=min_j,
                                  fields=mech.field_dofs())
        if not mech.mixed:  # a failed step then says where its residual sits (fem.locate)
            solver.locator = Locator(mech.V, mech.cell_tags, mech.cell_names)
        if fields or render:
            folder.open_fields(mech, xdmf=fields)
        # the tangent's eigenvalues per history column: the model as meshed, and with
        # stability_antisymmetric_bc the modes antisymmetric about that mirror plane
        monitors: dict[str, StabilityMonitor] = {}
        if scene.solver.stability_eigenvalues:
            # volume control: the eigenvalues are those of the displacement block, i.e. of the
            # pressure-controlled tangent; their zero is the pressure's extremum on the path
            vc = mech.volume_control
            sets = {EIGENVALUE_COLUMN: mech.bcs}
            if scene.solver.stability_antisymmetric_bc:
                sets[ANTISYMMETRIC_EIGENVALUE_COLUMN] = mech.antisymmetric_bcs(scene.solver.stability_antisymmetric_bc)
            for column, bcs in sets.items():
                monitors[column] = StabilityMonitor(solver.dR, solver.R, mech.u, bcs,
                                                    scene.solver.stability_eigenvalues,
                                                    load_vector=vc.dR_dp if vc is not None else mech.load_vector,
                                                    antisymmetric=column == ANTISYMMETRIC_EIGENVALUE_COLUMN)
        cp = None
        if checkpoint:
            cp = Checkpoint(checkpoint_folder(final_out), run_identity(scene, fid_name, fid), mech.V, comm)
        saved = cp.load() if cp is not None and cp.exists() else None
        t_setup = time.perf_counter()
        # forms first built in the solve would compile there, and make bench's ratio leaves that out
        # (the neo-Hookean tube with two stability eigenvalues on an empty cache: 0.0 s of its 6.5 s
        # of compiling, the forms all built in the set-up and after the solve)
        compiled_at_setup = compiled()["jit_compile_s"]

        p_history: list[list[float]] = []  # every load's pressure (MPa) at each converged step
        # The state of the largest total applied pressure (the last step of a ramp, the top of a
        # cycle): interface_<surface>.csv is rewritten whenever a step exceeds it, and the
        # displacement kept for peak_state.vtu
        peak: dict[str, Any] = {"total_MPa": -math.inf, "t": None, "u": None}

        def on_converged(t: float) -> dict[str, float]:
            mech.sync()  # the mixed state's displacement into u, which the QoIs and fields read
            p_history.append(mech.pressure_MPa())
            strain_range.update()
            if fields:
                folder.write_fields(scene.time_value(t))
            values = {k: f() for k, f in qois.items()}
            if sum(p_history[-1]) > peak["total_MPa"] + 1e-12:
                peak.update(total_MPa=sum(p_history[-1]), t=scene.time_value(t), step=len(p_history),
                            u=mech.u.x.array.copy() if fields or render else None)
                if mech.interfaces:
                    folder.write_interface_fields(mech)
            if mech.stabilization is not None:
                values.update(mech.stabilization.measure(mech.bcs))
            for column, monitor in monitors.items():
                found = len(monitor.critical)
                values[column] = monitor.update(t, len(p_history))
                values[NEGATIVE_COUNT_COLUMNS[column]] = float(monitor.counts[-1][1])
                which = "" if column == EIGENVALUE_COLUMN else " (antisymmetric modes)"
                for c in monitor.critical[found:]:
                    if c.kind == "unresolved":
                        _say(comm, quiet, f"  critical point passed since the last step: the tangent{which} now has "
                                          f"{monitor.counts[-1][1]} negative eigenvalue(s), none among the "
                                          f"{monitor.n} nearest zero (near {scene.describe(c.t)})")
                        continue
                    align = "" if c.load_alignment is None else f" (mode . load = {c.load_alignment:.2g})"
                    _say(comm, quiet, f"  {c.kind} point: the tangent's lowest eigenvalue{which} crosses zero at "
                                      f"{scene.describe(c.t)}{align}")
            return values

        def should_stop(values: dict[str, float]) -> str | None:
            return next((m for st in scene.stop if (m := st.reached(values[st.qoi]))), None)

        lines = {name: q for name, q in qois.items() if isinstance(q, LineDeflection)}
        segments: list[dict[str, Any]] = saved[0]["segments"] if saved else []
        first_step = len(saved[0]["path"]["steps"]) if saved else 0

        def segment() -> dict[str, Any]:
            """This process's share of the path, for the record of a run that was resumed."""
            return {"steps": [first_step + 1, len(p_history)], "ranks": comm.size,
                    "stepping_s": time.perf_counter() - t_setup, "setup_s": t_setup - t_start,
                    "project": project}

        def save_checkpoint(path: Any) -> None:
            meta = {"path": path.snapshot(), "p_history": p_history,
                    "peak": {k: v for k, v in peak.items() if k != "u"}, "strain_reached": strain_range.reached,
                    "cuts": solver.cuts, "reused": solver.reused, "segments": [*segments, segment()]}
            assert cp is not None
            cp.save({"u_n": path.u_n, "u_nm1": path.u_nm1, "u_nm2": path.u_nm2, "peak_u": peak["u"]}, meta,
                    {f"curves_{name}": np.stack(q.curves) for name, q in lines.items() if q.curves})

        def resume(path: Any) -> None:
            """The saved path, run history and counters back in place (``saved``: Checkpoint.load)."""
            assert saved is not None
            meta, vectors, arrays = saved
            p_history.extend(meta["p_history"])
            peak.update(meta["peak"])
            if "peak_u" in vectors:  # the peak's displacement, ghosts included, as on_converged keeps it
                checkpoint_put(mech.u.vector, vectors["peak_u"])
                peak["u"] = mech.u.x.array.copy()
            strain_range.reached.update(meta["strain_reached"])
            solver.cuts, solver.reused = meta["cuts"], meta["reused"]
            for name, q in lines.items():
                q.curves = list(arrays.get(f"curves_{name}", []))
            for key in path.HISTORY:
                checkpoint_put(getattr(path, key), vectors[key])
            checkpoint_put(mech.state.vector, vectors["u_n"])
            path.resume(meta["path"])
            assert cp is not None
            _say(comm, quiet, f"resumed from {cp.file}: step {first_step}, {scene.describe(path.t)}, "
                              f"dt={path.control.dt:.3g}")

        say = None if quiet else (lambda m: _say(comm, False, m))
        if arc:
            result = arc_length(solver, scene.t_end, fid.dt_initial, fid.dt_min, fid.dt_max, on_converged,
                                should_stop, say, min_jacobian=min_j, easy_iterations=scene.solver.easy_iterations,
                                describe=scene.describe)
        else:
            breaks = scene.breakpoints
            result = ramp(solver, mech.set_load, 0.0, scene.t_end, fid.dt_initial, fid.dt_min, fid.dt_max,
                          on_converged, should_stop, say, min_jacobian=min_j,
                          easy_iterations=scene.solver.easy_iterations, breakpoints=breaks, slack=mech.slack,
                          describe=scene.describe, predictor=scene.solver.predictor,
                          stabilization=mech.stabilization, checkpoint=save_checkpoint if cp else None,
                          resume=resume if saved else None)
        t_solve = time.perf_counter()
        compiled_in_solve = compiled()["jit_compile_s"] - compiled_at_setup
        # only the model's own tangent can stop its Newton solve (the antisymmetric modes are
        # outside the half model's space)
        own = monitors.get(EIGENVALUE_COLUMN)
        why_short = own.near_singular(scene.describe) if own is not None and not result.completed else ""
        if why_short:
            result = dataclasses.replace(result, message=f"{result.message}; {why_short}")
        for line in strain_range.warnings():
            _say(comm, False, line)
        viscous = viscous_record(mech, result.steps)
        if viscous and viscous["last_force_ratio"] > 0.0:
            share = f"{viscous['last_force_ratio']:.3g}"
            result = dataclasses.replace(result, message=f"{result.message}; the last state is not an elastic "
                                         f"equilibrium: the viscous regularization carries {share} x the applied "
                                         "load there (it did not settle without it)")

        rows = history_rows(scene, result.steps, p_history)
        units = history_units(scene, list(monitors), mech.stabilization is not None)
        error_rel = compare_with_reference(scene, materials, mech, rows, units, p_history, arc)
        t_ref = time.perf_counter()

        status = ("stopped" if result.stopped_early else "completed") if result.completed else "incomplete"
        mirror = tuple(axis for surface, axis in builder_names(scene).mirror if surface in tags.facets)
        png = folder.render(f"{scene.name} [{fid_name}] {scene.describe(result.t_reached)}",
                            mirror) if render and rows else ""
        wall = {"mesh_s": t_mesh - t_start, "setup_s": t_setup - t_mesh, "solve_s": t_solve - t_setup,
                "reference_s": t_ref - t_solve, "total_s": time.perf_counter() - t_start,
                "assemble_s": sum(s.assemble_s for s in result.steps),
                "linear_solve_s": sum(s.solve_s for s in result.steps),
                # the C build of kernels the cache did not hold (rank 0 builds, the others wait)
                **{k: comm.allreduce(v - compiled_before[k], op=MPI.MAX) for k, v in compiled().items()},
                "jit_compile_solve_s": comm.allreduce(compiled_in_solve, op=MPI.MAX)}
        folder.write_history(rows, units)
        peak_file = None
        # the top of a cycle, or with no final_state.vtu (--no-render) the last step too
        if peak["u"] is not None and rows and (peak["step"] < len(rows) or not render):
            last = mech.u.x.array.copy()
            mech.u.x.array[:] = peak["u"]
            peak_file = folder.write_state("peak_state.vtu")
            mech.u.x.array[:] = last
        stability = None
        for column, monitor in monitors.items():
            tag = "" if column == EIGENVALUE_COLUMN else "antisym_"
            for k, c in enumerate(monitor.critical):
                if k not in monitor.modes:  # found by the inertia count: no mode computed
                    continue
                c.mode_file = folder.write_mode(f"critical_mode_{tag}{k + 1}", monitor.mode_function(k, mech.V))
            if column == EIGENVALUE_COLUMN:
                stability = monitor.record(scene.describe)
            else:  # the modes antisymmetric about the mirror plane: shown by their half, as meshed
                stability["antisymmetric"] = {"about_bc": scene.solver.stability_antisymmetric_bc,
                                              "column": column, **monitor.record(scene.describe)}
        if mech.contact is not None and rows:
            folder.write_contact_field(mech)
        for name, q in qois.items():
            if isinstance(q, LineDeflection) and rows:
                folder.write_line_curves(name, [r["t"] for r in rows], q.curves[: len(rows)])
        all_segments = [*segments, segment()]  # this process's share measured once, for both figures
        folder.write_json("sidecar.json", {
            "scene": scene.name, "scene_file": scene.path, "scene_toml": scene.source, "command": command_line(),
            "scene_data": scene.data, "project": project,
            "status": status, "message": result.message, "t_reached": result.t_reached,
            **({"interface_fields_at_t": peak["t"]} if mech.interfaces else {}),
            **({"peak_state": {"file": peak_file, "t": peak["t"], "step": peak["step"]}} if peak_file else {}),
            "fidelity": {"name": fid_name, **dataclasses.asdict(fid)},
            "geometry": {"builder": scene.geometry_builder, **scene.mesh_geometry(fid)},
            "materials": {n: {**material_record(m), **strain_range.record(n)} for n, m in materials.items()},
            "solver": {"petsc_options": solver.options(), "spec": dataclasses.asdict(scene.solver),
                       "linear_choice": solver.linear_choice,
                       "mumps_estimate_MiB": solver.mumps_estimate_MiB,
                       "bddc_estimate_MiB": solver.bddc_estimate_MiB},
            "mesh": {"cells": ncells, "mesh_size_mm": fid.mesh_size_mm, "geometry_order": fid.geometry_order,
                     "refine": fid.refine, "dofs": mech.dofs, "element": mech.element,
                     "cells_per_rank": cells_per_rank},
            "ranks": comm.size, "versions": versions(), "wall_s": wall, "memory": peak_memory(comm, mech.dofs),
            "newton_iterations_total": result.total_newton_iterations, "failed_steps": result.failed_attempts,
            "domain_cuts": solver.cuts, "chord_iterations": solver.reused, "steps": len(rows),
            "error_rel_max": error_rel, "stability": stability, "imperfection": imperfection,
            "viscous_regularization": viscous,
            "render": png, "units": "mm, N, MPa inside; pressures in the unit named by each column",
            "fields_time_axis": scene.time_axis(), "view": {"mirror": list(mirror)},
            **({"checkpoint": {"folder": str(cp.folder), "resumed_after_step": first_step if saved else None,
                               "fields_from_step": first_step + 1, "segments": all_segments,
                               "stepping_s_all_segments": sum(g["stepping_s"] for g in all_segments)}}
               if cp is not None else {}),
        })
        if status == "incomplete":
            folder.write_text("INCOMPLETE", result.message + "\n")
        final = folder.commit(complete=status != "incomplete")
        # nothing left to resume once the path has ended (a signal during its last step included)
        if cp is not None and (status != "incomplete" or not INTERRUPT["signal"]):
            cp.remove()
    except (SceneError, GeometryError, MaterialError, KeyboardInterrupt):
        # raised on every rank alike (input checks, the collective writes): tidy up together
        folder.discard()
        raise
    except BaseException as exc:
        # possibly on this rank only, while the others are inside a collective call: no
        # collective clean-up, which would hang (the command line then ends every rank)
        if comm.size == 1:
            folder.discard()
        elif not folder.path.exists():
            # another rank failed first and removed the folder (folder.abandon) before ending the
            # job: this rank's error (writing into the removed folder) is its consequence, and the
            # cause alone gets the one line
            setattr(exc, SECONDARY, True)
        else:
            folder.abandon()
        raise
    said = status if result.message == status else f"{status}: {result.message}"
    _say(comm, quiet, f"{said}; {len(rows)} steps, {result.total_newton_iterations} Newton "
                      f"iterations, {wall['total_s']:.1f} s -> {final}")
    return RunSummary(status, result.message, final, mech.dofs, comm.size, wall, result.total_newton_iterations,
                      rows, error_rel)


def rerun_scene(result: Path, out: Path | None = None, **kw: Any) -> RunSummary:
    """Run again what made a result folder: the resolved scene tables, the fidelity and the
    PETSc options its sidecar recorded (``fem rerun RESULT_DIR``), into ``out`` (default
    ``<RESULT_DIR>-rerun``)."""
    import json

    from .scene import scene_from_dict

    try:
        side = json.loads((Path(result) / "sidecar.json").read_text())
        data, fid, petsc = side["scene_data"], side["fidelity"]["name"], side["solver"]["spec"]["petsc"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SceneError(f"{result}: not a result folder this version can rerun ({exc!r})") from None
    scene = scene_from_dict(data, source=side.get("scene_toml", ""), path=side.get("scene_file", ""))
    target = Path(out) if out else Path(result).with_name(Path(result).name + "-rerun")
    return run_scene(scene, fid, target, petsc=petsc, **kw)
