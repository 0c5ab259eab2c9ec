"""``make buckling``: lateral buckling of the block-force actuators (docs/stability.md).

Runs ``studies/specs/buckling.toml`` (the six profile x silicone block-force cases on the full
model, the tangent's eigenvalues followed, the lateral span measured) and writes
``results/buckling/summary.json``: per configuration the predicted buckling pressure (where the
lateral span first exceeds 1.5 x the 16 mm width, the experiments' criterion), the block force
there, the largest block force, where and why the run ended, its critical points and its picture
of the last (buckled) state.  A configuration whose span never reaches 24 mm has no buckling
pressure (None) and says where its run ended.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from .runner import result_dir
from .sweep import load_spec, run_sweep

SPEC = Path(__file__).with_name("specs") / "buckling.toml"


def summarize(sweep: dict[str, Any], out: Path) -> list[dict[str, Any]]:
    """One row per configuration from the sweep's summary and its run folders."""
    rows = []
    for d in sweep["designs"]:
        run = d["runs"]["block"]
        side_file = result_dir(out / "runs" / Path(run["scene"]).stem) / "sidecar.json"
        side = json.loads(side_file.read_text()) if side_file.exists() else {}
        rows.append({"configuration": d["base"], "buckling_pressure_kPa": d.get("p_buckle_kPa"),
                     "block_force_at_buckling_N": d.get("F_buckle_N"), "block_force_max_N": d.get("F_max_N"),
                     "end_pressure_kPa": d.get("p_end_kPa"), "lateral_tip_at_end_mm": d.get("lateral_end_mm"),
                     "status": run["status"], "message": run["message"], "wall_s": run["wall_s"],
                     "dofs": run["dofs"], "newton_iterations": run["newton_iterations"],
                     "critical_points": (side.get("stability") or {}).get("critical_points", []),
                     "picture": str(side_file.parent / "deformed.png") if side else None})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.buckling", description=__doc__.splitlines()[0])
    ap.add_argument("--spec", type=Path, default=SPEC)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/buckling"))
    args = ap.parse_args(argv)
    sweep, _ = run_sweep(load_spec(args.spec), args.out, args.workers)
    rows = summarize(sweep, args.out)
    (args.out / "summary.json").write_text(json.dumps({"criterion": "lateral span > 1.5 x 16 mm = 24 mm",
                                                       "fidelity": sweep["fidelity"], "configurations": rows},
                                                      indent=1))
    for r in rows:
        p = r["buckling_pressure_kPa"]
        print(f"{r['configuration']}: " + (f"buckles at {p:.4g} kPa" if p is not None else "no buckling")
              + f"; run {r['status']} at {r['end_pressure_kPa']} kPa")
    return 0


if __name__ == "__main__":
    sys.exit(main())
