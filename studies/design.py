"""``make design``: the fiber-wall placement as a design variable (docs/design.md).

Runs the sweep of ``studies/specs/fiber_wall.toml`` (``studies.sweep``: wf from the smallest to
the largest placement the layers allow, channels wc = 8 and 6 mm, three silicones; free bending
and block force per design), then for each design:

    p90, p180 (kPa)          free run, where the tip angle reaches 90 / 180 deg
    V90, V180 (mL)           the cavity's volume there (the cavity_volume QoI, whole actuator)
    air180 (mL at 1 atm)     the air the actuator takes from atmosphere to reach 180 deg,
                             isothermal ideal gas: (1 + p180 / p_atm) V180 - V0
    strain180 (-)            the largest principal nominal strain of the silicone at 180 deg
    F_ref, F180 (N)          block force at the silicone's reference pressure, and at the
                             design's own p180 if the block run reaches it
    Sun / Polygerinos        the beam models' p90, p180 and block force for the same scene files

and the design answers: per silicone, the designs no other design beats in both block force and
air (the Pareto front of F180 against air180), the placement with the most force per mL of air,
and the placements where the Sun model's p180 stays within 10 % of the FEM's.

The force-per-air choice is subject to lateral buckling: a design qualifies if, under block
force, its actuator stays stable to 1.2 x its operating pressure p180.  Per silicone the designs
are tried in order of force per mL (``lateral_check``): each one's block scene on the half model
with the tangent's antisymmetric modes followed (``half_model_lateral.toml``), ramped to
1.25 x p180; its stability limit is the first zero of an eigenvalue (antisymmetric: lateral
buckling; symmetric: the limit point), or the ramp's end if it has none.  The first design that
qualifies is the answer; where none does, every design of that silicone has been checked
(a check costs about a third of the design's block run).

Writes ``results/design/summary.json``, ``summary.md``, ``front.png``, ``analytic_vs_fem.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from scenes import ANTISYMMETRIC_EIGENVALUE_COLUMN, EIGENVALUE_COLUMN

from .runner import run_many
from .sweep import derived_scene, load_spec, run_sweep, value_at
from .validation import analytic as beam_models

SPEC = Path(__file__).with_name("specs") / "fiber_wall.toml"
LATERAL = Path(__file__).with_name("specs") / "half_model_lateral.toml"
P_ATM_KPA = 101.325
VALID_REL = 0.10  # the analytic model "holds" where its p180 is within 10 % of the FEM's
BUCKLING_MARGIN = 1.2  # a design must stay stable under block force to this x its p180


def analytic(scene: Path) -> dict[str, float | None]:
    """The beam models' p90 and p180 (``studies.validation.analytic``), flat and None where a
    model does not reach the angle."""
    out: dict[str, float | None] = {}
    for name, ps in beam_models(scene).items():
        for key, p in ps.items():
            out[f"{name}_{key}"] = p if p is not None and math.isfinite(p) else None
    return out


def evaluate(summary: dict[str, Any], records: dict[tuple[str, str, str], dict]) -> list[dict[str, Any]]:
    """The per-design numbers above, from the sweep summary and the runs' histories."""
    rows = []
    for d in summary["designs"]:
        free = records[(d["base"], "free", d["design"])].get("history", [])
        block = records[(d["base"], "block", d["design"])].get("history", [])
        row = {k: d[k] for k in ("base", "design", "wc_mm", "wf_mm")}
        row.update({k: d.get(k) for k in ("p90_kPa", "p180_kPa", "F_ref_N", "F_max_N", "strain_max_180")})
        row["status_free"], row["status_block"] = d["runs"]["free"]["status"], d["runs"]["block"]["status"]
        V0 = free[0]["cavity_volume_mm3"] if free else None  # first converged step: at a few kPa
        row["V90_mL"] = None if d.get("V90_mm3") is None else d["V90_mm3"] / 1e3
        row["V180_mL"] = None if d.get("V180_mm3") is None else d["V180_mm3"] / 1e3
        if row["p180_kPa"] is not None and row["V180_mL"] is not None and V0 is not None:
            row["air180_mL"] = (1.0 + row["p180_kPa"] / P_ATM_KPA) * row["V180_mL"] - V0 / 1e3
        else:
            row["air180_mL"] = None
        row["F180_N"] = value_at(block, "pressure_kPa", row["p180_kPa"], "block_force_N") \
            if block and row["p180_kPa"] is not None else None
        row["force_per_air_N_per_mL"] = row["F180_N"] / row["air180_mL"] \
            if row["F180_N"] is not None and row["air180_mL"] else None
        row.update(analytic(Path(d["runs"]["free"]["scene"])))
        if row["p180_kPa"] and row.get("sun_p180_kPa"):
            row["sun_vs_fem_p180_rel"] = row["sun_p180_kPa"] / row["p180_kPa"] - 1.0
        rows.append(row)
    return rows


