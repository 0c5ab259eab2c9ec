"""What a run records about itself, beside its result: the history table and its units, the
errors against a scene's exact (radial) reference, the materials' and the viscous
regularization's records, and the ranks' peak memory.  ``fem.run`` writes them."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from mpi4py import MPI

from scenes import NEGATIVE_COUNT_COLUMNS, PRESSURE_UNITS_TO_MPA, Scene

from .radial import radial_inflation, radial_pressure, reference_radius


def history_rows(scene: Scene, steps: list, p_history: list[list[float]]) -> list[dict[str, Any]]:
    """One row per converged step (``fem.stepping.StepRecord``): the load, each pressure in its
    own unit, the added volumes, the solver's counts and times, the QoIs."""
    rows = []
    for k, s in enumerate(steps):
        rows.append({"step": s.step, "t": s.t, "dt": s.dt,
                     **{f"p{i}_{p.unit}": p_history[k][i] / PRESSURE_UNITS_TO_MPA[p.unit]
                        for i, p in enumerate(scene.pressures)},
                     **{f"added_volume{i}_mL": p.added_volume_mm3(s.t) / 1e3
                        for i, p in enumerate(scene.pressures) if p.control == "volume"},
                     "newton_iterations": s.newton_iterations, "linear_iterations": s.linear_iterations,
                     "residual_norm_N": s.residual_norm,
                     "min_detF": s.min_detF, "wall_s": s.wall_s, "assemble_s": s.assemble_s,
                     "linear_solve_s": s.solve_s, **s.values})
    return rows


def history_units(scene: Scene, eigenvalue_columns: list[str], stabilized: bool) -> dict[str, str]:
    """The unit of every history column (``history_rows``, the stability monitors' columns and
    the viscous regularization's)."""
    return {"t": "-", "dt": "-", "residual_norm_N": "N", "wall_s": "s", "assemble_s": "s",
            "linear_solve_s": "s", **{f"p{i}_{p.unit}": p.unit for i, p in enumerate(scene.pressures)},
            **{f"added_volume{i}_mL": "mL" for i, p in enumerate(scene.pressures) if p.control == "volume"},
            **{q.name: q.unit or unit_from_name(q.name) for q in scene.qois},
            **{column: "MPa/mm^2" for column in eigenvalue_columns},
            **{NEGATIVE_COUNT_COLUMNS[column]: "-" for column in eigenvalue_columns},
            **({"stabilization_viscosity_MPa_s": "MPa s", "stabilization_force_ratio": "-",
                "stabilization_dissipated_mJ": "mJ"} if stabilized else {})}


def compare_with_reference(scene: Scene, materials: dict[str, Any], mech: Any, rows: list[dict[str, Any]],
                           units: dict[str, str], p_history: list[list[float]], arc: bool) -> float | None:
    """Add the exact radial solution (``scene.reference``) and the error to every row (and their
    units to ``units``); return the largest error, None without rows.

    * Pressure given: the exact inner radius at each step's pressure, error relative to it.
    * Volume control, or arc length (which may pass the pressure maximum): the exact pressure at
      the step's radius (the one that encloses the prescribed volume, or the FEM's own), error
      relative to the largest pressure of the run."""
    ref = scene.reference
    if ref is None or not rows:
        return None
    mat = materials[next(iter(materials))]
    shape = "tube" if ref.kind == "radial_tube" else "sphere"
    A, B = scene.geometry["inner_radius_mm"], scene.geometry["outer_radius_mm"]
    vc = mech.volume_control
    if vc is None and not arc:
        exact = radial_inflation(mat, A, B, [ps[0] for ps in p_history], shape, ref.n_elements)
        for r, e in zip(rows, exact):
            ok = math.isfinite(e)  # no exact state above the exact pressure maximum
            r[f"reference_{ref.qoi}"] = float(e) if ok else None
            r["error_rel"] = abs(r[ref.qoi] - e) / abs(e) if ok else None
        units[f"reference_{ref.qoi}"] = units.get(ref.qoi, "")
    else:
        radii = ([r[ref.qoi] for r in rows] if arc else
                 [reference_radius(shape, vc.spec, vc.V0_mm3, r["t"], A) for r in rows])
        exact = radial_pressure(mat, A, B, radii, shape, ref.n_elements)
        p_max = max(abs(e) for e in exact)
        for r, ps, e, ra in zip(rows, p_history, exact, radii):
            r["reference_inner_radius_mm"] = ra
            r["reference_pressure_MPa"] = float(e)
            r["error_rel"] = abs(ps[0] - e) / p_max
        units.update(reference_inner_radius_mm="mm", reference_pressure_MPa="MPa")
    return max((r["error_rel"] for r in rows if r["error_rel"] is not None), default=None)


def peak_memory(comm: MPI.Comm, dofs: int) -> dict[str, float]:
    """The peak resident set size of the ranks so far (MiB): the largest rank and the sum, and
    the sum per DOF (KiB), which is what a bigger mesh or more nodes scales."""
    import resource

    mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB
    biggest, total = comm.allreduce(mib, op=MPI.MAX), comm.allreduce(mib, op=MPI.SUM)
    return {"peak_rss_MiB_max_rank": round(biggest, 1), "peak_rss_MiB_sum": round(total, 1),
            "peak_rss_KiB_per_dof": round(1024.0 * total / max(dofs, 1), 3)}


def unit_from_name(name: str) -> str:
    """A QoI's unit from its name's suffix (``tip_angle_deg`` -> deg), '' if it has none."""
    for suffix in ("mm", "mm3", "kPa", "MPa", "deg", "N", "mL", "mmHg"):
        if name.endswith("_" + suffix):
            return suffix
    return ""


def material_record(m: Any) -> dict[str, Any]:
    """A resolved material as the sidecar records it: law, parameters, fibers, Drucker ranges."""
    rec: dict[str, Any] = {"law": type(m.iso).__name__, "params": dataclasses.asdict(m.iso),
                           "mu0_MPa": m.iso.mu0, "kappa_MPa": m.vol.kappa_MPa,
                           "fibers": [{"E_MPa": f.E_MPa, **dataclasses.asdict(s)} for f, s in m.fibers],
                           "density_kg_m3": m.density_kg_m3, "drucker_unstable_in": m.stability.summary()}
    if hasattr(m.iso, "coeffs"):
        rec["energy_series"] = {"coeffs_MPa": list(m.iso.coeffs), "exponents": list(m.iso.exponents),
                                "fit_error_rel": m.iso.fit_error}
    return rec


def viscous_record(mech: Any, steps: list) -> dict[str, Any] | None:
    """What the viscous regularization did on the path (None when the scene has none): where it
    was on, the largest share of the load it carried, and that share at the last state."""
    if mech.stabilization is None:
        return None
    on = [s for s in steps if s.values.get("stabilization_viscosity_MPa_s", 0.0) > 0.0]
    ratios = [s.values.get("stabilization_force_ratio", 0.0) for s in steps]
    return {"eta0_MPa_s": mech.stabilization.eta0, "steps_with_viscosity": len(on),
            "t_first": on[0].t if on else None, "t_last": on[-1].t if on else None,
            "max_force_ratio": max(ratios, default=0.0), "last_force_ratio": ratios[-1] if ratios else 0.0,
            "dissipated_mJ": mech.stabilization.dissipated_mJ}
