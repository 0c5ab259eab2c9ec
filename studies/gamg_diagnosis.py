"""``make scaling``'s diagnosis: which part of the physics keeps GAMG from converging on the
thin-layer scenes (the bending actuator, the cuff chamber), measured.

The iterative path (``[solver] linear = "gamg"``, ``fem/petsc_options.py``) converges on the
homogeneous tube in 80-96 iterations at every size, and not at all on the shipped actuator and
cuff.  Each row here is one tangent solve (``fem.linear_probe``, u = 0, t = 0.05, 2 ranks) of a
variant of the scene that changes one thing:

- the fiber families (the fiber wall's hoop families, the SCL's and the cuff's fabric) removed;
- kappa/mu set in every material (3, 10 or 30; the shipped actuator has 100, the cuff
  kappa = 100 MPa, 118 mu0);
- the multigrid itself: two levels with a near-exact smoother (restricted additive Schwarz,
  overlap 3, LU on each rank's block).  If that still stalls, the coarse space misses the
  low-energy modes, and no smoother fixes it.

Every converged row's energy du . R is checked against MUMPS's on the same variant.  Files:
``results/scaling/gamg_diagnosis.json`` and ``gamg_diagnosis.md``.  ``--quick``: the actuator
at 4 mm, as shipped and in its benign variant (the pipeline's test, about 30 s).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from studies.scaling import probe

CASES: dict[str, tuple[str, list[float]]] = {
    "bending": ("cases/bending/8-10-16_dragon_skin_10_free.toml", [4.0, 2.0]),
    "cuff_chamber": ("cases/cuff/base_cycle.toml", [8.0, 4.0]),
}
# (name, kappa/mu in every material or None for the scene's own, fibers kept, at every size)
VARIANTS: list[tuple[str, float | None, bool, bool]] = [
    ("as shipped", None, True, True),
    ("no fibers", None, False, False),
    ("no fibers, kappa/mu 30", 30.0, False, False),
    ("no fibers, kappa/mu 10", 10.0, False, False),
    ("no fibers, kappa/mu 3", 3.0, False, True),
    ("fibers, kappa/mu 3", 3.0, True, False),
]
# Two multigrid levels, the fine one smoothed by one restricted-additive-Schwarz sweep with an
# LU of each rank's block grown by 3 layers of overlap (FGMRES outside, as the smoother is a
# direct solve of overlapping blocks, not a fixed polynomial).
TWO_LEVEL_ASM = {"pc_mg_levels": "2", "ksp_type": "fgmres", "mg_levels_ksp_type": "richardson",
                 "mg_levels_ksp_max_it": "1", "mg_levels_pc_type": "asm", "mg_levels_pc_asm_overlap": "3",
                 "mg_levels_sub_pc_type": "lu"}
QUICK = {"bending": ("cases/bending/8-10-16_dragon_skin_10_free.toml", [4.0])}
QUICK_VARIANTS = [v for v in VARIANTS if v[0] in ("as shipped", "no fibers, kappa/mu 3")]


def variant_scene(case: str, name: str, kappa_over_mu: float | None, fibers: bool, out: Path) -> str:
    """An overlay of ``case``: every material's fiber families removed unless ``fibers``, and
    every material's volumetric stiffness set to ``kappa_over_mu`` x its mu0 when given."""
    from scenes import load_scene

    if kappa_over_mu is None and fibers:
        return case
    base = Path(case).resolve()
    slug = name.replace(",", "").replace("/", "").replace(" ", "_")
    lines = ["[scene]", f'extends = "{base}"', f'name = "{Path(case).stem}-{slug}"']
    for region in load_scene(base).materials:
        lines.append(f"[materials.{region}]")
        if not fibers:
            lines.append("fibers = []")
        if kappa_over_mu is not None:
            lines += ["kappa_MPa = 0.0", f"kappa_over_mu = {kappa_over_mu:g}"]
    path = out / "scenes" / f"{Path(case).stem}-{slug}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def kappa_over_mu_range(scene: str) -> list[float]:
    """The smallest and largest kappa/mu0 over the scene's materials."""
    from fem.scene import load_scene
    from materials.resolve import resolve_material

    sc = load_scene(scene)
    ratios = [m.vol.kappa_MPa / m.iso.mu0 for m in (resolve_material(n, s) for n, s in sc.materials.items())]
    return [round(min(ratios), 3), round(max(ratios), 3)]


