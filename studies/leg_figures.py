"""The figures of ``make leg`` (``studies.leg``), from its runs and summary, into ``results/cuff/``:

* ``leg_skin_pressure.png``: one chamber: its skin pressure on the unrolled skin, and the skin
  pressure against the chamber pressure;
* ``leg_sequence.png``: Model B's sequence (Model A's inflation where B was not run): the skin's
  mean pressure under each chamber along the leg at each step, and per chamber over the cycle;
* ``leg_skin_map.png``: the skin's pressure on the unrolled leg at the largest total pressure;
* ``leg_render.png``: the wrapped cuff inflated (``studies.leg_render``, its own process).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

MMHG_KPA = 0.133322387415


def _unrolled(folder: Path, names: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(x along the leg, s around it from the chambers' centre line, pressure kPa) of the facets in
    the interface CSVs ``names`` of a run folder."""
    paths = [folder / f for f in names if (folder / f).exists()]
    if not paths:
        return None
    R = json.loads((folder / "sidecar.json").read_text())["geometry"]["skin_radius_mm"]
    d = np.vstack([np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2) for f in paths])
    return d[:, 0], R * np.arctan2(d[:, 1], d[:, 2]), d[:, 7]


def single_chamber(runs: dict[str, dict[str, Any]], out: Path, p_target_kPa: float) -> None:
    import matplotlib.pyplot as plt

    fast = [n for n in runs if n.startswith("leg_chamber") and n.endswith("_fast")
            and (out / n / "interface_skin_contact.csv").exists()]
    if not fast:
        return
    x, s, p = _unrolled(out / fast[0], ["interface_skin_contact.csv", "interface_skin_strap.csv"])
    fig, (ax_m, ax_p) = plt.subplots(1, 2, figsize=(13, 4.8), gridspec_kw={"width_ratios": [2.2, 1]})
    sc = ax_m.scatter(s, x, c=p, s=22, marker="s", cmap="viridis", vmin=0.0, vmax=np.percentile(p, 99))
    fig.colorbar(sc, ax=ax_m, label="skin pressure [kPa]")
    ax_m.set(xlabel="around the leg from the chamber's centre [mm]", ylabel="along the leg [mm]",
             title="the skin at 120 mmHg, quarter ring: chamber to 95 mm, then seam and strap")
    for n, run in runs.items():
        h = run.get("history", [])
        if n.startswith("leg_chamber") and h:
            pc = [0.0] + [st["pressure_mmHg"] * MMHG_KPA for st in h]
            ax_p.plot(pc, [0.0] + [st["skin_mean_kPa"] for st in h], "-", label=f"{n}: mean")
            ax_p.plot(pc, [0.0] + [st["sensor_kPa"] for st in h], "--", label=f"{n}: sensor")
    ax_p.plot([0, p_target_kPa], [0, p_target_kPa], "k:", lw=0.8, label="skin = chamber")
    ax_p.set(xlabel="chamber pressure [kPa]", ylabel="skin pressure under the chamber [kPa]")
    ax_p.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "leg_skin_pressure.png", dpi=120)
    plt.close(fig)


