"""The cuff's two layer assumptions, measured (``make cuff``; docs/cuff.md).

* **Top-layer thickness.** The paper (Bakeri et al. 2023) states 1 mm side walls and a 3 mm
  bottom layer, not the top (inflatable) layer; the scenes default it to the stated wall
  thickness, 1 mm.  ``studies/specs/cuff_top_layer.toml`` sweeps it over 0.5-2 mm for the
  clamped and the periodic chamber, Sylgard 184 and A15, to 120 mmHg.
* **Base fabric.** The shipped scenes make the polyester mesh in the base tension-only (as the
  bending actuator's strain-limiting layer); ``studies/specs/cuff_fabric.toml`` runs the same
  chambers at 1 mm with the fabric carrying compression as well (the former model).

Writes ``results/cuff/layers.json`` (per chamber and silicone: the deformation against
thickness, a power-law fit w ~ t^-n over the range, the fabric's effect), ``layers.md`` (the
tables of docs/cuff.md) and ``top_layer.png``; the runs live in ``results/cuff_top_layer/`` and
``results/cuff_fabric/`` (``studies.sweep`` folders, resumed when run again).

    python -m studies.cuff_layers [--workers 2]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from .sweep import load_spec, run_sweep

SPECS = Path(__file__).parent / "specs"
DEFAULT_TOP_MM = 1.0
KEY = "max_deformation_mm"


def thickness_table(sweep: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """base -> its rows sorted by thickness, with the log-log slope of the deformation over the
    range (w ~ t^slope) and each row's ratio to the default thickness."""
    out: dict[str, dict[str, Any]] = {}
    for row in sweep["designs"]:
        reached = row["runs"]["inflate"]["status"] == "stopped"  # stopped at 120 mmHg; else no value
        out.setdefault(row["base"], {"rows": []})["rows"].append(
            {"top_mm": row["top_mm"], KEY: row[KEY] if reached else None, "air_volume_mL": row["air_volume_mL"],
             "pressure_mmHg": row["pressure_mmHg"], "status": row["runs"]["inflate"]["status"],
             "wall_s": row["runs"]["inflate"]["wall_s"], "dofs": row["runs"]["inflate"]["dofs"],
             "newton_iterations": row["runs"]["inflate"]["newton_iterations"],
             "message": "" if reached else row["runs"]["inflate"]["message"]})
    for base in out.values():
        rows = sorted(base["rows"], key=lambda r: r["top_mm"])
        base["rows"] = rows
        ok = [r for r in rows if r[KEY] is not None and r["status"] == "stopped"]
        ref = next((r[KEY] for r in ok if r["top_mm"] == DEFAULT_TOP_MM), None)
        for r in rows:
            r["ratio_to_1mm"] = r[KEY] / ref if ref and r in ok else None
        if len(ok) >= 2:
            t, w = np.log([r["top_mm"] for r in ok]), np.log([r[KEY] for r in ok])
            base["loglog_slope"] = float(np.polyfit(t, w, 1)[0])
    return out


