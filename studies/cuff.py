"""``make cuff``: the six-chamber lower-limb compression cuff study (Bakeri et al. 2023).

Runs the scenes of ``cases/cuff/`` (each as its own ``mpirun -n NP python -m fem run``), then
writes into ``results/cuff/``:

* ``summary.json`` / ``summary.md``: one record per silicone and scene with the maximum
  deformation (inflation height, mm) at 120 mmHg, what is left after the cycle, wall time,
  DOFs, ranks, Newton iterations and the run's status;
* ``reduction.json``: one quarter chamber against the six-chamber cuff (cost and difference),
  for the paper's perimeter support and for a shell-supported bottom; Model A against Model B;
* ``cycle.png`` (inflation vs time and vs pressure), ``pressure_volume.png`` (volume control,
  and the sphere's pressure maximum), ``contact.png`` (the contact pressure on the leg);
* every run's own folder (``results/cuff/<run>/``: history CSV/JSON, XDMF, render, sidecar).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from studies.runner import folder_record, run_case

CASES = Path("cases/cuff")
SILICONES = {"sylgard184": "Sylgard 184", "a15": "A15", "a10": "A10"}
P_TARGET_MMHG = 120.0


def runs_wanted() -> dict[str, tuple[Path, str]]:
    """run name -> (scene file, fidelity)."""
    out: dict[str, tuple[Path, str]] = {}
    for sil in SILICONES:
        chamber = CASES / ("base_cycle.toml" if sil == "sylgard184" else f"chamber_{sil}.toml")
        out[f"chamber_{sil}"] = (chamber, "fine")  # 4 mm: the mesh comparison
        out[f"chamber_coarse_{sil}"] = (chamber, "coarse")
        for m in "AB":
            out[f"cuff{m}_{sil}"] = (CASES / f"cuff{m}_{sil}.toml", "coarse")
    for sil in ("sylgard184", "a15"):
        out[f"periodic_chamber_{sil}"] = (CASES / f"periodic_chamber_{sil}.toml", "coarse")
    out["shell_chamber_sylgard184"] = (CASES / "shell_chamber_sylgard184.toml", "coarse")
    out["shell_cuffB_sylgard184"] = (CASES / "shell_cuffB_sylgard184.toml", "coarse")
    out["volume_sylgard184"] = (CASES / "chamber_volume_sylgard184.toml", "fast")
    out["contact_sylgard184"] = (CASES / "contact_sylgard184.toml", "fast")
    out["sphere_volume"] = (Path("cases/sphere_volume.toml"), "fast")
    out["sphere_pressure_limit"] = (Path("cases/sphere_pressure_limit.toml"), "fast")
    return out


def at_target(history: list[dict[str, Any]], key: str) -> float | None:
    """``key`` at the first step that reached 120 mmHg, None if the run never got there."""
    for s in history:
        if s.get("pressure_mmHg", 0.0) >= P_TARGET_MMHG - 1e-9:
            return float(s[key])
    return None


def record(name: str, run: dict[str, Any], fidelity: str) -> dict[str, Any]:
    sil = next((s for s in SILICONES if name.endswith(s)), "")
    scene = name[: -len(sil) - 1] if sil else name
    rec: dict[str, Any] = {"material": SILICONES.get(sil, "neo-Hookean"), "scene": scene, "run": name,
                           "fidelity": fidelity, "status": run.get("status", run.get("error", "failed")),
                           "message": run.get("message", run.get("error", "")), "wall_s": round(run["wall_s"], 1),
                           "dofs": run.get("dofs"), "ranks": run.get("ranks"),
                           "newton_iterations": run.get("newton_iterations"), "steps": run.get("steps")}
    h = run.get("history", [])
    if h and "inflation_mm" in h[0]:
        rec["max_deformation_mm_at_120mmHg"] = at_target(h, "inflation_mm")
        rec["max_deformation_mm"] = max(s["inflation_mm"] for s in h)
        rec["air_volume_mL_at_120mmHg"] = at_target(h, "air_volume_mL")
        rec["t_reached_s"] = h[-1]["t"]
        if h[-1]["t"] >= 37.0 - 1e-9 and "added_volume0_mL" not in h[-1] and h[-1]["pressure_mmHg"] == 0.0:
            rec["deformation_after_cycle_mm"] = h[-1]["inflation_mm"]  # back at 0 mmHg: gravity sag only
    return rec


def per_chamber(folder: Path, t: float) -> list[float]:
    """Inflation (max u_z on the top face's centre line) of each meshed chamber at time t, with
    the chamber width and gap the run's sidecar records."""
    path = folder / "profile_uz_mm_line.csv"
    if not path.exists():
        return []
    geo = json.loads((folder / "sidecar.json").read_text())["geometry"]
    width, pitch = geo["chamber_width_mm"], geo["chamber_width_mm"] + geo["gap_mm"]
    rows = [r for r in csv.DictReader(path.open()) if abs(float(r["t"]) - t) < 1e-9]
    X = np.array([float(r["X_mm"]) for r in rows])
    uz = np.array([float(r["uz_mm"]) for r in rows])
    out = []
    for c in sorted({(x // pitch + 0.5) * pitch for x in X if x > 0}):  # quarter cuff: x_k = (k + 1/2) pitch
        sel = np.abs(X - c) < width / 2
        if sel.any():
            out.append(float(uz[sel].max()))
    return out


def reduction(records: dict[str, dict[str, Any]], out: Path) -> dict[str, Any]:
    def pair(reduced: str, full: str) -> dict[str, Any]:
        r, f = records.get(reduced, {}), records.get(full, {})
        a, b = r.get("max_deformation_mm_at_120mmHg"), f.get("max_deformation_mm_at_120mmHg")
        return {"reduced": reduced, "full": full, "reduced_mm": a, "full_mm": b,
                "difference_rel": (a - b) / b if a is not None and b else None,
                "dofs_ratio": (f.get("dofs") or 0) / (r.get("dofs") or 1),
                "wall_ratio": (f.get("wall_s") or 0) / (r.get("wall_s") or 1),
                "per_chamber_full_mm": per_chamber(out / full, 23.0)}
    res = {"perimeter_support": {s: pair(f"periodic_chamber_{s}", f"cuffB_{s}") for s in ("sylgard184", "a15")},
           "clamped_chamber_vs_cuff": {s: pair(f"chamber_coarse_{s}", f"cuffB_{s}") for s in SILICONES},
           "shell_support": pair("shell_chamber_sylgard184", "shell_cuffB_sylgard184"),
           "model_A_vs_B": {s: pair(f"cuffB_{s}", f"cuffA_{s}") for s in SILICONES},
           "mesh_fine_vs_coarse": {s: pair(f"chamber_{s}", f"chamber_coarse_{s}") for s in SILICONES}}
    (out / "reduction.json").write_text(json.dumps(res, indent=1))
    return res


def agreement(runs: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Bland-Altman and ICC(3,1) of the inflation over the cycle between two series: the fine
    (4 mm) and coarse (8 mm) chamber and Model A vs Model B, the second interpolated onto
    the first one's times."""
    import dataclasses

    from analysis.agreement import bland_altman, icc_3_1

    res: dict[str, Any] = {}
    for sil in SILICONES:
        for label, a, b in (("fidelity_fine_vs_coarse", f"chamber_{sil}", f"chamber_coarse_{sil}"),
                            ("model_A_vs_B", f"cuffA_{sil}", f"cuffB_{sil}")):
            ha, hb = runs.get(a, {}).get("history", []), runs.get(b, {}).get("history", [])
            if len(ha) < 3 or len(hb) < 3 or ha[-1]["t"] != hb[-1]["t"]:
                res[f"{label}_{sil}"] = "not available (a run did not complete)"
                continue
            t = np.array([s["t"] for s in ha])
            wa = np.array([s["inflation_mm"] for s in ha])
            wb = np.interp(t, [s["t"] for s in hb], [s["inflation_mm"] for s in hb])
            ba = bland_altman(wa, wb)
            res[f"{label}_{sil}"] = {"series": [a, b], **dataclasses.asdict(ba),
                                     "icc_3_1": icc_3_1(np.column_stack([wa, wb])), "unit": "mm"}
    return res


def volume_control(runs: dict[str, dict[str, Any]]) -> dict[str, Any]:
    res: dict[str, Any] = {}
    vol, cyc = runs.get("volume_sylgard184", {}), runs.get("chamber_sylgard184", {})
    if vol.get("history") and cyc.get("history"):
        # At the volume pressure control reached at 120 mmHg, the pressure volume control needs.
        v120 = at_target(cyc["history"], "air_volume_mL")
        hv = vol["history"]
        V, P = np.array([s["air_volume_mL"] for s in hv]), np.array([s["pressure_mmHg"] for s in hv])
        if v120 is not None and V[0] <= v120 <= V[-1]:
            p_back = float(np.interp(v120, V, P))
            res["chamber"] = {"volume_at_120mmHg_mL": v120, "pressure_from_volume_control_mmHg": p_back,
                              "difference_rel": p_back / P_TARGET_MMHG - 1.0, "status": vol["status"]}
    sph, lim = runs.get("sphere_volume", {}), runs.get("sphere_pressure_limit", {})
    if sph.get("history"):
        h = sph["history"]
        i = int(np.argmax([s["pressure_kPa"] for s in h]))
        res["sphere"] = {"p_max_kPa": h[i]["pressure_kPa"], "volume_at_p_max_mm3": h[i]["cavity_volume_mm3"],
                         "p_end_kPa": h[-1]["pressure_kPa"], "volume_end_mm3": h[-1]["cavity_volume_mm3"],
                         "passed_limit_point": h[-1]["pressure_kPa"] < h[i]["pressure_kPa"],
                         "error_rel_max_vs_1d": max(s["error_rel"] for s in h),
                         "pressure_control": {"status": lim.get("status"), "message": lim.get("message")}}
    return res


def contact(runs: dict[str, dict[str, Any]], out: Path) -> dict[str, Any]:
    run = runs.get("contact_sylgard184", {})
    if not run.get("history"):
        return {}
    last = run["history"][-1]
    field = out / "contact_sylgard184" / "contact_pressure.csv"
    res = {"pressure_mmHg": last["pressure_mmHg"], "force_N": last["contact_force_N"],
           "area_mm2": last["contact_area_mm2"], "mean_kPa": last["contact_mean_kPa"],
           "peak_kPa": last["contact_peak_kPa"], "max_penetration_mm": last["penetration_mm"],
           "air_pressure_kPa": last["pressure_mmHg"] * 0.133322387415, "status": run["status"],
           "method": "frictionless penalty, k = 100 MPa/mm, rigid plane 5 mm above the top face"}
    if field.exists():
        d = np.loadtxt(field, delimiter=",", skiprows=1)
        pc = d[:, 4]
        res["median_contact_pressure_kPa"] = float(np.median(pc[pc > 0])) if (pc > 0).any() else 0.0
    return res


def plots(runs: dict[str, dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_p) = plt.subplots(1, 2, figsize=(12, 4.5))
    styles = {"chamber": "-", "cuffA": ":", "cuffB": "--"}
    colors = {"sylgard184": "C0", "a15": "C1", "a10": "C3"}
    for name, run in runs.items():
        kind = name.split("_")[0]
        sil = name.split("_")[-1]
        if kind not in styles or "coarse" in name or not run.get("history"):
            continue
        h = run["history"]
        t = [0.0] + [s["t"] for s in h]
        w = [0.0] + [s["inflation_mm"] for s in h]
        p = [0.0] + [s["pressure_mmHg"] for s in h]
        label = f"{kind} {SILICONES[sil]}"
        ax_t.plot(t, w, styles[kind], color=colors[sil], label=label)
        ax_p.plot(p, w, styles[kind], color=colors[sil], label=label)
    ax_t.set(xlabel="time [s]", ylabel="max deformation (inflation) [mm]", title="0-120-0 mmHg cycle")
    ax_p.set(xlabel="pressure [mmHg]", ylabel="max deformation (inflation) [mm]",
             title="up and down (quasi-static: the same curve)")
    ax_t.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "cycle.png", dpi=120)
    plt.close(fig)

    fig, (ax_c, ax_s) = plt.subplots(1, 2, figsize=(12, 4.5))
    for name, style, label in (("volume_sylgard184", "o-", "volume control, 1 mL steps"),
                               ("chamber_sylgard184", "x", "pressure control (cycle)")):
        h = runs.get(name, {}).get("history", [])
        ax_c.plot([s["air_volume_mL"] for s in h], [s["pressure_mmHg"] for s in h], style, ms=3, label=label)
    ax_c.set(xlabel="enclosed air [mL]", ylabel="pressure [mmHg]", title="one chamber, Sylgard 184")
    ax_c.legend(fontsize=8)
    for name, style, label in (("sphere_volume", "o-", "volume control"),
                               ("sphere_pressure_limit", "x", "pressure control (stops)")):
        h = runs.get(name, {}).get("history", [])
        ax_s.plot([s["cavity_volume_mm3"] / 1e3 for s in h], [s["pressure_kPa"] for s in h], style, ms=4, label=label)
    h = runs.get("sphere_volume", {}).get("history", [])
    ax_s.plot([s["cavity_volume_mm3"] / 1e3 for s in h], [1e3 * s["reference_pressure_MPa"] for s in h], "k--",
              lw=1, label="1D radial reference")
    ax_s.set(xlabel="cavity volume [mL]", ylabel="pressure [kPa]", title="thick neo-Hookean sphere: limit point")
    ax_s.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "pressure_volume.png", dpi=120)
    plt.close(fig)

    field = out / "contact_sylgard184" / "contact_pressure.csv"
    if field.exists():
        d = np.loadtxt(field, delimiter=",", skiprows=1)
        fig, ax = plt.subplots(figsize=(5, 7))
        sc = ax.scatter(d[:, 0], d[:, 1], c=np.minimum(d[:, 4], 60.0), s=14, cmap="viridis", marker="s")
        fig.colorbar(sc, label="contact pressure [kPa] (clipped at 60)")
        ax.set(xlabel="x [mm]", ylabel="y [mm]", aspect="equal",
               title="leg contact at 120 mmHg (quarter)")
        fig.tight_layout()
        fig.savefig(out / "contact.png", dpi=120)
        plt.close(fig)


def write_markdown(records: list[dict[str, Any]], red: dict[str, Any], vol: dict[str, Any], con: dict[str, Any],
                   agree: dict[str, Any], out: Path) -> None:
    def f(v: Any, fmt: str = ".2f") -> str:
        return "n.r." if v is None else (format(v, fmt) if isinstance(v, float) else str(v))

    lines = ["# Compression cuff (Bakeri et al. 2023): inflation over the 0-120-0 mmHg cycle", "",
             "| material | scene | fidelity | max deformation at 120 mmHg mm | after cycle mm | DOFs | ranks | "
             "Newton its | wall s | status |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in records:
        w120 = f(r.get("max_deformation_mm_at_120mmHg"))
        lines.append(f"| {r['material']} | {r['scene']} | {r['fidelity']} | {w120} "
                     f"| {f(r.get('deformation_after_cycle_mm'), '.3g')} | {r['dofs']} | {r['ranks']} | "
                     f"{r['newton_iterations']} | {r['wall_s']} | {r['status']} |")
    lines += ["", "## Reduced (one quarter chamber) vs full cuff (Model B, quarter by symmetry)", "",
              "| support | material | chamber mm | cuff mm | difference | DOFs ratio | wall ratio |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for sup, pairs in (("perimeter, periodic chamber", red["perimeter_support"]),
                       ("perimeter, clamped chamber", red["clamped_chamber_vs_cuff"]),
                       ("shell, periodic chamber", {"sylgard184": red["shell_support"]})):
        for s, p in pairs.items():
            lines.append(f"| {sup} | {SILICONES[s]} | {f(p['reduced_mm'])} | {f(p['full_mm'])} | "
                         f"{f(p['difference_rel'], '+.1%')} | {p['dofs_ratio']:.1f} | {p['wall_ratio']:.1f} |")
    lines += ["", "Model A (channels) vs Model B at equal pressure: " + ", ".join(
        f"{SILICONES[s]} {f(p['difference_rel'], '+.2%')}" for s, p in red["model_A_vs_B"].items()), ""]
    lines += ["## Volume control", "", "```", json.dumps(vol, indent=1), "```", "", "## Leg contact", "", "```",
              json.dumps(con, indent=1), "```", "", "## Agreement (Bland-Altman, ICC(3,1)) of inflation series", "",
              "```", json.dumps(agree, indent=1), "```", ""]
    (out / "summary.md").write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--np", type=int, default=2, help="MPI ranks per run")
    ap.add_argument("--out", type=Path, default=Path("results/cuff"))
    ap.add_argument("--only", nargs="*", help="run only these run names (the rest are read back)")
    ap.add_argument("--summary-only", action="store_true", help="rebuild the summary from existing run folders")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    wanted = runs_wanted()
    runs: dict[str, dict[str, Any]] = {}
    for name, (scene, fid) in wanted.items():
        folder = args.out / name
        if args.summary_only or (args.only is not None and name not in args.only):
            if (folder / "sidecar.json").exists():
                runs[name] = folder_record(scene, folder)
            continue
        print(f"[cuff] {name}: {scene} ({fid}, {args.np} ranks)", flush=True)
        runs[name] = run_case(scene, folder, fid, args.np)
        r = runs[name]
        print(f"[cuff]   {r.get('status', r.get('error'))}: {r.get('message', '')} ({r['wall_s']:.0f} s)", flush=True)
    recs = {n: record(n, r, wanted[n][1]) for n, r in runs.items()}
    records = [r for n, r in recs.items() if not n.startswith("sphere")]
    red = reduction(recs, args.out)
    vol = volume_control(runs)
    con = contact(runs, args.out)
    agree = agreement(runs)
    (args.out / "summary.json").write_text(json.dumps({"records": records, "reduction": red, "agreement": agree,
                                                       "volume_control": vol, "contact": con}, indent=1))
    plots(runs, args.out)
    write_markdown(records, red, vol, con, agree, args.out)
    print(f"[cuff] summary -> {args.out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
