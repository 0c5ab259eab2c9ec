"""``make leg`` (part of ``make cuff``): the cuff's pressure on the skin of a leg (docs/cuff.md).

Runs the leg scenes of ``cases/cuff/`` (each as ``mpirun -n NP python -m fem run``; a folder
that already holds a finished run of the same scene is reused) and writes into ``results/cuff/``:

* ``leg_summary.json``: per scene and chamber, at 120 mmHg, the skin's mean and peak pressure
  under the chamber, the pressure at the sensor patch (an FSR-sized disc under the chamber's
  centre), the transmission ratio (skin / chamber pressure), the contact area; for the six-chamber
  cuffs both when the chamber itself reaches 120 mmHg and when all six are full, the pressure
  gradient along the leg, and the agreement statistics (``agreement``); wall time, DOFs, ranks,
  Newton iterations, status;
* ``leg_skin_pressure.png`` (one chamber), ``leg_sequence.png`` (pressure along the leg over the
  sequence), ``leg_skin_map.png`` (the skin's pressure on the unrolled leg, all chambers full),
  ``leg_render.png`` (the wrapped, inflated cuff): ``studies.leg_figures``.

    python -m studies.leg [--np 2] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from studies.runner import folder_record, load_record, run_case

CASES = Path("cases/cuff")
MMHG_KPA = 0.133322387415
P_TARGET_MMHG = 120.0
GASTROCNEMIUS = 5  # the chamber over the calf's belly, where the paper's sensor sits (scene files)

# The scenes and the fidelities each is run at: the one chamber at two meshes (the mesh change),
# the six-chamber cuffs at their default (coarse: 102k DOFs; Model B 25 min, Model A 3 min on 2
# cores).  They are study inputs (studies/specs/cuff/), not shipped cases: too
# large for the test suite, and each needs its solver settings (docs/cuff.md).
SCENES = {CASES / "leg_chamber_sylgard184.toml": ("fast", "coarse"),
          Path("studies/specs/cuff/leg_cuffB_sylgard184.toml"): ("coarse",),
          Path("studies/specs/cuff/leg_cuffA_sylgard184.toml"): ("coarse",)}


def runs_wanted() -> dict[str, tuple[Path, str]]:
    return {f"{scene.stem}_{fid}": (scene, fid) for scene, fids in SCENES.items() for fid in fids}


def run_info(run: dict[str, Any]) -> dict[str, Any]:
    return {"status": run.get("status", run.get("error", "failed")), "message": run.get("message", ""),
            "wall_s": round(run["wall_s"], 1), "dofs": run.get("dofs"), "ranks": run.get("ranks"),
            "newton_iterations": run.get("newton_iterations"), "steps": run.get("steps"),
            "resumed": run.get("resumed", False)}


def chamber_record(run: dict[str, Any]) -> dict[str, Any]:
    """One chamber's skin pressure at 120 mmHg (the last converged step if the run never got there)."""
    h = run.get("history", [])
    at = next((s for s in h if s["pressure_mmHg"] >= P_TARGET_MMHG - 1e-9), None)
    rec = {**run_info(run), "reached_120mmHg": at is not None}
    s = at or (h[-1] if h else None)
    if s is None:
        return rec
    p_kPa = s["pressure_mmHg"] * MMHG_KPA
    rec.update({"chamber_pressure_mmHg": s["pressure_mmHg"], "chamber_pressure_kPa": p_kPa,
                "skin_mean_kPa": s["skin_mean_kPa"], "skin_peak_kPa": s["skin_peak_kPa"],
                "sensor_kPa": s["sensor_kPa"], "transmission_mean": s["skin_mean_kPa"] / p_kPa,
                "transmission_sensor": s["sensor_kPa"] / p_kPa, "skin_force_N": s["skin_force_N"],
                "contact_area_mm2": 1e3 * s["skin_force_N"] / s["skin_mean_kPa"] if s["skin_mean_kPa"] else None,
                "tensile_area_mm2": s["skin_tensile_area_mm2"], "max_displacement_mm": s["max_displacement_mm"],
                "strap_mean_kPa": s.get("strap_mean_kPa"), "strap_force_N": s.get("strap_force_N"),
                "air_volume_mL": s["air_volume_mL"]})
    return rec