def fabric_table(top: dict[str, dict[str, Any]], fabric: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """base -> the deformation at 1 mm with the tension-only fabric (shipped) and with the fabric
    in compression too, and the change the tension-only fabric makes."""
    out = {}
    for row in fabric["designs"]:
        shipped = next((r for r in top.get(row["base"], {}).get("rows", []) if r["top_mm"] == row["top_mm"]), None)
        a = shipped[KEY] if shipped else None
        b = row[KEY] if row["runs"]["inflate"]["status"] == "stopped" else None
        out[row["base"]] = {"top_mm": row["top_mm"], "tension_only_mm": a, "in_compression_mm": b,
                            "change_rel": a / b - 1.0 if a is not None and b else None,
                            "newton_tension_only": shipped["newton_iterations"] if shipped else None,
                            "newton_in_compression": row["runs"]["inflate"]["newton_iterations"]}
    return out


def markdown(top: dict[str, dict[str, Any]], fab: dict[str, dict[str, Any]]) -> str:
    def f(v: Any, fmt: str = ".2f") -> str:
        return "n.r." if v is None else format(v, fmt)

    bases = list(top)
    ts = sorted({r["top_mm"] for b in top.values() for r in b["rows"]})
    unreached: list[str] = []
    lines = ["Maximum deformation (inflation, mm) at 120 mmHg against the top layer's thickness; in brackets "
             "the ratio to the 1 mm default.", "",
             "| top layer mm | " + " | ".join(bases) + " |", "| --- |" + " --- |" * len(bases)]
    for t in ts:
        cells = []
        for b in bases:
            r = next((r for r in top[b]["rows"] if r["top_mm"] == t), None)
            cells.append("n.r." if r is None or r[KEY] is None else f"{r[KEY]:.2f} ({f(r['ratio_to_1mm'])})")
        lines.append(f"| {t:g} | " + " | ".join(cells) + " |")
        unreached += [f"{t:g} mm, {b}: {r['message']}" for b in bases for r in top[b]["rows"]
                      if r["top_mm"] == t and r["message"]]
    lines.append("| slope d ln w / d ln t | " + " | ".join(f(top[b].get("loglog_slope")) for b in bases) + " |")
    lines += ["", *(f"n.r. {n}" for n in unreached), "",
              "The base fabric at 1 mm: tension-only (shipped) against tension and compression (former).", "",
              "| chamber | tension-only mm | in compression too mm | change | Newton its (t.-o. / both) |",
              "| --- | --- | --- | --- | --- |"]
    for b, r in fab.items():
        lines.append(f"| {b} | {f(r['tension_only_mm'])} | {f(r['in_compression_mm'])} | "
                     f"{f(r['change_rel'], '+.1%')} | {r['newton_tension_only']} / {r['newton_in_compression']} |")
    return "\n".join(lines) + "\n"


def figure(top: dict[str, dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for i, (base, data) in enumerate(top.items()):
        rows = [r for r in data["rows"] if r[KEY] is not None]
        style = "-o" if base.startswith("chamber") else "--s"
        ax.plot([r["top_mm"] for r in rows], [r[KEY] for r in rows], style, color=f"C{i}",
                label=base.replace("_", ", ").replace("sylgard184", "Sylgard 184").replace("a15", "A15"))
    ax.axvline(DEFAULT_TOP_MM, color="0.6", lw=0.8, ls=":")
    ax.text(DEFAULT_TOP_MM, ax.get_ylim()[1], " default (paper's wall)", va="top", fontsize=8, color="0.4")
    ax.set(xscale="log", yscale="log", xlabel="top layer thickness [mm]",
           ylabel="max deformation at 120 mmHg [mm]", title="cuff chamber: the top layer's thickness")
    from matplotlib.ticker import NullFormatter

    ax.set_xticks([0.5, 0.75, 1.0, 1.5, 2.0], labels=["0.5", "0.75", "1", "1.5", "2"])
    ax.set_yticks([10, 12, 14, 16, 20, 25], labels=["10", "12", "14", "16", "20", "25"])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=2, help="scenes at once, one MPI rank each")
    ap.add_argument("--out", type=Path, default=Path("results/cuff"))
    ap.add_argument("--runs", type=Path, default=Path("results"), help="where the two sweeps' folders go")
    args = ap.parse_args(argv)
    sweeps = {}
    for name in ("cuff_top_layer", "cuff_fabric"):
        spec = load_spec(SPECS / f"{name}.toml")
        sweeps[name], _ = run_sweep(spec, args.runs / spec.name, args.workers)
    top = thickness_table(sweeps["cuff_top_layer"])
    fab = fabric_table(top, sweeps["cuff_fabric"])
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "layers.json").write_text(json.dumps(
        {"what": "max deformation (inflation) at 120 mmHg, fine fidelity (4 mm), 1 rank per run",
         "top_layer": top, "fabric": fab,
         "wall_s_total": sum(s["wall_s_total"] for s in sweeps.values())}, indent=1))
    (args.out / "layers.md").write_text(markdown(top, fab))
    figure(top, args.out / "top_layer.png")
    print((args.out / "layers.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
