"""Command line: ``python -m fem run|rerun|progress|mesh|check-tangent|stability ...``.

Bad input ends with one line ``error: ...`` and exit code 2; a load ramp that cannot be
completed ends with exit code 3 (its converged steps are kept, marked INCOMPLETE).
Under MPI, an unexpected exception on one rank ends every rank (MPI_Abort) with one line
``error: rank R of N: ...`` and the traceback in a file it names: the other ranks would
otherwise wait in their next collective call for ever.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
from pathlib import Path

from geometry import GeometryError
from materials.errors import MaterialError

from .errors import SECONDARY, ConvergenceError, SceneError

EXIT_INPUT, EXIT_CONVERGENCE = 2, 3


def patient_jit() -> None:
    """Wait up to 600 s for another process compiling the same form.  Scenes run side by side
    (studies, the test suite's workers) compile the same forms at once: the second process waits
    on the first one's cache lock, and dolfinx's default 10 s wait made it fail ("Try cleaning
    cache") while the first was still compiling under load."""
    import dolfinx.jit

    dolfinx.jit.DOLFINX_DEFAULT_JIT_PARAMETERS["timeout"] = (600, "seconds to wait for another process's JIT")


def _petsc_pairs(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise SceneError(f"--petsc {item!r}: expected KEY=VALUE, e.g. ksp_type=gmres")
        out[key.lstrip("-")] = val
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fem", description="Soft pneumatic actuator FEM (dolfinx 0.5)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene and write its result folder")
    r.add_argument("scene", type=Path)
    r.add_argument("--fidelity", default=None, help="a [fidelity.<name>] of the scene (default: its own)")
    r.add_argument("--out", type=Path, default=None, help="result folder (default results/<scene>-<fidelity>)")
    r.add_argument("--petsc", action="append", default=[], metavar="KEY=VALUE",
                   help="PETSc option of the solver, e.g. --petsc snes_monitor= --petsc ksp_type=gmres")
    r.add_argument("--no-fields", action="store_true", help="skip XDMF output")
    r.add_argument("--no-render", action="store_true", help="skip the PNG render")
    r.add_argument("--quiet", action="store_true")
    r.add_argument("--checkpoint", action="store_true",
                   help="keep the path's state after every converged step in <out>.checkpoint and resume from it "
                        "if one of this very run is there (load stepping, displacement formulation)")
    rr = sub.add_parser("rerun", help="run again what made a result folder (from its sidecar.json)")
    rr.add_argument("result", type=Path)
    rr.add_argument("--out", type=Path, default=None, help="result folder (default <result>-rerun)")
    rr.add_argument("--no-fields", action="store_true")
    rr.add_argument("--no-render", action="store_true")
    rr.add_argument("--quiet", action="store_true")
    pg = sub.add_parser("progress", help="how far the checkpointed run on OUT has got (fem run --checkpoint --out "
                        "OUT), and an estimate of the steps and the time left; no MPI, safe while it runs")
    pg.add_argument("out", type=Path, metavar="OUT")
    pg.add_argument("--json", action="store_true", help="print the record as JSON")
    m = sub.add_parser("mesh", help="write the scene's tagged mesh for ParaView or another solver")
    m.add_argument("scene", type=Path)
    m.add_argument("--format", choices=["vtu", "inp", "msh"], default="vtu")
    m.add_argument("--fidelity", default=None)
    m.add_argument("--out", type=Path, default=None)
    t = sub.add_parser("check-tangent", help="compare the tangent with finite differences of the residual")
    t.add_argument("scene", type=Path)
    t.add_argument("--fidelity", default=None)
    t.add_argument("--load", type=float, default=0.5,
                   help="the made-up state's load, as a fraction of the path (default 0.5)")
    t.add_argument("--at", type=Path, default=None, metavar="OUT",
                   help="check at the last converged state of the run `fem run SCENE --out OUT --checkpoint` "
                        "left in OUT.checkpoint (the same scene and --fidelity), at its own load")
    t.add_argument("--h", type=float, nargs="+", default=[1e-6],
                   help="finite-difference steps (mm per unit of a random direction; default 1e-6)")
    s = sub.add_parser("stability", help="Drucker stability of material presets")
    s.add_argument("presets", nargs="*")
    args = ap.parse_args(argv)
    if args.cmd == "progress":  # one process, no MPI or dolfinx: it may be asked beside the running job
        return _progress(args)

    import dolfinx  # noqa: F401  (its import configures logging; quiet it afterwards)
    from mpi4py import MPI

    patient_jit()

    # The JIT compiler's build step (distutils) lowers the root logger to INFO on every
    # compile; a filter keeps its chatter off the terminal for good.
    logging.getLogger().addFilter(lambda record: record.levelno >= logging.WARNING)

    rank0 = MPI.COMM_WORLD.rank == 0
    # Ctrl-C or a job scheduler's SIGTERM: the load ramp ends after the step under way and the
    # converged steps are written as an INCOMPLETE result (exit 128 + signal).  A second signal
    # ends the process at once (its partial folder is removed by the next run on --out).
    from .stepping import INTERRUPT

    def stop(signum: int, frame: object) -> None:
        if INTERRUPT["signal"]:
            os._exit(128 + signum)
        INTERRUPT["signal"] = signum
        if rank0:
            print(f"signal {signum}: stopping after the current load step (again to abort)", file=sys.stderr,
                  flush=True)

    saved = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        return _command(args, rank0)
    except Exception as exc:
        if MPI.COMM_WORLD.size == 1:
            raise
        _abort_all_ranks(exc)
        raise
    finally:  # main() may run inside another program (the tests call it in-process)
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        INTERRUPT["signal"] = 0


def _progress(args: argparse.Namespace) -> int:
    from .progress import progress_json, read_progress

    try:
        prog = read_progress(args.out)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    print(progress_json(prog) if args.json else prog.summary())
    return 0


def _abort_all_ranks(exc: Exception) -> None:
    """One rank failed where the others cannot know: say so in one line, keep the traceback
    in a file, and end the whole job (exit code 1 from mpirun)."""
    import tempfile
    import traceback

    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    if getattr(exc, SECONDARY, False):
        # another rank failed first and is ending the job: its line is the one.  Wait for its
        # abort (an abort from here could end it before it has printed), then end anyway.
        import time

        time.sleep(20.0)
        comm.Abort(1)
    fd, log = tempfile.mkstemp(prefix=f"spa-fem-rank{comm.rank}-", suffix=".log")
    with os.fdopen(fd, "w") as f:
        f.write("".join(traceback.format_exception(exc)))
    print(f"error: rank {comm.rank} of {comm.size}: {type(exc).__name__}: {exc} (traceback in {log}); "
          "ending all ranks", file=sys.stderr, flush=True)
    comm.Abort(1)


def _command(args: argparse.Namespace, rank0: bool) -> int:
    from .stepping import INTERRUPT

    try:
        if args.cmd in ("run", "rerun"):
            from .run import rerun_scene, run_scene

            opts = {"quiet": args.quiet, "fields": not args.no_fields, "render": not args.no_render}
            if args.cmd == "run":
                summary = run_scene(args.scene, args.fidelity, args.out, petsc=_petsc_pairs(args.petsc),
                                    checkpoint=args.checkpoint, **opts)
            else:
                summary = rerun_scene(args.result, args.out, **opts)
            if not summary.ok:
                if INTERRUPT["signal"] and rank0:
                    print(f"error: {summary.message} (converged steps kept in {summary.folder})", file=sys.stderr)
                if INTERRUPT["signal"]:
                    return 128 + INTERRUPT["signal"]
                raise ConvergenceError(f"{summary.message} (converged steps kept in {summary.folder})")
        elif args.cmd == "mesh":
            from geometry import write_mesh

            from .scene import load_scene

            scene = load_scene(args.scene)
            fid = scene.fidelity(args.fidelity)
            out = args.out or Path("results") / "mesh" / f"{scene.name}.{args.format}"
            if rank0:
                tags = write_mesh(scene.geometry_builder, scene.mesh_geometry(fid), fid.mesh_size_mm,
                                  fid.geometry_order, out, args.format, refine=fid.refine, cell=fid.cell)
                print(f"wrote {out}: volumes {tags.cells}, surfaces {tags.facets}")
        elif args.cmd == "check-tangent":
            from .diagnostics import tangent_check_scene

            check = tangent_check_scene(args.scene, args.fidelity, args.load, at=args.at, steps=tuple(args.h))
            if rank0:
                print(check.summary())
        elif args.cmd == "stability":
            from materials.presets import law_from_preset, presets
            from materials.stability import drucker_check

            for name in args.presets or sorted(presets()):
                print(f"{name}: {drucker_check(law_from_preset(name)).summary()}")
    except (SceneError, GeometryError, MaterialError) as exc:
        if rank0:
            print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except ConvergenceError as exc:
        if rank0:
            print(f"error: {exc}", file=sys.stderr)
        return EXIT_CONVERGENCE
    return 0