def sequence(runs: dict[str, dict[str, Any]], summary: dict[str, Any], out: Path, b: str, a: str) -> None:
    import matplotlib.pyplot as plt

    hb = runs.get(b, {}).get("history", [])
    if not hb:
        return
    rec = summary["runs"][b]
    ks = sorted(rec["chambers"], key=int)
    xs = [rec["chambers"][k]["centre_x_mm"] for k in ks]
    fig, (ax_x, ax_t) = plt.subplots(1, 2, figsize=(13, 4.8))
    cmap = plt.get_cmap("viridis")
    t_end = hb[-1]["t"]
    for st in hb:
        ax_x.plot(xs, [st[f"skin_mean_{k}_kPa"] / MMHG_KPA for k in ks], "-o", ms=3, lw=0.9,
                  color=cmap(st["t"] / t_end))
    ha = runs.get(a, {}).get("history", []) if a else []
    full_a = next((st for st in ha if all(st[f"p{k}_mmHg"] >= 120 - 1e-9 for k in ks)), None)
    if full_a:
        ax_x.plot(xs, [full_a[f"skin_mean_{k}_kPa"] / MMHG_KPA for k in ks], "k--", lw=1.2,
                  label="Model A, all at 120 mmHg")
        ax_x.legend(fontsize=7)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, t_end))
    fig.colorbar(sm, ax=ax_x, label="time in the cycle [s]")
    model = json.loads((out / b / "sidecar.json").read_text())["scene"]
    ax_x.set(xlabel="chamber centre along the leg, ankle (-) to knee (+) [mm]",
             ylabel="skin mean pressure under the chamber [mmHg]", title=f"{model}: the pressure along the leg")
    for i, k in enumerate(ks):
        c = plt.get_cmap("tab10")(i)
        ax_t.plot([st["t"] for st in hb], [st[f"skin_mean_{k}_kPa"] / MMHG_KPA for st in hb], "-", color=c,
                  label=f"chamber {k}")
        ax_t.plot([st["t"] for st in hb], [st[f"p{k}_mmHg"] for st in hb], ":", color=c, lw=0.8)
        if ha:
            ax_t.plot([st["t"] for st in ha], [st[f"skin_mean_{k}_kPa"] / MMHG_KPA for st in ha], "--", color=c,
                      lw=0.7, alpha=0.6)
    ax_t.set(xlabel="time [s]", ylabel="pressure [mmHg]",
             title="skin mean (solid" + (", dashed: Model A" if ha else "") + "), chamber pressure (dotted)")
    ax_t.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "leg_sequence.png", dpi=120)
    plt.close(fig)


def skin_map(runs: dict[str, dict[str, Any]], out: Path, b: str) -> None:
    import matplotlib.pyplot as plt

    if b not in runs:
        return
    names = [f"interface_skin_contact_{k}.csv" for k in range(1, 7)] + ["interface_skin_strap.csv"]
    got = _unrolled(out / b, names)
    if got is None:
        return
    x, s, p = got
    side = json.loads((out / b / "sidecar.json").read_text())
    fig, ax = plt.subplots(figsize=(12, 5))
    sc = ax.scatter(x, s, c=p / MMHG_KPA, s=14, marker="s", cmap="viridis", vmin=0.0,
                    vmax=np.percentile(p / MMHG_KPA, 99))
    fig.colorbar(sc, ax=ax, label="skin pressure [mmHg]")
    ax.set(xlabel="along the leg, ankle (-) to knee (+) [mm]", ylabel="around the leg from the chambers' centre [mm]",
           title=f"{side['scene']}: the skin with all chambers at 120 mmHg "
                 f"(t = {side.get('interface_fields_at_t')} s), half ring")
    fig.tight_layout()
    fig.savefig(out / "leg_skin_map.png", dpi=120)
    plt.close(fig)


def render(out: Path, b: str) -> None:
    """leg_render.png from Model B's peak_state.vtu (all chambers full), in a child process (VTK's
    software OpenGL and this stack do not share a process well; fem.view)."""
    side = out / b / "sidecar.json"
    if not side.exists() or not (out / b / "peak_state.vtu").exists():
        return
    t = json.loads(side.read_text())["peak_state"]["t"]
    title = f"{json.loads(side.read_text())['scene']}, t = {t:g} s: all six chambers at 120 mmHg (half ring mirrored)"
    cmd = [sys.executable, "-m", "studies.leg_render", str(out / b / "peak_state.vtu"), str(out / "leg_render.png"),
           title]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        print(f"[leg] warning: no render ({tail[0]})", flush=True)


def figures(runs: dict[str, dict[str, Any]], summary: dict[str, Any], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    b, a = "leg_cuffB_sylgard184_coarse", "leg_cuffA_sylgard184_coarse"
    single_chamber(runs, out, 120.0 * MMHG_KPA)
    # Model B's sequence where it was run, else Model A's inflation (all chambers together)
    six = [n for n in (b, a) if runs.get(n, {}).get("history") and "chambers" in summary["runs"].get(n, {})]
    if six:
        sequence(runs, summary, out, six[0], a if six[0] == b else "")
    # the skin map reads the interface CSVs of the largest total pressure, the render a VTU of
    # that state (Model B's all-full state is Model A's at 24 s: an elastic, quasi-static path)
    full = [n for n in (b, a) if n in runs and (out / n / "interface_skin_contact_6.csv").exists()
            and summary["runs"].get(n, {}).get("all_full_t_s") is not None]
    if full:
        skin_map(runs, out, full[0])
    state = [n for n in (b, a) if n in runs and (out / n / "peak_state.vtu").exists()]
    if state:
        render(out, state[0])