def pareto(rows: list[dict[str, Any]]) -> list[str]:
    """Designs not dominated in (more F180, less air180)."""
    ok = [r for r in rows if r["F180_N"] is not None and r["air180_mL"] is not None]
    front = [r for r in ok if not any(o["F180_N"] >= r["F180_N"] and o["air180_mL"] <= r["air180_mL"]
                                      and (o["F180_N"], o["air180_mL"]) != (r["F180_N"], r["air180_mL"]) for o in ok)]
    return [r["design"] for r in sorted(front, key=lambda r: r["air180_mL"])]


def lateral_scene(block_scene: Path, p180_kPa: float, folder: Path) -> Path:
    """The scene of a design's lateral-buckling check: its block scene, the half model's
    antisymmetric modes followed (``half_model_lateral.toml``), ramped to 1.25 x p180."""
    body = f"[[pressure]]\nsurfaces = [\"cavity\"]\nunit = \"kPa\"\npath = [[0.0, 0.0], [1.0, {1.25 * p180_kPa:.6g}]]\n"
    return derived_scene(folder / f"{block_scene.stem}_lateral.toml", [block_scene, LATERAL], body,
                         f"studies.design: the lateral-buckling check of {block_scene.name}")


def stability_limit(rec: dict[str, Any], p180_kPa: float) -> dict[str, Any]:
    """Where a lateral check's actuator stops being stable: the first zero of the antisymmetric
    (lateral buckling) or symmetric (limit point) tangent eigenvalue, else the ramp's end."""
    h = rec.get("history", [])
    p_lat = value_at(h, ANTISYMMETRIC_EIGENVALUE_COLUMN, 0.0, "pressure_kPa") if h else None
    p_sym = value_at(h, EIGENVALUE_COLUMN, 0.0, "pressure_kPa") if h else None
    p_end = h[-1]["pressure_kPa"] if h else None
    limits = [p for p in (p_lat, p_sym) if p is not None]
    stable_to = min(limits) if limits else p_end
    why = ("lateral buckling" if limits and stable_to == p_lat else "limit point" if limits
           else "the ramp's end (1.25 x p180)" if rec.get("status") in ("completed", "stopped")
           else f"the run's end ({rec.get('status', rec.get('error'))}: {rec.get('message', '')})")
    return {"lateral_buckling_kPa": p_lat, "limit_point_kPa": p_sym, "stable_to_kPa": stable_to, "limited_by": why,
            "qualifies": stable_to is not None and stable_to >= BUCKLING_MARGIN * p180_kPa,
            "wall_s": rec.get("wall_s"), "scene": rec.get("scene")}


