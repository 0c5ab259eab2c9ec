"""A parameter sweep as data: a study spec (TOML) over scenes, no Python needed.

    python -m studies.sweep studies/specs/fiber_wall.toml [--workers 2] [--out results/<name>]
    python -m studies.sweep SPEC --count        the number of runs (a job array's size)
    python -m studies.sweep SPEC --task I       run number I only (one task of a job array)

The spec names the scenes each design extends, the geometry values to sweep and the numbers
to report::

    [study]
    name = "fiber_wall"               # results/<name>/
    fidelity = "fast"                 # a fidelity of the scenes, or one defined in [fidelity]
    # overlay = "full_model.toml"     # optional: a partial scene each generated scene extends
                                      # after its base (e.g. the full model of a half model)
    # render = true                   # optional: each run writes deformed.png of its last state

    [[base]]                          # one family member (e.g. a silicone): a scene per run kind
    label = "dragon_skin_10"
    scenes = { free = "../../cases/bending/8-10-16_dragon_skin_10_free.toml" }   # relative to the spec

    [[sweep]]                         # the product of these values; several [[sweep]] tables add
                                      # up; none: the bases as they are (one design, "as_is")
    wc_mm = [8.0]                     # a geometry key, or materials.<region>.<key> (* = every
    wf_mm = { from = 9.5, to = 14.0, steps = 7 }    # region), e.g. "materials.*.kappa_over_mu" = [...]

    [[report]]                        # one number per design and base
    name = "p180_kPa"
    run = "free"
    quantity = "pressure_kPa"
    at = { qoi = "tip_angle_deg", value = 180.0 }   # where that QoI first reaches the value;
                                                    # or how = "max" / "last"

    [add.free]                        # optional: [[qoi]] entries added to the scenes of a run kind
    qoi = [{ name = "strain_max", kind = "max_principal_strain", regions = ["inner"] }]

    [fidelity.coarse]                 # optional: a fidelity added to every generated scene
    mesh_size_mm = 8.0

Each design of each base becomes a scene file ``<out>/scenes/<base>_<kind>_<design>.toml`` that
extends the base scene with the design's geometry and material values; it is checked (``fem.scene``) before
anything runs, so a value the geometry cannot take fails at once with one line naming it.  Runs
go through ``studies.runner.run_many`` (one process per scene, finished runs are resumed).
Writes ``<out>/sweep.json``: per base and design, the values, each run's status and the reports.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import shutil
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from scenes import SceneError

from .runner import crossing, run_many


def _fail(where: str, msg: str) -> SceneError:
    return SceneError(f"{where}: {msg}")


@dataclass(frozen=True)
class Report:
    name: str
    run: str
    quantity: str
    how: str = "at"  # "at" (first crossing of at_qoi = at_value), "max", "last"
    at_qoi: str = ""
    at_value: float | str = math.nan  # a number, or the name of a base's param


@dataclass(frozen=True)
class Spec:
    name: str
    fidelity: str
    description: str
    path: Path
    bases: dict[str, dict[str, Path]]  # label -> run kind -> scene
    params: dict[str, dict[str, float]]  # label -> named numbers a report's ``at.value`` may name
    designs: list[dict[str, float]]
    reports: list[Report]
    add: dict[str, dict[str, Any]] = field(default_factory=dict)
    fidelity_table: dict[str, Any] = field(default_factory=dict)
    overlay: Path | None = None  # a partial scene every generated scene extends after its base
    render: bool = False  # each run writes its picture of the last state (deformed.png, view.py)

    @property
    def runs(self) -> int:
        return len(self.designs) * sum(len(scenes) for scenes in self.bases.values())

    @property
    def kinds(self) -> list[str]:
        return sorted({k for scenes in self.bases.values() for k in scenes})


def _values(where: str, v: Any) -> list[float]:
    if isinstance(v, dict):
        if set(v) != {"from", "to", "steps"}:
            raise _fail(where, "a range is { from = ..., to = ..., steps = N }")
        if not (isinstance(v["steps"], int) and v["steps"] >= 2):
            raise _fail(f"{where}.steps", f"{v['steps']!r} must be an integer >= 2")
        try:
            lo, hi = float(v["from"]), float(v["to"])
        except (TypeError, ValueError):
            raise _fail(where, "from and to must be numbers") from None
        return [round(float(x), 6) for x in np.linspace(lo, hi, v["steps"])]
    if not isinstance(v, list) or not v or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                  for x in v):
        raise _fail(where, f"{v!r} must be a non-empty list of numbers or a range table")
    return [float(x) for x in v]


def load_spec(path: Path) -> Spec:
    """Read and check a study spec; SceneError with one line naming the field on any problem."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SceneError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: malformed TOML ({exc})") from None
    for key in data:
        if key not in ("study", "base", "sweep", "report", "add", "fidelity"):
            raise _fail(f"spec.{key}", "unknown section (expected study, base, sweep, report, add, fidelity)")
    study = data.get("study")
    if not isinstance(study, dict) or not isinstance(study.get("name"), str) or not study["name"]:
        raise _fail("spec.study.name", "missing (the study's name: its result folder)")
    for key in study:
        if key not in ("name", "fidelity", "description", "overlay", "render"):
            raise _fail(f"spec.study.{key}", "unknown key (expected name, fidelity, description, overlay, render)")
    if not isinstance(study.get("render", False), bool):
        raise _fail("spec.study.render", f"{study['render']!r} must be true or false")
    overlay = None
    if "overlay" in study:
        overlay = (path.parent / str(study["overlay"])).resolve()
        if not overlay.is_file():
            raise _fail("spec.study.overlay", f"no scene file {overlay}")
    bases: dict[str, dict[str, Path]] = {}
    params: dict[str, dict[str, float]] = {}
    for i, b in enumerate(data.get("base", [])):
        where = f"spec.base[{i}]"
        if not isinstance(b, dict) or not {"label", "scenes"} <= set(b) <= {"label", "scenes", "params"} or \
                not isinstance(b["scenes"], dict):
            raise _fail(where, "needs label = \"...\" and scenes = { <run kind> = \"scene.toml\", ... } (and params)")
        params[str(b["label"])] = {str(k): float(v) for k, v in b.get("params", {}).items()}
        scenes = {}
        for kind, rel in b["scenes"].items():
            scene = (path.parent / str(rel)).resolve()
            if not scene.is_file():
                raise _fail(f"{where}.scenes.{kind}", f"no scene file {scene}")
            scenes[kind] = scene
        bases[str(b["label"])] = scenes
    if not bases:
        raise _fail("spec.base", "needs at least one [[base]] table")
    designs: list[dict[str, float]] = []
    for i, sw in enumerate(data.get("sweep", [])):
        if not isinstance(sw, dict) or not sw:
            raise _fail(f"spec.sweep[{i}]", "needs geometry keys with lists or ranges of values")
        flat = _flatten(f"spec.sweep[{i}]", sw)
        keys = list(flat)
        axes = [_values(f"spec.sweep[{i}].{k}", flat[k]) for k in keys]
        designs += [dict(zip(keys, combo)) for combo in itertools.product(*axes)]
    if "sweep" not in data:  # no [[sweep]]: the bases as they are (with the overlay), one design
        designs = [{}]
    elif not designs:
        raise _fail("spec.sweep", "needs at least one [[sweep]] table")
    kinds = {k for s in bases.values() for k in s}
    reports = []
    for i, r in enumerate(data.get("report", [])):
        where = f"spec.report[{i}]"
        extra = set(r) - {"name", "run", "quantity", "at", "how"}
        if extra:
            raise _fail(f"{where}.{sorted(extra)[0]}", "unknown key (expected name, run, quantity, at, how)")
        if r.get("run") not in kinds:
            raise _fail(f"{where}.run", f"{r.get('run')!r} is not a run kind of the bases ({', '.join(sorted(kinds))})")
        if "at" in r:
            at = r["at"]
            if not (isinstance(at, dict) and set(at) == {"qoi", "value"}
                    and isinstance(at["value"], (int, float, str))):
                raise _fail(f"{where}.at", "must be { qoi = \"...\", value = a number or a base param's name }")
            if isinstance(at["value"], str) and any(at["value"] not in p for p in params.values()):
                raise _fail(f"{where}.at.value", f"'{at['value']}' is not a param of every [[base]]")
            reports.append(Report(str(r["name"]), r["run"], str(r["quantity"]), "at", str(at["qoi"]), at["value"]))
        elif r.get("how") in ("max", "last"):
            reports.append(Report(str(r["name"]), r["run"], str(r["quantity"]), r["how"]))
        else:
            raise _fail(where, "give at = { qoi, value } or how = \"max\" / \"last\"")
    add = data.get("add", {})
    for kind, table in add.items():
        if kind not in kinds or not isinstance(table, dict) or set(table) - {"qoi"}:
            raise _fail(f"spec.add.{kind}", f"must be a run kind ({', '.join(sorted(kinds))}) with qoi = [...]")
    fid = data.get("fidelity", {})
    if fid and (len(fid) != 1 or not isinstance(next(iter(fid.values())), dict)):
        raise _fail("spec.fidelity", "at most one [fidelity.<name>] table")
    return Spec(study["name"], str(study.get("fidelity", next(iter(fid), "fast"))), str(study.get("description", "")),
                path, bases, params, designs, reports, add, fid, overlay, study.get("render", False))


