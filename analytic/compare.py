"""``make compare``: analytic models vs FEM vs the experiment of Sun et al. (2022).

For each profile and silicone: one plot (bending angle vs pressure) and one table (CSV and
markdown) in ``results/compare/``, and a summary with the averaged (AD) and maximum (MD)
discrepancy of each model against the experiment and against the FEM.

Discrepancies (as the paper's AD / MD, over the configurations or pressure points):
  vs experiment   the measured points are the pressures for 180 degrees, so the discrepancy
                  of a configuration is |p180_model - p180_exp| / p180_exp; AD is the mean over
                  the six configurations, MD the largest.
  vs FEM          per configuration, |theta_model(p) - theta_FEM(p)| in degrees over the FEM's
                  converged pressures; AD the mean, MD the largest.
FEM curves are read from ``results/bending/<profile>_<silicone>_free/`` (``make bending``) or,
failing that, from a ``results/<profile>_<silicone>_free-<fidelity>/`` that ``make case`` wrote;
the record names the folder used.  A missing FEM result is reported as "missing", never as zero.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from analysis.figures import finish

from .design import BendingDesign
from .models import LawUniaxial, polygerinos, silicone_of, sun

PROFILES = ("8-10-16", "8-14-16")
SILICONES = ("ecoflex_0030", "dragon_skin_10", "dragon_skin_20")
LABELS = {"sun": "Sun 2022 (inner compression)", "polygerinos": "Polygerinos 2015 (no compression)"}
# Sun et al. 2022: pressure (kPa) at which each actuator reached 180 degrees of free bending.
EXPERIMENT_P180_KPA = {
    ("8-10-16", "ecoflex_0030"): 55.0, ("8-10-16", "dragon_skin_10"): 151.0, ("8-10-16", "dragon_skin_20"): 400.0,
    ("8-14-16", "ecoflex_0030"): 40.0, ("8-14-16", "dragon_skin_10"): 103.0, ("8-14-16", "dragon_skin_20"): 300.0,
}


CASES = Path("cases/bending")


def case_model_inputs(profile: str, silicone: str, kind: str = "free") -> tuple[BendingDesign, LawUniaxial]:
    """Design and silicone law of a bending scene, read from the scene file itself (the FEM's
    own inputs: length, layers, SCL modulus, thread pitch, the measured preset)."""
    design, mat = BendingDesign.from_scene(CASES / f"{profile}_{silicone}_{kind}.toml")
    return design, silicone_of(mat)


def fem_folder(results: Path, profile: str, silicone: str) -> Path | None:
    """The FEM free-bending result to compare with: the study's ``results/bending/<name>/``
    (``make bending``), else a ``results/<name>-<fidelity>/`` of ``make case`` / ``fem run``
    (accurate before fast), skipping any whose sidecar says it is not complete."""
    name = f"{profile}_{silicone}_free"
    rank = {"accurate": 0, "fast": 1}
    found = sorted(results.glob(f"{name}-*"), key=lambda p: (rank.get(p.name[len(name) + 1:], 2), p.name))
    for folder in [results / "bending" / name, *found]:
        if not (folder / "history.json").exists():
            continue
        side = folder / "sidecar.json"
        if side.exists() and json.loads(side.read_text()).get("status") not in ("completed", "stopped"):
            continue
        return folder
    return None


def fem_curve(results: Path, profile: str, silicone: str) -> tuple[np.ndarray, np.ndarray, Path] | None:
    """(pressure_kPa, angle_deg, folder) of the FEM free-bending run, or None if there is none."""
    folder = fem_folder(results, profile, silicone)
    if folder is None:
        return None
    steps = json.loads((folder / "history.json").read_text())["steps"]
    if not steps:
        return None
    return (np.array([s["pressure_kPa"] for s in steps]), np.array([s["tip_angle_deg"] for s in steps]), folder)


def fem_p180(p: np.ndarray, a: np.ndarray) -> float | None:
    above = np.flatnonzero(a >= 180.0)
    if above.size == 0 or above[0] == 0:
        return None
    i = above[0]
    return float(np.interp(180.0, a[i - 1: i + 1], p[i - 1: i + 1]))


def _fmt(v: float | None, nd: int = 1) -> str:
    return "missing" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def compare(results: Path, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = []
    for profile in PROFILES:
        for silicone in SILICONES:
            design, law = case_model_inputs(profile, silicone)
            models = {"sun": sun(design, law), "polygerinos": polygerinos(design, law)}
            p_exp = EXPERIMENT_P180_KPA[(profile, silicone)]
            pressures = np.linspace(0.0, 1.3 * p_exp, 100)
            curves = {name: m.angle_curve(pressures) for name, m in models.items()}
            p180 = {name: m.p_at_angle_kPa(180.0) for name, m in models.items()}
            fem = fem_curve(results, profile, silicone)
            rec = {"profile": profile, "silicone": silicone, "exp_p180_kPa": p_exp,
                   "sun_p180_kPa": p180["sun"], "polygerinos_p180_kPa": p180["polygerinos"],
                   "fem_p180_kPa": fem_p180(*fem[:2]) if fem else None, "fem": str(fem[2]) if fem else "missing"}
            for key, model in models.items():
                rec[f"{key}_vs_exp_rel"] = abs(p180[key] - p_exp) / p_exp
                if fem:
                    th = model.angle_curve(fem[0])
                    ok = ~np.isnan(th)
                    diff = np.abs(th[ok] - fem[1][ok])
                    rec[f"{key}_vs_fem_AD_deg"] = float(diff.mean()) if diff.size else None
                    rec[f"{key}_vs_fem_MD_deg"] = float(diff.max()) if diff.size else None
                else:
                    rec[f"{key}_vs_fem_AD_deg"] = rec[f"{key}_vs_fem_MD_deg"] = None
            if rec["fem_p180_kPa"] is not None:
                rec["fem_vs_exp_rel"] = abs(rec["fem_p180_kPa"] - p_exp) / p_exp
            records.append(rec)

            stem = out / f"{profile}_{silicone}"
            with stem.with_suffix(".csv").open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["pressure_kPa", "angle_sun_deg", "angle_polygerinos_deg", "source"])
                for i, p in enumerate(pressures):
                    w.writerow([f"{p:.4f}", f"{curves['sun'][i]:.4f}", f"{curves['polygerinos'][i]:.4f}", "analytic"])
                if fem:
                    for p, a in zip(fem[0], fem[1]):
                        w.writerow([f"{p:.4f}", "", "", f"fem {a:.4f}"])
                else:
                    w.writerow(["", "", "", "fem missing"])
                w.writerow([f"{p_exp:.4f}", "", "", "experiment 180.0"])
            md = [f"# {profile}, {silicone}", "",
                  "| quantity | Sun 2022 | Polygerinos 2015 | FEM | experiment |", "| --- | --- | --- | --- | --- |",
                  f"| p180 (kPa) | {_fmt(rec['sun_p180_kPa'])} | {_fmt(rec['polygerinos_p180_kPa'])} | "
                  f"{_fmt(rec['fem_p180_kPa'])} | {p_exp:.0f} |",
                  f"| p90 (kPa) | {_fmt(models['sun'].p_at_angle_kPa(90))} | "
                  f"{_fmt(models['polygerinos'].p_at_angle_kPa(90))} | "
                  f"{'see FEM folder' if fem else 'missing'} | not reported |",
                  f"| p180 discrepancy vs experiment | {100 * rec['sun_vs_exp_rel']:.1f} % | "
                  f"{100 * rec['polygerinos_vs_exp_rel']:.1f} % | "
                  f"{_fmt(100 * rec['fem_vs_exp_rel']) + ' %' if 'fem_vs_exp_rel' in rec else 'missing'} | - |",
                  f"| angle AD / MD vs FEM (deg) | {_fmt(rec['sun_vs_fem_AD_deg'])} / "
                  f"{_fmt(rec['sun_vs_fem_MD_deg'])} | "
                  f"{_fmt(rec['polygerinos_vs_fem_AD_deg'])} / {_fmt(rec['polygerinos_vs_fem_MD_deg'])} | - | - |", ""]
            stem.with_suffix(".md").write_text("\n".join(md))

            fig, ax = plt.subplots(figsize=(6, 4.5))
            for key, c in curves.items():
                ax.plot(pressures, c, label=LABELS[key])
            if fem:
                ax.plot(fem[0], fem[1], "k.-", label="FEM")
            else:
                ax.text(0.03, 0.93, "FEM: missing", transform=ax.transAxes)
            ax.plot([p_exp], [180.0], "rs", ms=8, label="experiment (Sun et al. 2022)")
            finish(fig, ax, stem.with_suffix(".png"), xlabel="pressure [kPa]", ylabel="bending angle [deg]",
                   title=f"{profile}, {silicone}", legend_fontsize=8)

    summary = {"configurations": records, "AD_MD": {}}
    for key in ("sun", "polygerinos"):
        d = np.array([r[f"{key}_vs_exp_rel"] for r in records])
        summary["AD_MD"][f"{key}_vs_exp"] = {"AD_rel": float(d.mean()), "MD_rel": float(d.max())}
        fem_ad = [r[f"{key}_vs_fem_AD_deg"] for r in records if r[f"{key}_vs_fem_AD_deg"] is not None]
        fem_md = [r[f"{key}_vs_fem_MD_deg"] for r in records if r[f"{key}_vs_fem_MD_deg"] is not None]
        summary["AD_MD"][f"{key}_vs_fem"] = ({"AD_deg": float(np.mean(fem_ad)), "MD_deg": float(np.max(fem_md)),
                                              "configurations": len(fem_ad)} if fem_ad else "missing")
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    lines = ["# Analytic models vs experiment (p180) and FEM", "",
             "| profile | silicone | exp p180 | Sun p180 | Polygerinos p180 | FEM p180 |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in records:
        lines.append(f"| {r['profile']} | {r['silicone']} | {r['exp_p180_kPa']:.0f} | {r['sun_p180_kPa']:.1f} | "
                     f"{r['polygerinos_p180_kPa']:.1f} | {_fmt(r['fem_p180_kPa'])} |")
    lines += ["", "| model | AD vs exp | MD vs exp | AD vs FEM | MD vs FEM |", "| --- | --- | --- | --- | --- |"]
    for key in ("sun", "polygerinos"):
        e, f = summary["AD_MD"][f"{key}_vs_exp"], summary["AD_MD"][f"{key}_vs_fem"]
        fe = (f"{f['AD_deg']:.1f} deg", f"{f['MD_deg']:.1f} deg") if isinstance(f, dict) else ("missing", "missing")
        lines.append(f"| {key} | {100 * e['AD_rel']:.1f} % | {100 * e['MD_rel']:.1f} % | {fe[0]} | {fe[1]} |")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    with (out / "summary.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(records[0].keys()) + ["fem_vs_exp_rel"], extrasaction="ignore")
        w.writeheader()
        w.writerows(records)
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m analytic.compare")
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--out", type=Path, default=Path("results/compare"))
    args = ap.parse_args(argv)
    compare(args.results, args.out)
    print((args.out / "summary.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