# ---------------------------------------------------------------- six chambers
def n_chambers(h: list[dict[str, Any]]) -> int:
    return sum(1 for k in range(1, 100) if f"p{k}_mmHg" in h[0]) if h else 0


def _at(s: dict[str, Any], k: int) -> dict[str, Any]:
    """Chamber k's skin pressure in one history step (kPa; transmission = skin / chamber)."""
    p = s[f"p{k}_mmHg"] * MMHG_KPA
    mean, peak, sensor = s[f"skin_mean_{k}_kPa"], s[f"skin_peak_{k}_kPa"], s[f"sensor_{k}_kPa"]
    return {"t_s": s["t"], "chamber_pressure_kPa": p, "skin_mean_kPa": mean, "skin_mean_mmHg": mean / MMHG_KPA,
            "skin_peak_kPa": peak, "sensor_kPa": sensor, "sensor_mmHg": sensor / MMHG_KPA,
            "transmission_mean": mean / p if p else None, "transmission_sensor": sensor / p if p else None,
            "footprint_mm2": 1e3 * s[f"skin_force_{k}_N"] / mean if mean else None}


def gradient(s: dict[str, Any], n: int, centres: list[float]) -> list[float]:
    """The skin's mean pressure from chamber to chamber along the leg, mmHg/cm (+ = rising toward
    the knee): (mean_{k+1} - mean_k) / (x_{k+1} - x_k)."""
    m = [s[f"skin_mean_{k}_kPa"] / MMHG_KPA for k in range(1, n + 1)]
    return [10.0 * (m[k + 1] - m[k]) / (centres[k + 1] - centres[k]) for k in range(n - 1)]


def cuff_record(run: dict[str, Any], centres: list[float], contact_area: dict[int, float]) -> dict[str, Any]:
    """Per chamber: when it reaches 120 mmHg itself, and when all are full; the gradient along
    the leg then; ``contact_area``: the compressed skin under each chamber (mm^2, whole ring) at
    the all-full state, from its interface_skin_contact_<k>.csv."""
    h = run.get("history", [])
    n = n_chambers(h)
    rec: dict[str, Any] = {**run_info(run), "chambers": {}}
    full = next((s for s in h if all(s[f"p{k}_mmHg"] >= P_TARGET_MMHG - 1e-9 for k in range(1, n + 1))), None)
    for k in range(1, n + 1):
        own = next((s for s in h if s[f"p{k}_mmHg"] >= P_TARGET_MMHG - 1e-9), None)
        c: dict[str, Any] = {"centre_x_mm": centres[k - 1], "reached_120mmHg": own is not None}
        if own is not None:
            # every chamber's pressure then (load stepping lands on the kinks of the sequence; a
            # run by arc length lands near them, and the next chamber may have begun to rise)
            c["at_own_120mmHg"] = {**_at(own, k), "chambers_mmHg": [own[f"p{j}_mmHg"] for j in range(1, n + 1)]}
        if full is not None:
            c["all_full"] = {**_at(full, k), "contact_area_mm2": contact_area.get(k)}
        rec["chambers"][str(k)] = c
    rec["all_full_t_s"] = full["t"] if full else None
    if full is not None:
        rec["gradient_all_full_mmHg_per_cm"] = gradient(full, n, centres)
    return rec


def contact_areas(folder: Path, n: int, scale: float = 2.0) -> dict[int, float]:
    """The skin area under each chamber that is pressed (pressure > 0), mm^2 (x ``scale``, the
    half ring), at the state the interface CSVs hold (the largest total pressure: all full)."""
    out = {}
    for k in range(1, n + 1):
        f = folder / f"interface_skin_contact_{k}.csv"
        if f.exists():
            d = np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2)
            out[k] = float(scale * d[d[:, 7] > 0.0, 6].sum())
    return out


