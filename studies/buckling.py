"""``make buckling``: lateral buckling of the block-force actuators (docs/stability.md).

Runs ``studies/specs/buckling.toml``: the six profile x silicone block-force cases on their half
model, the tangent's eigenvalues followed for the symmetric modes (as meshed) and for the modes
antisymmetric about the bending plane (``[solver] stability_antisymmetric_bc``).  Where the
antisymmetric eigenvalue crosses zero the perfect actuator bifurcates sideways: that is the
predicted lateral-buckling pressure, with the block force and tip angle there.  Writes
``results/buckling/summary.json``.

``--full`` then continues past the bifurcation on the full model (no symmetry plane, about 9x
the cost; ``full_model_block.toml``), its geometry seeded with the half model's critical mode
mirrored to the whole body (``[imperfection]``, amplitude ``SEED_MM``), and applies the
experiments' criterion: buckled once the lateral span exceeds 1.5 x 16 mm = 24 mm.  Those runs
go to ``results/buckling/full`` with a picture of the buckled state; ``--only LABEL`` limits
them to some configurations.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from .runner import result_dir, run_many
from .sweep import derived_scene, load_spec, run_sweep, value_at

SPECS = Path(__file__).with_name("specs")
SEED_MM = 0.05  # the seeded mode's largest nodal shift: L / 1200 of the 60 mm bending segment
SPAN_MM = 24.0  # 1.5 x the 16 mm width


def _folder(out: Path, rec: dict[str, Any]) -> Path:
    """The folder a run's record names (``studies.runner.written_folder``); a record of an older
    summary without one: the result kept for its scene."""
    return Path(rec["folder"]) if rec.get("folder") else result_dir(out / "runs" / Path(rec["scene"]).stem)


def _sidecar(out: Path, rec: dict[str, Any]) -> tuple[Path, dict[str, Any]]:
    """A run's result folder and its sidecar ({} if the run left none)."""
    folder = _folder(out, rec)
    f = folder / "sidecar.json"
    return folder, json.loads(f.read_text()) if f.exists() else {}


def summarize(sweep: dict[str, Any], out: Path) -> list[dict[str, Any]]:
    """One row per configuration of the half-model sweep, from its summary and run folders."""
    rows = []
    for d in sweep["designs"]:
        run = d["runs"]["block"]
        folder, side = _sidecar(out, run)
        st = side.get("stability") or {}
        rows.append({"configuration": d["base"], "scene": run["scene"], "folder": str(folder),
                     "buckling_pressure_kPa": d.get("p_bifurcation_kPa"),
                     "block_force_at_buckling_N": d.get("F_bifurcation_N"),
                     "tip_angle_at_buckling_deg": d.get("angle_bifurcation_deg"),
                     "block_force_max_N": d.get("F_max_N"), "end_pressure_kPa": d.get("p_end_kPa"),
                     "status": run["status"], "message": run["message"], "wall_s": run["wall_s"],
                     "dofs": run["dofs"], "newton_iterations": run["newton_iterations"],
                     "symmetric_critical_points": st.get("critical_points", []),
                     "antisymmetric_critical_points": (st.get("antisymmetric") or {}).get("critical_points", [])})
    return rows


def seeded_scene(case: Path, mode: Path, folder: Path, label: str) -> Path:
    """The full-model scene of a configuration, seeded with its half model's critical mode."""
    path = folder / f"{label}_full_seeded.toml"
    body = (f"[imperfection]\nmode = \"{os.path.relpath(mode, folder)}\"\namplitude_mm = {SEED_MM}\n"
            "mirror = \"z\"\nparity = \"antisymmetric\"\n")
    return derived_scene(path, [case, SPECS / "full_model_block.toml"], body,
                         f"studies.buckling: {label} on the full model, seeded with its lateral mode")


def full_row(rec: dict[str, Any], out: Path) -> dict[str, Any]:
    """What a seeded full-model run says: the span criterion's pressure and force, its end."""
    h = rec.get("history", [])
    folder, side = _sidecar(out, rec)
    return {"buckling_pressure_kPa": value_at(h, "span_z_mm", SPAN_MM, "pressure_kPa") if h else None,
            "block_force_at_buckling_N": value_at(h, "span_z_mm", SPAN_MM, "block_force_N") if h else None,
            "block_force_max_N": max((r["block_force_N"] for r in h), default=None),
            "end_pressure_kPa": h[-1]["pressure_kPa"] if h else None,
            "lateral_tip_at_end_mm": h[-1]["tip_lateral_mm"] if h else None,
            "status": rec.get("status", rec.get("error")), "message": rec.get("message", ""),
            "wall_s": rec.get("wall_s"), "dofs": rec.get("dofs"), "seed_mm": SEED_MM,
            "critical_points": (side.get("stability") or {}).get("critical_points", []),
            "picture": str(folder / "deformed.png") if side else None}


def run_full(spec: Any, rows: list[dict[str, Any]], out: Path, workers: int, only: set[str]) -> None:
    """The seeded full-model runs of the configurations with a lateral mode; each row gets
    ``full_model``."""
    jobs, which = [], []
    for r in rows:
        modes = [c["mode_file"] for c in r["antisymmetric_critical_points"] if c.get("mode_file")]
        if not modes or (only and r["configuration"] not in only):
            continue
        half_run = Path(r["folder"])
        mode = (half_run / modes[0]).with_suffix(".npz")
        scene = seeded_scene(spec.bases[r["configuration"]]["block"], mode, out / "full" / "scenes",
                             r["configuration"])
        jobs.append((scene, out / "full" / "runs" / scene.stem, spec.fidelity))
        which.append(r)
    for r, rec in zip(which, run_many(jobs, workers=workers, fields=False, render=True)):
        r["full_model"] = full_row(rec, out / "full")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.buckling", description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="continue past the bifurcation on the seeded full model")
    ap.add_argument("--only", default="", help="with --full: comma-separated configuration labels")
    ap.add_argument("--spec", type=Path, default=SPECS / "buckling.toml")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/buckling"))
    args = ap.parse_args(argv)
    spec = load_spec(args.spec)
    sweep, _ = run_sweep(spec, args.out, args.workers)
    rows = summarize(sweep, args.out)
    if args.full:
        run_full(spec, rows, args.out, args.workers, {s for s in args.only.split(",") if s})
    (args.out / "summary.json").write_text(json.dumps({
        "criterion": "the half model's lowest tangent eigenvalue of the modes antisymmetric about the bending plane "
                     "crosses zero (the perfect actuator's lateral bifurcation)",
        "full_model_criterion": f"seeded full model ({SEED_MM} mm x the mirrored mode): lateral span > {SPAN_MM} mm",
        "fidelity": sweep["fidelity"], "configurations": rows}, indent=1))
    for r in rows:
        p = r["buckling_pressure_kPa"]
        print(f"{r['configuration']}: " + (f"bifurcates sideways at {p:.4g} kPa" if p is not None else "no bifurcation")
              + f"; run {r['status']} at {r['end_pressure_kPa']} kPa"
              + (f"; full model: span > {SPAN_MM} mm at {r['full_model']['buckling_pressure_kPa']} kPa"
                 if "full_model" in r else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