def lateral_check(rows: list[dict[str, Any]], records: dict, out: Path, workers: int, fidelity: str) -> None:
    """Per silicone, the designs in order of force per mL until one stays stable to 1.2 x its
    p180 under block force; each tried row gets ``lateral``."""
    queues = {b: sorted((r for r in rows if r["base"] == b and r["force_per_air_N_per_mL"] is not None),
                        key=lambda r: -r["force_per_air_N_per_mL"])
              for b in sorted({r["base"] for r in rows})}
    while any(queues.values()):
        batch = [q.pop(0) for q in queues.values() if q]
        jobs = []
        for r in batch:
            block = Path(records[(r["base"], "block", r["design"])]["scene"])
            scene = lateral_scene(block, r["p180_kPa"], out / "lateral" / "scenes")
            jobs.append((scene, out / "lateral" / "runs" / scene.stem, fidelity))
        for r, rec in zip(batch, run_many(jobs, workers=workers, fields=False)):
            r["lateral"] = stability_limit(rec, r["p180_kPa"])
            if r["lateral"]["qualifies"]:
                queues[r["base"]] = []


def answers(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for base in sorted({r["base"] for r in rows}):
        mine = [r for r in rows if r["base"] == base]
        scored = [r for r in mine if r["force_per_air_N_per_mL"] is not None]
        best = max(scored, key=lambda r: r["force_per_air_N_per_mL"]) if scored else None
        ok = [r for r in scored if (r.get("lateral") or {}).get("qualifies")]
        best_stable = max(ok, key=lambda r: r["force_per_air_N_per_mL"]) if ok else None
        valid = {}
        for wc in sorted({r["wc_mm"] for r in mine}):
            within = [r["wf_mm"] for r in mine if r["wc_mm"] == wc and r.get("sun_vs_fem_p180_rel") is not None
                      and abs(r["sun_vs_fem_p180_rel"]) <= VALID_REL]
            compared = [r["wf_mm"] for r in mine if r["wc_mm"] == wc and r.get("sun_vs_fem_p180_rel") is not None]
            valid[f"wc{wc:g}"] = {"wf_mm_within_10pct": within, "wf_mm_compared": compared}
        def pick(r: dict[str, Any] | None) -> dict[str, Any] | None:
            return None if r is None else {"design": r["design"], "N_per_mL": r["force_per_air_N_per_mL"],
                                           "F180_N": r["F180_N"], "air180_mL": r["air180_mL"],
                                           "p180_kPa": r["p180_kPa"], "lateral": r.get("lateral")}
        out[base] = {"pareto_front": pareto(mine),
                     "best_force_per_air": pick(best_stable),
                     "best_force_per_air_unconstrained": pick(best),
                     "buckling_constraint": f"stable under block force to {BUCKLING_MARGIN} x p180 (lateral "
                                            "buckling and limit points; designs tried best force per mL first, "
                                            "until one qualifies)",
                     "rejected_by_buckling": [r["design"] for r in mine
                                              if (r.get("lateral") or {}).get("qualifies") is False],
                     "sun_within_10pct_of_fem": valid}
    return out


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    for ax in fig.axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def figures(rows: list[dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bases = sorted({r["base"] for r in rows})
    fig, axes = plt.subplots(1, len(bases), figsize=(5 * len(bases), 4.2), squeeze=False)
    for ax, base in zip(axes[0], bases):
        for wc, marker in ((8.0, "o"), (6.0, "s")):
            pts = [r for r in rows if r["base"] == base and r["wc_mm"] == wc and r["F180_N"] is not None
                   and r["air180_mL"] is not None]
            sc = ax.scatter([r["air180_mL"] for r in pts], [r["F180_N"] for r in pts], c=[r["wf_mm"] for r in pts],
                            marker=marker, cmap="viridis", label=f"wc = {wc:g} mm")
            for r in pts:
                ax.annotate(f"{r['wf_mm']:g}", (r["air180_mL"], r["F180_N"]), fontsize=7)
        front = [r for r in rows if r["base"] == base and r["design"] in pareto([x for x in rows if x["base"] == base])]
        front.sort(key=lambda r: r["air180_mL"])
        ax.plot([r["air180_mL"] for r in front], [r["F180_N"] for r in front], "k--", lw=1, label="Pareto front")
        ax.set_xlabel("air to reach 180 deg [mL at 1 atm]")
        ax.set_ylabel("block force at p180 [N]")
        ax.set_title(base)
        ax.legend(fontsize=7)
        if pts:
            fig.colorbar(sc, ax=ax, label="wf [mm]")
    _save(fig, out / "front.png")
    fig, axes = plt.subplots(1, len(bases), figsize=(5 * len(bases), 4.2), squeeze=False)
    for ax, base in zip(axes[0], bases):
        for wc, style in ((8.0, "-"), (6.0, "--")):
            mine = sorted((r for r in rows if r["base"] == base and r["wc_mm"] == wc), key=lambda r: r["wf_mm"])
            for key, colour, label in (("p180_kPa", "k", "FEM"), ("sun_p180_kPa", "C0", "Sun 2022"),
                                       ("polygerinos_p180_kPa", "C1", "Polygerinos 2015")):
                pts = [(r["wf_mm"], r[key]) for r in mine if r.get(key) is not None]
                if pts:
                    ax.plot(*zip(*pts), style, color=colour, marker=".", label=f"{label}, wc = {wc:g} mm")
        ax.set_xlabel("fiber wall wf [mm]")
        ax.set_ylabel("p180 [kPa]")
        ax.set_title(base)
        ax.legend(fontsize=6)
    _save(fig, out / "analytic_vs_fem.png")


def summary_md(rows: list[dict[str, Any]], ans: dict[str, Any], sweep: dict[str, Any]) -> str:
    def f(v: Any, nd: int = 1) -> str:
        return "-" if v is None else f"{v:.{nd}f}"

    def stable(lat: dict[str, Any] | None) -> str:
        return "not checked" if lat is None else f"{f(lat['stable_to_kPa'])} ({lat['limited_by']})"

    md = [f"# Fiber-wall design sweep ({sweep['fidelity']}; {sweep['runs']} runs, "
          f"{sweep['wall_s_total'] / 3600:.2f} h of run time)", "",
          "| silicone | wc | wf | p90 | p180 | V180 mL | air180 mL | strain180 | F_ref N | F180 N | N/mL | "
          "Sun p180 | Sun vs FEM | stable to kPa (block) |", "| --- " * 14 + "|"]
    for r in rows:
        rel = r.get("sun_vs_fem_p180_rel")
        md.append(f"| {r['base']} | {r['wc_mm']:g} | {r['wf_mm']:g} | {f(r['p90_kPa'])} | {f(r['p180_kPa'])} | "
                  f"{f(r['V180_mL'], 2)} | {f(r['air180_mL'], 2)} | {f(r['strain_max_180'], 3)} | "
                  f"{f(r['F_ref_N'], 3)} | {f(r['F180_N'], 3)} | {f(r['force_per_air_N_per_mL'], 3)} | "
                  f"{f(r.get('sun_p180_kPa'))} | "
                  f"{'-' if rel is None else f'{100 * rel:+.1f} %'} | {stable(r.get('lateral'))} |")
    md += ["", "## Answers", "", "```json", json.dumps(ans, indent=1), "```"]
    return "\n".join(md) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.design", description=__doc__.splitlines()[0])
    ap.add_argument("--spec", type=Path, default=SPEC)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/design"))
    args = ap.parse_args(argv)
    spec = load_spec(args.spec)
    sweep, records = run_sweep(spec, args.out, args.workers)
    rows = evaluate(sweep, records)
    lateral_check(rows, records, args.out, args.workers, spec.fidelity)
    ans = answers(rows)
    (args.out / "summary.json").write_text(json.dumps({"sweep": {k: v for k, v in sweep.items() if k != "designs"},
                                                       "designs": rows, "answers": ans}, indent=1))
    (args.out / "summary.md").write_text(summary_md(rows, ans, sweep))
    figures(rows, args.out)
    print((args.out / "summary.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
