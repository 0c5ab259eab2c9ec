"""One study runner: each scene is its own ``[mpirun -n N] python -m fem run`` process, so a
crash, a hang or a non-converged ramp of one scene cannot take a study down.  ``run_many`` fans
scenes out over local workers (one rank each by default: on a small machine, scenes in
parallel beat ranks in parallel)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from fem.launch import failure_line, run_fem

PROCESS_FILE = "process.json"  # run_case's record of the process it ran into a result folder


def run_case(scene: Path, out: Path, fidelity: str, ranks: int = 1, fields: bool = True,
             render: bool = False, checkpoint: bool = False) -> dict[str, Any]:
    """Run one scene; its record holds the exit code, wall time and, for exit 0 or 3 (a ramp
    that ended short), the sidecar's status, message, DOFs, iterations and the history.
    ``render``: the run also writes its picture (deformed.png, final_state.vtu, view.py).
    ``checkpoint``: ``fem run --checkpoint``, so a run cut off resumes from its last converged
    step; the wall time of a resumed run is the sum of its processes' (``segment_wall_s``)."""
    t0 = time.perf_counter()
    proc = run_fem("run", str(scene), "--fidelity", fidelity, "--out", str(out), "--quiet",
                   *([] if render else ["--no-render"]), *([] if fields else ["--no-fields"]),
                   *(["--checkpoint"] if checkpoint else []), ranks=ranks)
    rec: dict[str, Any] = {"scene": str(scene), "exit_code": proc.returncode, "wall_s": time.perf_counter() - t0}
    if proc.returncode not in (0, 3):
        rec["error"] = failure_line(proc.stderr)
        return rec
    folder = written_folder(out, proc.returncode)
    side = json.loads((folder / "sidecar.json").read_text())
    # the process's wall time (start-up and imports included, which the sidecar's total_s is not),
    # kept beside the sidecar so that a later invocation that reads this run reports the same time
    (folder / PROCESS_FILE).write_text(json.dumps({"wall_s": rec["wall_s"], "ranks": ranks,
                                                   "sidecar_total_s": side["wall_s"]["total_s"]}, indent=1))
    rec["folder"] = str(folder)
    rec["wall_s"] += segment_wall_s(side)
    rec.update(status=side["status"], message=side["message"], dofs=side["mesh"]["dofs"],
               newton_iterations=side["newton_iterations_total"], steps=side["steps"],
               solve_s=side["wall_s"]["solve_s"], ranks=side["ranks"],
               git_commit=side.get("project", {}).get("git_commit", "?"))
    rec["history"] = json.loads((folder / "history.json").read_text())["steps"]
    return rec


def written_folder(out: Path, exit_code: int) -> Path:
    """Where ``fem run --out out`` put the run it just made: ``out``, except a ramp that ended
    short (exit 3) beside a complete result, which goes to ``<out>.incomplete`` and leaves the
    complete one in ``out`` (``fem.output.ResultFolder.commit``)."""
    incomplete = out.with_name(out.name + ".incomplete")
    if exit_code == 3 and (incomplete / "sidecar.json").is_file():
        try:
            status = json.loads((out / "sidecar.json").read_text()).get("status")
        except (OSError, ValueError, AttributeError):
            status = None
        if status in ("completed", "stopped"):
            return incomplete
    return out


def segment_wall_s(side: dict[str, Any]) -> float:
    """The wall time of the earlier processes of a run resumed from a checkpoint (their set-up and
    stepping; 0 for a run in one piece)."""
    segments = (side.get("checkpoint") or {}).get("segments") or []
    return sum(g["setup_s"] + g["stepping_s"] for g in segments[:-1])


def result_dir(out: Path) -> Path:
    """The result kept for ``out``: ``out`` if it holds one, else ``<out>.incomplete`` (``out`` if
    neither does).  Where a given run went is its record's ``folder`` (``written_folder``): a short
    run beside a complete result of an earlier scene is in ``<out>.incomplete``."""
    return next((f for f in (out, out.with_name(out.name + ".incomplete")) if (f / "sidecar.json").exists()), out)


def read_sidecar(out: Path) -> dict[str, Any] | None:
    """The sidecar of the run kept for ``out`` (``result_dir``), or None if there is none."""
    try:
        return json.loads((result_dir(out) / "sidecar.json").read_text())
    except (OSError, ValueError):
        return None


