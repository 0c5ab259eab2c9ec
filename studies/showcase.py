"""``python -m studies.scaling --showcase [tube|cuff]``: one large run of an iterative path to its
final load, measured (the scale-out record's showcase), with its record in ``results/scaling/``.

- ``tube``: the neo-Hookean tube at 0.21 mm (1,039,089 P2 DOFs) with GAMG, about 80 min on 2 ranks;
  ``showcase.json``.
- ``cuff``: one cuff chamber at 1.2 mm in plane (226,053 P2 DOFs) with BDDC, the cycle's inflation to
  its 120 mmHg peak; ``showcase_cuff.json``.
- ``cuff_large``: the same at 0.8 mm (506,085 P2 DOFs; 2.4 h and 17.7 GiB on 2 ranks, measured),
  the largest cuff chamber whose run fits this machine: at 0.6 mm (868,941 DOFs) one tangent took
  15.7 GiB, but the run was killed for memory (22.5 GiB) in its first step; ``showcase_cuff_large.json``.

Every showcase runs with ``--checkpoint``: one cut off (a signal, a lost session) resumes from its
last converged step when the same command is given again.

Each is an overlay of a shipped scene (``showcase_scene``: the solver, the fast preset's mesh size,
the end), run by ``python -m fem run`` as a user would; the record holds the sidecar's figures.
"""

from __future__ import annotations

import json
from pathlib import Path

from fem.launch import failure_line, run_fem

SHOWCASE_MESH_MM = 0.21  # the tube at 1,039,089 P2 DOFs: the largest run of the iterative path here
# The thin-layer showcase: one cuff chamber at 1.2 mm in plane (226,053 P2 DOFs; the cuff paper
# meshed at 1 mm), BDDC on one subdomain per rank, the cycle's inflation to its 120 mmHg peak.
CUFF_SHOWCASE_MESH_MM = 1.2
CUFF_LARGE_MESH_MM = 0.8  # 506,085 P2 DOFs: 0.6 mm (868,941) ran out of the machine's 24 GiB (module docstring)
CUFF_STOP = '[[stop]]\nqoi = "pressure_mmHg"\nabove = 119.999\n'
SHOWCASES = {
    "tube": ("tube_gamg_showcase", "cases/tube_neohooke.toml", "gamg", SHOWCASE_MESH_MM, ""),
    "cuff": ("cuff_bddc_showcase", "cases/cuff/base_cycle.toml", "bddc", CUFF_SHOWCASE_MESH_MM, CUFF_STOP),
    "cuff_large": ("cuff_bddc_showcase_large", "cases/cuff/base_cycle.toml", "bddc", CUFF_LARGE_MESH_MM, CUFF_STOP),
}


def showcase_scene(out: Path, which: str) -> Path:
    """The overlay of showcase ``which``, written under ``out/scenes``."""
    name, base, linear, h, extra = SHOWCASES[which]
    scene = out / "scenes" / f"{name}.toml"
    scene.parent.mkdir(parents=True, exist_ok=True)
    scene.write_text(f'[scene]\nextends = "{Path(base).resolve()}"\nname = "{name}"\n[solver]\nlinear = "{linear}"\n'
                     f'[fidelity.fast]\nmesh_size_mm = {h}\n' + extra)
    return scene


def showcase(out: Path, ranks: int, which: str = "tube") -> dict:
    """A large run of an iterative path to its final load (``--showcase``): the tube with GAMG
    (about 80 min on 2 ranks), or the cuff chamber with BDDC to 120 mmHg; its sidecar's figures in
    ``showcase.json`` (``showcase_cuff.json``)."""
    scene = showcase_scene(out, which)
    stem = "showcase" if which == "tube" else f"showcase_{which}"  # the tube's keeps its earlier name
    run = out / stem
    proc = run_fem("run", str(scene), "--out", str(run), "--no-render", "--checkpoint", ranks=ranks)
    if proc.returncode != 0:
        return {"error": failure_line(proc.stderr)}
    rec = showcase_record(run)
    (out / f"{stem}.json").write_text(json.dumps(rec, indent=1))
    return rec


def showcase_record(run: Path) -> dict:
    """What showcase.json holds of a finished run folder."""
    side = json.loads((run / "sidecar.json").read_text())
    steps = json.loads((run / "history.json").read_text())["steps"]
    rec = {"scene": side["scene"], "dofs": side["mesh"]["dofs"], "cells": side["mesh"]["cells"],
           "ranks": side["ranks"], "status": side["status"], "wall_s": side["wall_s"], "memory": side["memory"],
           "steps": len(steps), "failed_steps": side["failed_steps"],
           "newton_iterations": side["newton_iterations_total"],
           "krylov_iterations": sum(s["linear_iterations"] for s in steps),
           "error_rel_vs_radial": side.get("error_rel_max"), "final_step": steps[-1] if steps else {},
           "assemble_s": round(sum(s["assemble_s"] for s in steps), 1),
           "linear_solve_s": round(sum(s["linear_solve_s"] for s in steps), 1),
           "folder": str(run)}
    return rec