# ---------------------------------------------------------------- agreement
def sensor_vs_chamber(h: list[dict[str, Any]], ks: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """(sensor, chamber pressure) in mmHg at every step of the cycle with the chamber inflated."""
    pairs = [(s[f"sensor_{k}_kPa"] / MMHG_KPA, s[f"p{k}_mmHg"]) for s in h for k in ks if s[f"p{k}_mmHg"] > 0]
    a = np.array(pairs).reshape(-1, 2)
    return a[:, 0], a[:, 1]


def _first_top(p: np.ndarray) -> int:
    """The first step at the path's top (within 1e-9 of it): the rising branch ends there."""
    return int(np.argmax(p >= p.max() - 1e-9 * max(abs(p.max()), 1.0)))


def at_equal_pressure(ha: list[dict[str, Any]], hb: list[dict[str, Any]], k: int,
                      key: str) -> tuple[np.ndarray, np.ndarray]:
    """Chamber k's ``key`` in run a at each of its inflated steps, and in run b at the same chamber
    pressure on the same branch (rising or falling), linearly interpolated in b's steps: the two
    models compared at equal chamber pressure, each with its neighbours as its own timing has them."""
    def branch(h: list[dict[str, Any]], rising: bool) -> tuple[np.ndarray, np.ndarray]:
        p = np.array([0.0] + [s[f"p{k}_mmHg"] for s in h])
        v = np.array([0.0] + [s[key] for s in h])
        top = _first_top(p)
        sel = slice(0, top + 1) if rising else slice(top, None)
        pp, vv = p[sel], v[sel]
        order = np.argsort(pp)
        return pp[order], vv[order]

    xs, ys = [], []
    top_a = _first_top(np.array([s[f"p{k}_mmHg"] for s in ha]))
    for i, s in enumerate(ha):
        p = s[f"p{k}_mmHg"]
        if p <= 0:
            continue
        pb, vb = branch(hb, rising=i <= top_a)
        if not pb[0] - 1e-9 * pb[-1] <= p <= pb[-1] * (1 + 1e-9):
            continue  # b never reached this pressure on this branch (a run that ended short)
        xs.append(s[key])
        ys.append(float(np.interp(p, pb, vb)))
    return np.array(xs), np.array(ys)


def agreement(runs: dict[str, dict[str, Any]], name_a: str, name_b: str) -> dict[str, Any]:
    """Bland-Altman (bias, 95 % limits) and ICC(3,1): the FEM sensor against the chamber pressure
    over the cycle (the gastrocnemius chamber, and all chambers pooled) per model, and Model A
    against Model B at equal chamber pressure (sensor and skin mean, all chambers pooled); mmHg."""
    from analysis.agreement import bland_altman, icc_3_1

    def stats(a: np.ndarray, b: np.ndarray, what: str) -> dict[str, Any]:
        ba = bland_altman(a, b)
        return {"what": what, "n": ba.n, "bias_mmHg": ba.bias, "sd_mmHg": ba.sd, "lower_mmHg": ba.lower,
                "upper_mmHg": ba.upper, "icc_3_1": icc_3_1(np.c_[a, b])}

    def usable(name: str) -> bool:
        return len(runs.get(name, {}).get("history", [])) > 2 and runs[name].get("status") in ("completed",
                                                                                               "incomplete")

    def note(name: str) -> str:
        r = runs[name]
        return "" if r.get("status") == "completed" else f" (converged steps only: the run ended at t = " \
            f"{r['history'][-1]['t']:g} s)"

    out: dict[str, Any] = {}
    for name in (name_a, name_b):
        if not usable(name):
            continue
        h = runs[name]["history"]
        n = n_chambers(h)
        a, b = sensor_vs_chamber(h, [GASTROCNEMIUS])
        if len(a) > 1:
            out[f"{name}: sensor vs chamber, chamber {GASTROCNEMIUS}"] = stats(
                a, b, f"sensor - chamber pressure, chamber {GASTROCNEMIUS} (gastrocnemius), every inflated step"
                + note(name))
        a, b = sensor_vs_chamber(h, list(range(1, n + 1)))
        out[f"{name}: sensor vs chamber, all chambers"] = stats(
            a, b, "sensor - chamber pressure, all chambers pooled, every inflated step" + note(name))
    if usable(name_a) and usable(name_b):
        ha, hb = runs[name_a]["history"], runs[name_b]["history"]
        n = n_chambers(ha)
        for key, label in (("sensor_{k}_kPa", "sensor"), ("skin_mean_{k}_kPa", "skin mean")):
            pairs = [at_equal_pressure(ha, hb, k, key.format(k=k)) for k in range(1, n + 1)]
            a = np.concatenate([p[0] for p in pairs]) / MMHG_KPA
            b = np.concatenate([p[1] for p in pairs]) / MMHG_KPA
            out[f"Model A vs Model B: {label}"] = stats(
                a, b, f"{label}, A - B at equal chamber pressure (rise and fall), all chambers pooled"
                + note(name_a) + note(name_b))
    return out


def main(argv: list[str] | None = None) -> int:
    from studies.leg_figures import figures

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--np", type=int, default=2, help="MPI ranks per run")
    ap.add_argument("--out", type=Path, default=Path("results/cuff"))
    ap.add_argument("--only", nargs="*", help="run only these run names")
    ap.add_argument("--summary-only", action="store_true",
                    help="rebuild the summary and figures from the run folders there, whatever made them")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    wanted = runs_wanted()
    runs: dict[str, dict[str, Any]] = {}
    for name, (scene, fid) in wanted.items():
        if args.summary_only:
            if (args.out / name / "sidecar.json").exists():
                runs[name] = folder_record(scene, args.out / name)
            continue
        if args.only is not None and name not in args.only:
            continue
        print(f"[leg] {name}: {scene} ({fid}, {args.np} ranks)", flush=True)
        runs[name] = load_record(scene, args.out / name, fid) or run_case(scene, args.out / name, fid, args.np)
        r = runs[name]
        how = "reused" if r.get("resumed") else f"{r['wall_s']:.0f} s"
        print(f"[leg]   {r.get('status', r.get('error'))}: {r.get('message', '')} ({how})", flush=True)
    what = ("the skin's pressure under each chamber at 120 mmHg (kPa; mmHg where named); transmission = skin / "
            "chamber pressure; the sensor is a 12.7 mm disc on the skin under the chamber's centre; gradients "
            "along the leg in mmHg/cm from chamber centre to chamber centre")
    summary: dict[str, Any] = {"what": what, "gastrocnemius_chamber": GASTROCNEMIUS, "runs": {}}
    for n, r in runs.items():
        side = args.out / n / "sidecar.json"
        geo = json.loads(side.read_text())["geometry"] if side.exists() else {}
        entry: dict[str, Any] = {"scene": str(wanted[n][0]), "fidelity": wanted[n][1]}
        if geo.get("model") == "B":
            from geometry.leg import chamber_centres

            centres = chamber_centres("B", geo["chambers"], geo["chamber_width_mm"], geo["gap_mm"])
            h = r.get("history", [])
            entry.update(cuff_record(r, centres, contact_areas(args.out / n, n_chambers(h))))
        else:
            entry.update(run_info(r))
            entry["chambers"] = {"1": chamber_record(r)}
        summary["runs"][n] = entry
    for n in runs:
        if n.endswith("_fast") and n.replace("_fast", "_coarse") in runs:
            a = summary["runs"][n]["chambers"]["1"].get("skin_mean_kPa")
            b = summary["runs"][n.replace("_fast", "_coarse")]["chambers"]["1"].get("skin_mean_kPa")
            if a and b:
                summary["runs"][n]["mesh_change_coarse_to_fast_rel"] = a / b - 1.0
    summary["agreement"] = agreement(runs, "leg_cuffA_sylgard184_coarse", "leg_cuffB_sylgard184_coarse")
    (args.out / "leg_summary.json").write_text(json.dumps(summary, indent=1))
    figures(runs, summary, args.out)
    print(f"[leg] summary -> {args.out / 'leg_summary.json'}")
    # a run that ended short (exit 3) is a reported result, not a failed study
    failed = [n for n, r in runs.items() if r.get("status") not in ("completed", "stopped", "incomplete")]
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