def load_record(scene: Path, out: Path, fidelity: str | None = None) -> dict[str, Any] | None:
    """The record of an earlier run of this very scene into ``out``, or into ``<out>.incomplete``
    where a run that ended short is kept (a study that was cut off resumes from its finished
    runs), or None.  The very scene: its resolved data (``extends`` followed), so a change in a
    scene it extends runs it again, and an edit of its comments does not.  Of the fidelities only
    the one the run used counts (editing another preset changes nothing the run computed); given
    ``fidelity``, the run must have used that one, and the scene's default does not count.
    A run that was interrupted with its checkpoint kept (``<out>.checkpoint``) has no record: it
    is to be resumed."""
    from fem.checkpoint import checkpoint_folder
    from scenes import SceneError, load_scene_data

    if (checkpoint_folder(out) / "state.npz").is_file():
        return None
    try:
        data = json.loads(json.dumps(load_scene_data(Path(scene))[0]))
    except (OSError, ValueError, SceneError):
        return None
    # out, and beside it the short run of a scene edited since out's complete one was made
    for folder in (out, out.with_name(out.name + ".incomplete")):
        try:
            side = json.loads((folder / "sidecar.json").read_text())
        except (OSError, ValueError):
            continue
        used = (side.get("fidelity") or {}).get("name")  # None: a sidecar from before it was recorded
        if fidelity is not None and used is not None and used != fidelity:
            continue
        if run_inputs(side.get("scene_data"), used, fidelity) == run_inputs(data, used, fidelity):
            return folder_record(scene, folder, side)
    return None


def run_inputs(data: Any, used: str | None, requested: str | None) -> Any:
    """A scene's resolved data as far as a run of fidelity ``used`` depends on it: the other
    presets dropped, and the default's name too when the fidelity was asked for by name (all of
    it when the run's fidelity is not known)."""
    if not isinstance(data, dict) or used is None:
        return data
    data = {**data, "fidelity": {used: (data.get("fidelity") or {}).get(used)}}
    if requested is not None:
        data["scene"] = {k: v for k, v in (data.get("scene") or {}).items() if k != "fidelity"}
    return data


def folder_record(scene: Path, out: Path, side: dict[str, Any] | None = None) -> dict[str, Any]:
    """The record (as ``run_case`` gives it) of the finished run in ``out``, from its sidecar
    and history, whatever scene made it (``side``: the sidecar, if read already)."""
    side = side or json.loads((out / "sidecar.json").read_text())
    process = out / PROCESS_FILE
    wall = side["wall_s"]["total_s"]
    if process.is_file():  # the wall time run_case measured around the process, if it ran it
        kept = json.loads(process.read_text())
        if kept.get("sidecar_total_s") == wall:  # and the run in the folder is still that one
            wall = kept["wall_s"]
    return {"scene": str(scene), "exit_code": 0 if side["status"] != "incomplete" else 3,
            "wall_s": wall + segment_wall_s(side), "status": side["status"],
            "message": side["message"],
            "dofs": side["mesh"]["dofs"], "newton_iterations": side["newton_iterations_total"],
            "steps": side["steps"], "solve_s": side["wall_s"]["solve_s"], "ranks": side["ranks"], "resumed": True,
            "git_commit": side.get("project", {}).get("git_commit", "?"), "folder": str(out),
            "history": json.loads((out / "history.json").read_text())["steps"]}


def run_many(jobs: list[tuple[Path, Path]] | list[tuple[Path, Path, str]], fidelity: str = "fast", workers: int = 2,
             ranks: int = 1, report: Callable[[str], None] = print, fields: bool = True,
             render: bool = False, checkpoint: Callable[[Path], bool] | None = None) -> list[dict[str, Any]]:
    """Run (scene, out) pairs, or (scene, out, fidelity) triples, on ``workers`` local slots;
    records in the order given.  A job whose ``out`` already holds a finished run of the same
    resolved scene at the same fidelity is not run again (``load_record``); ``checkpoint(out)``
    says which jobs run with ``--checkpoint`` (and so resume mid-path if they were cut off)."""
    def one(job: tuple) -> dict[str, Any]:
        scene, out, *own = job
        fid = own[0] if own else fidelity
        keep = {"checkpoint": True} if checkpoint and checkpoint(out) else {}
        rec = load_record(scene, out, fid) or run_case(scene, out, fid, ranks, fields, render, **keep)
        report(f"  {out.name}: {rec.get('status', rec.get('error'))} ({rec['wall_s']:.0f} s)")
        return rec

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        return list(pool.map(one, jobs))


def curve(rec: dict[str, Any], key: str) -> tuple[np.ndarray, np.ndarray]:
    """(pressure_kPa, key) of a run's history, starting from the unloaded state."""
    h = rec.get("history", [])
    return (np.array([0.0] + [s["pressure_kPa"] for s in h]), np.array([0.0] + [s[key] for s in h]))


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
