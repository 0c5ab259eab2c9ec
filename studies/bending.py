"""``make bending``: the fiber-reinforced bending actuator study (Sun et al. 2022).

Runs the six free-bending and six block-force scenes of ``cases/bending/`` (each as its own
``mpirun -n NP python -m fem run`` process), then writes into ``results/bending/``:

* ``summary.json`` / ``summary.md``: one record per profile and silicone with p90, p180, the
  experimental p180, the block force and the maximum deflection at 25/50/75/100 % of the
  experimental p180, the fidelity, DOFs, wall times and Newton iterations;
* ``free_bending.png``, ``block_force.png``, ``deflection.png``: the profiles and silicones compared;
* with ``--sensitivity``: ``sensitivity.json`` / ``.md``, how p180 and the block force move
  when one assumed input changes by a stated amount (8-10-16, Dragon Skin 10).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from analytic.compare import EXPERIMENT_P180_KPA, PROFILES, SILICONES

CASES = Path("cases/bending")
FRACTIONS = (0.25, 0.5, 0.75, 1.0)


def run_case(scene: Path, out: Path, fidelity: str, ranks: int) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "fem", "run", str(scene), "--fidelity", fidelity, "--out", str(out), "--quiet"]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1"}
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    rec: dict[str, Any] = {"scene": str(scene), "exit_code": proc.returncode, "wall_s": time.perf_counter() - t0}
    if proc.returncode not in (0, 3):
        lines = proc.stderr.strip().splitlines()
        rec["error"] = next((ln for ln in lines if ln.startswith("error:")), lines[-1] if lines else "?")
        return rec
    side = json.loads((out / "sidecar.json").read_text())
    rec.update(status=side["status"], message=side["message"], dofs=side["mesh"]["dofs"],
               newton_iterations=side["newton_iterations_total"], steps=side["steps"],
               solve_s=side["wall_s"]["solve_s"], ranks=side["ranks"])
    rec["history"] = json.loads((out / "history.json").read_text())["steps"]
    return rec


def crossing(p: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """First pressure at which y reaches ``level`` (linear interpolation), None if never."""
    above = np.flatnonzero(y >= level)
    if above.size == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(p[0])
    return float(np.interp(level, y[i - 1: i + 1], p[i - 1: i + 1]))


def at_pressures(p: np.ndarray, y: np.ndarray, targets: list[float]) -> dict[str, float | str]:
    out: dict[str, float | str] = {}
    for t in targets:
        out[f"{t:g}"] = float(np.interp(t, p, y)) if len(p) and p[-1] >= t else "not reached"
    return out


def summarize(runs: dict[tuple[str, str, str], dict[str, Any]], fidelity: str, out: Path) -> list[dict[str, Any]]:
    records = []
    for profile in PROFILES:
        for silicone in SILICONES:
            p_exp = EXPERIMENT_P180_KPA[(profile, silicone)]
            free, block = runs.get((profile, silicone, "free")), runs.get((profile, silicone, "block"))
            rec: dict[str, Any] = {"profile": profile, "material": silicone, "fidelity": fidelity,
                                   "exp_p180_kPa": p_exp, "p90_kPa": None, "p180_kPa": None}
            if free and "history" in free:
                h = free["history"]
                p = np.array([0.0] + [s["pressure_kPa"] for s in h])
                a = np.array([0.0] + [s["tip_angle_deg"] for s in h])
                rec.update(p90_kPa=crossing(p, a, 90.0), p180_kPa=crossing(p, a, 180.0),
                           max_angle_deg=float(a.max()), free_status=free["status"], free_message=free["message"],
                           free_wall_s=free["wall_s"], free_dofs=free["dofs"],
                           free_newton_iterations=free["newton_iterations"])
            else:
                rec["free_status"] = (free or {}).get("error", "not run")
            targets = [round(f * p_exp, 3) for f in FRACTIONS]
            if block and "history" in block:
                h = block["history"]
                p = np.array([0.0] + [s["pressure_kPa"] for s in h])
                rec.update(block_force_N_at=at_pressures(p, np.array([0.0] + [s["block_force_N"] for s in h]), targets),
                           max_deflection_mm_at=at_pressures(
                               p, np.array([0.0] + [s["max_deflection_mm"] for s in h]), targets),
                           block_status=block["status"], block_message=block["message"],
                           block_p_reached_kPa=float(p[-1]), block_wall_s=block["wall_s"],
                           block_dofs=block["dofs"], block_newton_iterations=block["newton_iterations"])
            else:
                rec.update(block_force_N_at=None, max_deflection_mm_at=None,
                           block_status=(block or {}).get("error", "not run"))
            records.append(rec)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(records, indent=1))
    lines = ["# Bending actuator: FEM vs experiment (Sun et al. 2022)", "",
             f"fidelity: {fidelity}; block force and deflection at 25/50/75/100 % of the experimental p180", "",
             "| profile | silicone | p90 kPa | p180 kPa | exp p180 kPa | block force N | max deflection mm |"
             " free run | block run |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def fmt(v: Any) -> str:
        if v is None:
            return "missing"
        if isinstance(v, dict):
            return " / ".join(f"{x:.3g}" if isinstance(x, float) else "n.r." for x in v.values())
        return f"{v:.1f}" if isinstance(v, float) else str(v)

    for r in records:
        lines.append(f"| {r['profile']} | {r['material']} | {fmt(r['p90_kPa'])} | {fmt(r['p180_kPa'])} | "
                     f"{r['exp_p180_kPa']:.0f} | {fmt(r['block_force_N_at'])} | {fmt(r['max_deflection_mm_at'])} | "
                     f"{r.get('free_status')} {r.get('free_wall_s', 0):.0f} s | "
                     f"{r.get('block_status')} {r.get('block_wall_s', 0):.0f} s |")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    plots(runs, out)
    return records


def plots(runs: dict[tuple[str, str, str], dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"8-10-16": "-", "8-14-16": "--"}
    colours = {"ecoflex_0030": "tab:blue", "dragon_skin_10": "tab:orange", "dragon_skin_20": "tab:green"}
    for kind, key, ylabel, fname in (("free", "tip_angle_deg", "bending angle [deg]", "free_bending.png"),
                                     ("block", "block_force_N", "block force [N]", "block_force.png"),
                                     ("block", "max_deflection_mm", "max deflection [mm]", "deflection.png")):
        fig, ax = plt.subplots(figsize=(7, 5))
        for (profile, silicone, k), run in sorted(runs.items()):
            if k != kind or "history" not in run:
                continue
            h = run["history"]
            ax.plot([0.0] + [s["pressure_kPa"] for s in h], [0.0] + [s[key] for s in h], styles[profile],
                    color=colours[silicone], label=f"{profile} {silicone}")
            if kind == "free":
                ax.plot([EXPERIMENT_P180_KPA[(profile, silicone)]], [180.0], "s", color=colours[silicone],
                        mfc="none" if profile == "8-10-16" else colours[silicone])
        ax.set_xlabel("pressure [kPa]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        if kind == "free":
            ax.set_title("free bending (squares: experiment, 180 deg)")
        fig.tight_layout()
        fig.savefig(out / fname, dpi=120)
        plt.close(fig)


def sensitivity_variants(base: Path, out: Path) -> dict[str, Path]:
    """Scene files that change one assumed input by a stated amount (+20 %)."""
    from materials.presets import preset

    p = preset("dragon_skin_10")
    stiffer = {"law": "power_law", "a_kPa": 1.2 * p["a_kPa"], "b": p["b"], "c_kPa": 1.2 * p["c_kPa"], "d": p["d"]}
    changes = {
        "length_plus20pct": "[geometry]\nlength_mm = 120.0\n",
        "scl_E_plus20pct": "[materials.scl]\nfibers = [{ E_MPa = 120.0, direction = \"x\", tension_only = true },"
                      " { E_MPa = 120.0, direction = \"z\", tension_only = true }]\n",
        "fiber_E_plus20pct": "[materials.fiber]\nfibers = [{ E_MPa = 120.0, direction = \"square_hoop_x\" }]\n",
        "silicone_a_c_plus20pct": "".join(
            f"[materials.{r}]\npreset = \"\"\nlaw = \"power_law\"\n" + "".join(
                f"{k} = {v}\n" for k, v in stiffer.items() if k != "law") for r in ("inner", "outer", "fiber", "scl")),
    }
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for name, body in changes.items():
        for kind in ("free", "block"):
            f = out / f"{name}_{kind}.toml"
            rel = os.path.relpath(base.parent / f"8-10-16_dragon_skin_10_{kind}.toml", out)
            f.write_text(f"[scene]\nextends = \"{rel}\"\nname = \"sens_{name}_{kind}\"\n"
                         f"description = \"sensitivity: {name}\"\n\n{body}")
            files[f"{name}_{kind}"] = f
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.bending")
    ap.add_argument("--fidelity", default="fast")
    ap.add_argument("--np", type=int, default=2, help="MPI ranks per run")
    ap.add_argument("--out", type=Path, default=Path("results/bending"))
    ap.add_argument("--only", nargs="*", default=None, help="profile_silicone_kind names to run")
    ap.add_argument("--sensitivity", action="store_true")
    ap.add_argument("--summary-only", action="store_true", help="re-read existing result folders")
    args = ap.parse_args(argv)
    runs: dict[tuple[str, str, str], dict[str, Any]] = {}
    for profile in PROFILES:
        for silicone in SILICONES:
            for kind in ("free", "block"):
                name = f"{profile}_{silicone}_{kind}"
                folder = args.out / name
                if args.summary_only or (args.only is not None and name not in args.only):
                    if (folder / "sidecar.json").exists():
                        side = json.loads((folder / "sidecar.json").read_text())
                        runs[(profile, silicone, kind)] = {
                            "status": side["status"], "message": side["message"], "dofs": side["mesh"]["dofs"],
                            "newton_iterations": side["newton_iterations_total"],
                            "wall_s": side["wall_s"]["total_s"],
                            "history": json.loads((folder / "history.json").read_text())["steps"]}
                    continue
                rec = run_case(CASES / f"{name}.toml", folder, args.fidelity, args.np)
                print(f"{name}: {rec.get('status', rec.get('error'))} {rec.get('message', '')} "
                      f"({rec['wall_s']:.0f} s)", flush=True)
                runs[(profile, silicone, kind)] = rec
    summarize(runs, args.fidelity, args.out)
    print((args.out / "summary.md").read_text())
    if args.sensitivity:
        sensitivity(args)
    return 0


def sensitivity(args: argparse.Namespace) -> None:
    base = CASES / "base_free.toml"
    files = sensitivity_variants(base, args.out / "sensitivity" / "scenes")
    ref = json.loads((args.out / "summary.json").read_text())
    ref_rec = next(r for r in ref if r["profile"] == "8-10-16" and r["material"] == "dragon_skin_10")
    rows = [{"change": "reference", "p180_kPa": ref_rec["p180_kPa"],
             "block_force_N_at_75kPa": _force_at(args.out / "8-10-16_dragon_skin_10_block", 75.0)}]
    for name in ("length_plus20pct", "scl_E_plus20pct", "fiber_E_plus20pct", "silicone_a_c_plus20pct"):
        free = run_case(files[f"{name}_free"], args.out / "sensitivity" / f"{name}_free", args.fidelity, args.np)
        block = run_case(files[f"{name}_block"], args.out / "sensitivity" / f"{name}_block", args.fidelity, args.np)
        p180 = None
        if "history" in free:
            h = free["history"]
            p180 = crossing(np.array([0.0] + [s["pressure_kPa"] for s in h]),
                            np.array([0.0] + [s["tip_angle_deg"] for s in h]), 180.0)
        rows.append({"change": name, "p180_kPa": p180, "free_status": free.get("status", free.get("error")),
                     "block_status": block.get("status", block.get("error")),
                     "block_force_N_at_75kPa": _force_at(args.out / "sensitivity" / f"{name}_block", 75.0)})
        print(json.dumps(rows[-1]), flush=True)
    r0 = rows[0]
    for r in rows[1:]:
        for k in ("p180_kPa", "block_force_N_at_75kPa"):
            a, b = r.get(k), r0.get(k)
            r[f"{k}_change_pct"] = 100 * (a / b - 1) if isinstance(a, float) and isinstance(b, float) else None
    (args.out / "sensitivity.json").write_text(json.dumps(rows, indent=1))
    with (args.out / "sensitivity.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=sorted({k for r in rows for k in r}))
        w.writeheader()
        w.writerows(rows)
    md = ["# Sensitivity of the 8-10-16 Dragon Skin 10 actuator to its assumed inputs (each +20 %)", "",
          "| change | p180 kPa | change | block force at 75 kPa, N | change |", "| --- | --- | --- | --- | --- |"]
    for r in rows:
        def f(v: Any) -> str:
            return f"{v:.3g}" if isinstance(v, float) else "-"
        md.append(f"| {r['change']} | {f(r['p180_kPa'])} | {f(r.get('p180_kPa_change_pct'))} % | "
                  f"{f(r['block_force_N_at_75kPa'])} | {f(r.get('block_force_N_at_75kPa_change_pct'))} % |")
    (args.out / "sensitivity.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


def _force_at(folder: Path, p_kPa: float) -> float | None:
    hist = folder / "history.json"
    if not hist.exists():
        return None
    h = json.loads(hist.read_text())["steps"]
    p = np.array([0.0] + [s["pressure_kPa"] for s in h])
    f = np.array([0.0] + [s["block_force_N"] for s in h])
    return float(np.interp(p_kPa, p, f)) if p[-1] >= p_kPa else None


if __name__ == "__main__":
    sys.exit(main())