def _flatten(where: str, table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Sweep keys as dotted paths: a geometry key (``wf_mm``) or ``materials.<region>.<key>``
    (``<region>`` = ``*``: every region of the base scene), written as a quoted or a dotted key."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict) and set(value) != {"from", "to", "steps"}:
            out.update(_flatten(where, value, path + "."))
            continue
        parts = path.split(".")
        if len(parts) != 1 and not (len(parts) == 3 and parts[0] == "materials"):
            raise _fail(f"{where}.{path}", "a sweep key is a geometry key or materials.<region>.<key> "
                                           "(<region> = * for every region)")
        out[path] = value
    return out


def design_id(values: dict[str, float]) -> str:
    """e.g. wc8_wf10p75 for {wc_mm: 8, wf_mm: 10.75}, all_kappa_over_mu1000 for
    {"materials.*.kappa_over_mu": 1000}: an identifier (scene names allow - and _)."""
    def short(k: str) -> str:
        parts = k.split(".")
        return k.removesuffix("_mm") if len(parts) == 1 else ("all" if parts[1] == "*" else parts[1]) + "_" + parts[2]

    return "_".join(f"{short(k)}{v:g}".replace(".", "p").replace("-", "m") for k, v in values.items()) or "as_is"


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def write_scenes(spec: Spec, out: Path) -> dict[tuple[str, str, str], Path]:
    """One scene file per base, run kind and design; every one checked before anything runs."""
    from fem.scene import load_scene

    folder = out / "scenes"
    made = [p for p in (out, folder) if not p.exists()]
    folder.mkdir(parents=True, exist_ok=True)
    files: dict[tuple[str, str, str], Path] = {}
    try:
        _write_scenes(spec, folder, files, load_scene)
    except SceneError:  # a refused spec leaves nothing behind
        for path in files.values():
            path.unlink(missing_ok=True)
        for path in reversed(made):
            shutil.rmtree(path, ignore_errors=True)
        raise
    return files


def _write_scenes(spec: Spec, folder: Path, files: dict, load_scene) -> None:
    for label, scenes in spec.bases.items():
        for kind, base in scenes.items():
            for values in spec.designs:
                did = design_id(values)
                # the spec by its absolute path: the scene text (by which a finished run is found again)
                # must not depend on how the spec was named on the command line
                extends = json.dumps(str(base)) if spec.overlay is None else _toml_value([str(base), str(spec.overlay)])
                lines = ["# generated by studies.sweep from " + str(spec.path.resolve()), "[scene]",
                         f"extends = {extends}", f'name = "{spec.name}_{label}_{kind}_{did}"']
                qois = spec.add.get(kind, {}).get("qoi", [])
                if qois:
                    lines.append('append = ["qoi"]')
                geometry = {k: v for k, v in values.items() if "." not in k}
                if geometry:
                    lines += ["", "[geometry]", *(f"{k} = {v!r}" for k, v in geometry.items())]
                regions: dict[str, dict[str, float]] = {}
                for k, v in values.items():
                    if "." in k:
                        _, region, key = k.split(".")
                        for r in (load_scene(base).materials if region == "*" else [region]):
                            regions.setdefault(r, {})[key] = v
                for r, table in regions.items():
                    lines += ["", f"[materials.{r}]", *(f"{k} = {v!r}" for k, v in table.items())]
                for q in qois:
                    lines += ["", "[[qoi]]", *(f"{k} = {_toml_value(v)}" for k, v in q.items())]
                for name, table in spec.fidelity_table.items():
                    lines += ["", f"[fidelity.{name}]", *(f"{k} = {_toml_value(v)}" for k, v in table.items())]
                path = write_if_changed(folder / f"{label}_{kind}_{did}.toml", "\n".join(lines) + "\n")
                files[(label, kind, did)] = path
                try:
                    load_scene(path).fidelity(spec.fidelity)
                except SceneError as exc:
                    raise SceneError(f"spec design {did} of base {label} ({kind}): {exc}") from None


def write_if_changed(path: Path, text: str) -> Path:
    """Write a generated scene only if its text changed (a finished run of the same text then
    resumes), atomically: the tasks of a job array write the same files at once."""
    if not path.exists() or path.read_text() != text:
        tmp = path.with_name(f".{path.name}.{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


def derived_scene(path: Path, bases: list[Path], body: str, made_by: str) -> Path:
    """A scene at ``path`` that extends ``bases`` (by paths relative to its folder, left to
    right) and adds the TOML ``body``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rel = ", ".join(f'"{os.path.relpath(b, path.parent)}"' for b in bases)
    return write_if_changed(path, f"# made by {made_by}\n[scene]\nextends = [{rel}]\nname = \"{path.stem}\"\n\n{body}")


def value_at(steps: list[dict[str, Any]], x_key: str, level: float, y_key: str) -> float | None:
    """``y_key`` where ``x_key`` first reaches ``level`` from the side it starts on, rising (a
    tip angle) or falling (a tangent eigenvalue to 0), linear between converged steps; None if it
    never does or starts on it (nothing to interpolate from)."""
    x = np.array([s[x_key] for s in steps], dtype=float)
    if not len(x) or x[0] == level:
        return None
    sign = 1.0 if x[0] < level else -1.0
    return crossing(np.array([s[y_key] for s in steps], dtype=float), sign * x, sign * level)


def report_value(rep: Report, steps: list[dict[str, Any]], params: dict[str, float] | None = None) -> float | None:
    if not steps:
        return None
    if rep.how == "last":
        return float(steps[-1][rep.quantity])
    if rep.how == "max":
        return float(max(s[rep.quantity] for s in steps))
    level = (params or {})[rep.at_value] if isinstance(rep.at_value, str) else rep.at_value
    return value_at(steps, rep.at_qoi, level, rep.quantity)


def run_task(spec: Spec, out: Path, task: int) -> dict[str, Any]:
    """Run the sweep's run number ``task`` (0-based, in the order of ``--count``) alone: one task
    of a job array.  A later ``run_sweep`` on the same ``out`` finds it finished."""
    if not 0 <= task < spec.runs:  # before anything is written
        raise SceneError(f"--task {task}: the sweep has runs 0..{spec.runs - 1}")
    paths = list(write_scenes(spec, out).values())
    rec = run_many([(paths[task], out / "runs" / paths[task].stem, spec.fidelity)], workers=1, fields=False,
                   render=spec.render)[0]
    return {"task": task, "run": paths[task].stem, "status": rec.get("status", rec.get("error")),
            "message": rec.get("message", ""), "wall_s": rec["wall_s"]}


def run_sweep(spec: Spec, out: Path, workers: int = 2) -> tuple[dict[str, Any], dict[tuple[str, str, str], dict]]:
    """Run the sweep; returns its summary (also written to ``<out>/sweep.json``) and the run
    records, histories included, keyed (base, run kind, design)."""
    files = write_scenes(spec, out)
    jobs = [(path, out / "runs" / path.stem, spec.fidelity) for path in files.values()]
    print(f"{spec.name}: {len(spec.designs)} designs x {len(spec.bases)} bases, run kinds {', '.join(spec.kinds)}: "
          f"{len(jobs)} runs at {spec.fidelity}, {workers} at a time", flush=True)
    records = dict(zip(files, run_many(jobs, workers=workers, fields=False, render=spec.render)))
    rows = []
    for label in spec.bases:
        for values in spec.designs:
            did = design_id(values)
            row: dict[str, Any] = {"base": label, "design": did, **values, "runs": {}}
            for kind in spec.bases[label]:
                rec = records[(label, kind, did)]
                row["runs"][kind] = {"status": rec.get("status", rec.get("error")), "message": rec.get("message", ""),
                                     "wall_s": rec["wall_s"], "dofs": rec.get("dofs"),
                                     "newton_iterations": rec.get("newton_iterations"),
                                     "scene": str(files[(label, kind, did)])}
            for rep in spec.reports:
                if rep.run not in spec.bases[label]:  # a report of a run kind this base has not
                    continue
                rec = records[(label, rep.run, did)]
                ok = rec.get("status") in ("completed", "stopped", "incomplete")
                row[rep.name] = report_value(rep, rec.get("history", []), spec.params[label]) if ok else None
            rows.append(row)
    summary = {"study": spec.name, "description": spec.description, "fidelity": spec.fidelity,
               "spec": str(spec.path), "designs": rows,
               "wall_s_total": sum(r["wall_s"] for r in records.values()),
               "runs": len(jobs)}
    (out / "sweep.json").write_text(json.dumps(summary, indent=1))
    return summary, records


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.sweep", description=__doc__.splitlines()[0])
    ap.add_argument("spec", type=Path)
    ap.add_argument("--workers", type=int, default=2, help="scenes run at once, one MPI rank each")
    ap.add_argument("--out", type=Path, default=None, help="default results/<study name>")
    ap.add_argument("--count", action="store_true", help="print the number of runs and exit (a job array's size)")
    ap.add_argument("--task", type=int, default=None,
                    help="run only run number TASK (0-based; e.g. $SLURM_ARRAY_TASK_ID); a later run without "
                         "--task finds the finished runs and writes the summary")
    args = ap.parse_args(argv)
    try:
        spec = load_spec(args.spec)
        out = args.out or Path("results") / spec.name
        if args.count:
            print(spec.runs)
            return 0
        if args.task is not None:
            print(json.dumps(run_task(spec, out, args.task)))
            return 0
        summary, _ = run_sweep(spec, out, args.workers)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: v for k, v in summary.items() if k != "designs"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
