"""``fem progress OUT``: how far a checkpointed run has got, and an estimate of what is left.

A run started with ``fem run SCENE --out OUT --checkpoint`` rewrites ``OUT.checkpoint/state.npz``
after every converged step (``fem.checkpoint``).  This reads that file in one process, without
MPI or dolfinx, so it can be asked while the run goes on (the file is replaced whole, never
written in place), or after a scheduler cut the run off.

What it reports is read, not modelled: the steps, the load and the quantities of the last one,
the Newton iterations, the segments (one per process that worked on the path) and their wall
time.  The one estimate is labelled as such: the steps left at the current step size to the end
of the ramp or to the first ``[[stop]]`` the quantities' recent trend reaches (a straight line
through the last three steps), times the median wall time of the last five steps.
"""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .checkpoint import FILE, checkpoint_folder
from .errors import SceneError

RECENT = 5  # steps whose median wall time prices the steps left
TREND = 3  # steps whose straight line extrapolates a stop quantity


@dataclass
class Progress:
    scene: str
    fidelity: str
    file: str
    steps: int
    t: float
    t_end: float
    dt: float  # the next step, as a fraction of the path
    last: dict[str, float]  # the last converged step's quantities
    newton_iterations: int  # every iteration, failed attempts included
    newton_in_converged_steps: int
    median_newton_per_step: float
    failed_attempts: int
    stepping_s: float  # over all segments
    segments: list[dict[str, Any]]
    recent_s_per_step: float
    recent_s_per_iteration: float
    # the estimate: where the run ends (t_end or a [[stop]]), the steps and the time to it
    ends_at: str = ""
    t_target: float = math.nan
    steps_left: int | None = None
    eta_s: float | None = None
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        values = ", ".join(f"{k}={v:.6g}" for k, v in self.last.items())
        lines = [f"{self.scene} [{self.fidelity}]: {self.steps} converged steps, t={self.t:.6g} of {self.t_end:g} "
                 f"(next dt={self.dt:g})",
                 f"  last step: {values}",
                 f"  Newton: {self.newton_iterations} iterations ({self.newton_in_converged_steps} in converged steps, "
                 f"median {self.median_newton_per_step:g} per step), {self.failed_attempts} failed attempt(s)",
                 f"  stepping: {self.stepping_s / 3600:.2f} h over {len(self.segments)} segment(s); the last "
                 f"{min(RECENT, self.steps)} steps {self.recent_s_per_step:.0f} s each (median), "
                 f"{self.recent_s_per_iteration:.1f} s per Newton iteration"]
        for i, g in enumerate(self.segments, 1):
            lines.append(f"    segment {i}: steps {g['steps'][0]}-{g['steps'][1]}, {g['ranks']} rank(s), "
                         f"{g['stepping_s'] / 3600:.2f} h, commit {g.get('commit') or '?'}")
        if self.steps_left is not None and self.eta_s is not None:
            lines.append(f"  estimate: {self.steps_left} more step(s) to {self.ends_at} (t~{self.t_target:.4g}), "
                         f"about {self.eta_s / 3600:.1f} h at the recent pace")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _stop_side(stop: dict[str, Any]) -> tuple[str, Any]:
    """A stop's side and threshold: ("above", level) or ("below", level)."""
    return ("above", stop["above"]) if "above" in stop else ("below", stop.get("below"))


def _stop_target(stop: dict[str, Any], steps: list[dict[str, Any]]) -> float | None:
    """The load t at which the straight line through the last steps' quantity reaches the stop's
    threshold, if the quantity is recorded and heads there."""
    name = stop.get("qoi")
    key, level = _stop_side(stop)
    pts = [(s["t"], s["values"][name]) for s in steps[-TREND:] if name in s.get("values", {})]
    if level is None or len(pts) < 2:
        return None
    t, q = np.array(pts).T
    slope, icpt = np.polyfit(t, q, 1)
    q_now = q[-1]
    if (key == "above" and q_now > level) or (key == "below" and q_now < level):
        return float(t[-1])
    if slope == 0 or (key == "above") != (slope > 0):
        return None
    return float((level - icpt) / slope)


def read_progress(out: Path) -> Progress:
    """The progress of the checkpointed run on ``out`` (SceneError if it has no checkpoint)."""
    from scenes import scene_from_dict

    path = checkpoint_folder(Path(out)) / FILE
    if not path.is_file():
        raise SceneError(f"progress: {path} does not exist (no run on --out {out} was checkpointed, "
                         "or it has finished and removed it)")
    try:
        with np.load(path) as z:
            record = json.loads(bytes(z["record"]).decode())
    except (OSError, ValueError, KeyError) as exc:
        raise SceneError(f"progress: {path} is not readable ({exc})") from exc
    ident, meta = record["identity"], record["meta"]
    snap = meta["path"]
    steps = snap["steps"]
    scene = scene_from_dict(ident["scene_data"], path=str(path))
    converged_its = [s["newton_iterations"] for s in steps]
    recent = steps[-RECENT:]
    recent_wall = statistics.median(s["wall_s"] for s in recent) if recent else math.nan
    recent_its = sum(s["newton_iterations"] for s in recent)
    segments = [{"steps": g["steps"], "ranks": g["ranks"], "stepping_s": g["stepping_s"],
                 "commit": (g.get("project") or {}).get("git_commit", "")[:7]} for g in meta.get("segments", [])]
    prog = Progress(
        scene=scene.name, fidelity=ident["fidelity"].get("name", ""), file=str(path), steps=len(steps),
        t=snap["t"], t_end=scene.t_end, dt=snap["dt"], last=dict(steps[-1]["values"]) if steps else {},
        newton_iterations=snap["total_its"], newton_in_converged_steps=sum(converged_its),
        median_newton_per_step=statistics.median(converged_its) if converged_its else math.nan,
        failed_attempts=snap["fails"], stepping_s=sum(g["stepping_s"] for g in segments), segments=segments,
        recent_s_per_step=recent_wall,
        recent_s_per_iteration=sum(s["wall_s"] for s in recent) / recent_its if recent_its else math.nan)
    # the estimate: the nearer of the ramp's end and the stops the trend reaches
    targets = [(scene.t_end, f"the end of the ramp (t={scene.t_end:g})")]
    for stop in ident["scene_data"].get("stop", []):
        t_hit = _stop_target(stop, steps)
        which, level = _stop_side(stop)
        if t_hit is not None:
            targets.append((t_hit, f"the stop {stop['qoi']} {which} {level:g}"))
        else:
            prog.notes.append(f"the stop {stop['qoi']} {which} {level}: no trend toward it in the last "
                              f"{TREND} steps, not estimated")
    t_target, prog.ends_at = min(targets)
    prog.t_target = min(max(t_target, prog.t), scene.t_end)
    span = scene.t_end  # fem run ramps t from 0; dt is a fraction of the path
    if prog.dt > 0 and span > 0 and steps:
        prog.steps_left = max(0, math.ceil((prog.t_target - prog.t) / (prog.dt * span) - 1e-9))
        prog.eta_s = prog.steps_left * recent_wall
    return prog


def progress_json(prog: Progress) -> str:
    return json.dumps(dataclasses.asdict(prog), indent=1, default=float)