def row(family: str, variant: str, scene: str, h: float, ranks: int, out: Path, petsc: dict | None = None,
        tag: str = "") -> dict:
    """One GAMG probe, and MUMPS's on the same tangent when GAMG converged (the energy check)."""
    g = probe(scene, h, "gamg", ranks, out, petsc=petsc, tag=tag)
    rec = {"family": family, "variant": variant, "mesh_size_mm": h, "scene_file": scene,
           "kappa_over_mu": kappa_over_mu_range(scene), "petsc_extra": petsc or {}}
    if "error" in g:
        return {**rec, "error": g["error"]}
    rec.update({k: g[k] for k in ("dofs", "krylov_iterations", "converged", "residual_rel", "energy_Nmm", "linear_s")})
    if g["converged"]:
        m = probe(scene, h, "mumps", ranks, out)
        if "energy_Nmm" in m:
            rec["energy_diff_vs_mumps_rel"] = abs(g["energy_Nmm"] / m["energy_Nmm"] - 1.0)
    print(json.dumps({k: rec.get(k) for k in ("family", "variant", "dofs", "krylov_iterations", "residual_rel")}),
          flush=True)
    return rec


def diagnose(cases: dict, variants: list, out: Path, ranks: int, two_level: bool = True) -> list[dict]:
    rows = []
    for family, (case, sizes) in cases.items():
        for name, k, fibers, every_size in variants:
            scene = variant_scene(case, name, k, fibers, out)
            for h in sizes if every_size else sizes[:1]:
                rows.append(row(family, name, scene, h, ranks, out))
        if two_level:
            rows.append(row(family, "as shipped, two levels, ASM(3)/LU smoother", case, sizes[0], ranks, out,
                            petsc=TWO_LEVEL_ASM, tag="asm2"))
    return rows


def table(rows: list[dict]) -> str:
    lines = ["# Why GAMG does not converge on the thin-layer scenes (results/scaling)", "",
             "One tangent solve per row (u = 0, t = 0.05), 2 ranks, GMRES to 1e-8 of the true residual, "
             "limit 300.", "",
             "| family | variant | kappa/mu | DOFs | GAMG its | residual | energy vs MUMPS |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        k = r["kappa_over_mu"]
        kk = f"{k[0]:.3g}" if k[0] == k[1] else f"{k[0]:.3g}-{k[1]:.3g}"
        if "error" in r:
            lines.append(f"| {r['family']} | {r['variant']} | {kk} | h {r['mesh_size_mm']:g} | "
                         f"failed: {r['error']} | | |")
            continue
        its = f"{r['krylov_iterations']}" + ("" if r["converged"] else ", not converged")
        e = r.get("energy_diff_vs_mumps_rel")
        lines.append(f"| {r['family']} | {r['variant']} | {kk} | {r['dofs']:,} | {its} | {r['residual_rel']:.1e} | "
                     + (f"{e:.1e} |" if e is not None else "- |"))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.gamg_diagnosis", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/scaling"))
    ap.add_argument("--np", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="the actuator at 4 mm, two variants (the test)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.quick:
        rows = diagnose(QUICK, QUICK_VARIANTS, args.out, args.np, two_level=False)
    else:
        rows = diagnose(CASES, VARIANTS, args.out, args.np)
    (args.out / "gamg_diagnosis.json").write_text(json.dumps(rows, indent=1))
    (args.out / "gamg_diagnosis.md").write_text(table(rows))
    failed = [r for r in rows if "error" in r]
    for r in failed:
        print(f"error: {r['family']} {r['variant']} at {r['mesh_size_mm']} mm: {r['error']}", file=sys.stderr)
    print(f"wrote {args.out}/gamg_diagnosis.json, gamg_diagnosis.md")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
