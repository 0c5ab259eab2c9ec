"""Result folders: XDMF fields, CSV/JSON history, a sidecar of provenance, a PNG render.

A run writes into ``<out>.partial-<pid>`` and renames it to ``<out>`` only when the folder
is complete, so an interrupted or rejected run never leaves a half-written result.

Never lose a user's data:
* ``<out>`` must be absent, empty, or a result folder of this tool (it holds a ``sidecar.json``
  with a ``status``); anything else is refused before meshing, and nothing is touched;
* an incomplete run never replaces a complete result: it is kept beside it, as
  ``<out>.incomplete``;
* ``<out>.lock`` (the pid of the writing run) refuses a second run on the same folder while the
  first one is alive;
* a ``<out>.partial-<pid>`` of a dead process (a SIGKILL) is removed by the next run on ``<out>``.
Every check runs on rank 0 and its verdict is broadcast, so a failure ends every rank.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import ufl
from dolfinx import fem, io
from mpi4py import MPI

from .errors import SceneError
from .jit import active_compile_args
from .locate import dof_coordinates
from .problem import Mechanics


def result_status(folder: Path) -> str | None:
    """The status of a result folder of this tool ("completed", "stopped", "incomplete"), or None
    if ``folder`` is not one."""
    try:
        status = json.loads((folder / "sidecar.json").read_text()).get("status")
    except (OSError, ValueError, AttributeError):
        return None
    return status if isinstance(status, str) else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def check_out(final: Path) -> str | None:
    """Why ``final`` cannot be a run's result folder (None if it can).  Runs before anything."""
    final = Path(os.path.abspath(final))
    if final == Path(os.path.abspath(".")) or final in Path(os.path.abspath(".")).parents:
        return f"--out {final}: is the working directory or one of its parents"
    if final.exists() and not final.is_dir():
        return f"--out {final}: exists and is not a directory"
    if final.is_dir() and any(final.iterdir()) and result_status(final) is None:
        return f"--out {final}: exists, is not empty and is not a result folder of this tool (no sidecar.json)"
    parent = final.parent
    while not parent.exists():
        parent = parent.parent
    try:  # a real probe: access() says yes to root where the filesystem says no (/proc)
        os.rmdir(tempfile.mkdtemp(prefix=".spa-probe-", dir=parent))
    except OSError as exc:
        return f"--out {final}: {parent} is not writable ({exc.strerror})"
    return None


def _collective(comm: MPI.Comm, fn) -> object:
    """Run ``fn`` on rank 0 only; an error message it returns or raises ends every rank."""
    msg = None
    value = None
    if comm.rank == 0:
        try:
            value = fn()
        except OSError as exc:
            msg = f"--out {exc.filename or ''}: {exc.strerror or exc}"
        except SceneError as exc:
            msg = str(exc)
    msg = comm.bcast(msg, root=0)
    if msg:
        raise SceneError(msg)
    return comm.bcast(value, root=0)


def versions() -> dict[str, str]:
    import basix
    import dolfinx
    import ffcx
    import gmsh
    import petsc4py
    from petsc4py import PETSc

    return {
        "python": platform.python_version(),
        "dolfinx": dolfinx.__version__,
        "ufl": ufl.__version__,
        "ffcx": ffcx.__version__,
        "basix": basix.__version__,
        "petsc": ".".join(str(v) for v in PETSc.Sys.getVersion()),
        "petsc4py": petsc4py.__version__,
        "gmsh": gmsh.__version__,
        "numpy": np.__version__,
        "mpi": MPI.Get_library_version().splitlines()[0].strip(),
        "jit_compile_args": " ".join(active_compile_args()),
    }


class ResultFolder:
    """Collective writer of one run's folder."""

    def __init__(self, final: Path, comm: MPI.Comm) -> None:
        self.comm = comm
        self.final = Path(os.path.abspath(final))
        tag = comm.bcast(os.getpid(), root=0)
        self.path = self.final.with_name(f"{self.final.name}.partial-{tag}")
        self.lock = self.final.with_name(f"{self.final.name}.lock")
        self.xdmf: io.XDMFFile | None = None
        _collective(comm, self._prepare)

    def _prepare(self) -> None:
        why = check_out(self.final)
        if why:
            raise SceneError(why)
        self.final.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                other = int(self.lock.read_text().strip() or 0)
            except (OSError, ValueError):
                other = 0
            if other and _alive(other):
                raise SceneError(f"--out {self.final}: another run (pid {other}) is writing it "
                                 f"({self.lock})") from None
            self.lock.unlink(missing_ok=True)  # a dead run's lock
            fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        with os.fdopen(fd, "w") as fh:
            fh.write(f"{os.getpid()}\n")
        # partial folders of dead runs on this --out (SIGKILL leaves them, unclosed HDF5 inside)
        for stale in self.final.parent.glob(f"{self.final.name}.partial-*"):
            pid = stale.name.rsplit("-", 1)[-1]
            if pid.isdigit() and not _alive(int(pid)):
                shutil.rmtree(stale, ignore_errors=True)
        self.path.mkdir(parents=True)

    # ---------------------------------------------------------------- fields
    def open_fields(self, mech: Mechanics, xdmf: bool = True) -> None:
        """Fields live on the geometry's own Lagrange space, which XDMF can store."""
        mesh = mech.mesh
        gdeg = mesh.ufl_domain().ufl_coordinate_element().degree()
        self.Vout = fem.VectorFunctionSpace(mesh, ("CG", gdeg))
        self.u_out = fem.Function(self.Vout, name="displacement_mm")
        Q = fem.FunctionSpace(mesh, ("DG", 0))
        self.J_out = fem.Function(Q, name="J")
        self.vm_out = fem.Function(Q, name="von_mises_cauchy_MPa")
        self.region_out = fem.Function(Q, name="region")
        pts = Q.element.interpolation_points()
        self.J_expr = fem.Expression(ufl.det(mech.F), pts)
        self.vm_exprs = []
        for name, sigma in mech.cauchy().items():
            s = ufl.dev(sigma)
            cells = mech.cell_tags.find(mech.cell_names[name])
            self.vm_exprs.append((fem.Expression(ufl.sqrt(1.5 * ufl.inner(s, s)), pts), cells))
            self.region_out.x.array[cells] = mech.cell_names[name]
        self.mech = mech
        if xdmf:
            self.xdmf = io.XDMFFile(self.comm, str(self.path / "fields.xdmf"), "w")
            self.xdmf.write_mesh(mesh)
            self.xdmf.write_meshtags(mech.cell_tags)
            self.write_fields(0.0)

    def _update(self) -> None:
        if not hasattr(self, "u_out"):
            raise RuntimeError("open_fields() first")
        self.u_out.interpolate(self.mech.u)
        self.J_out.interpolate(self.J_expr)
        for expr, cells in self.vm_exprs:
            self.vm_out.interpolate(expr, cells)

    def write_fields(self, t: float) -> None:
        assert self.xdmf is not None
        self._update()
        for f in (self.u_out, self.J_out, self.vm_out, self.region_out):
            self.xdmf.write_function(f, t)

    # ---------------------------------------------------------------- tables
    def write_history(self, rows: list[dict[str, Any]], units: dict[str, str]) -> None:
        if self.comm.rank != 0:
            return
        (self.path / "history.json").write_text(json.dumps({"units": units, "steps": rows}, indent=1))
        if rows:
            keys = list(rows[0].keys())
            with (self.path / "history.csv").open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow([f"{k} [{units[k]}]" if units.get(k) else k for k in keys])
                for r in rows:
                    w.writerow(["" if r.get(k) is None else r[k] for k in keys])

    def write_line_curves(self, qoi: str, times: list[float], curves: list[np.ndarray]) -> None:
        """Deformed line of every converged step: <qoi>_line.csv, columns X, Y, Z (reference)
        and ux, uy, uz (mm), one block per step."""
        if self.comm.rank != 0:
            return
        with (self.path / f"{qoi}_line.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["step", "t", "X_mm", "Y_mm", "Z_mm", "ux_mm", "uy_mm", "uz_mm"])
            for i, (t, c) in enumerate(zip(times, curves), start=1):
                for row in c:
                    w.writerow([i, t, *(f"{v:.6g}" for v in row)])

    def write_contact_field(self, mech: Mechanics) -> dict[str, float]:
        """contact_pressure.csv: per facet of the contact surface at the current state (the
        facet's cell), its deformed centroid (mm), deformed area (mm^2) and the contact pressure
        int k <g>_+ dA / int da (kPa): the force the penalty transmits through that facet per
        deformed area, the same quadrature that enforces it.  Returns the peak and the count."""
        from .qoi import ContactFacets

        _, centroids, area, p_kPa = ContactFacets(mech)()
        data = self.comm.gather(np.hstack([centroids, area[:, None], p_kPa[:, None]]), root=0)
        if self.comm.rank != 0:
            return {}
        rows = np.vstack(data)
        with (self.path / "contact_pressure.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["x_mm", "y_mm", "z_mm", "area_mm2", "contact_pressure_kPa"])
            w.writerows([[f"{v:.8g}" for v in r] for r in rows])
        return {"facets": len(rows), "peak_kPa": float(rows[:, 4].max()) if len(rows) else 0.0}

    def write_interface_fields(self, mech: Mechanics) -> list[str]:
        """interface_<surface>.csv per tied interface an "interface" QoI measured: per facet at
        the current state, its reference and deformed centroid (mm), deformed area (mm^2) and the
        pressure the receiving region gets (kPa, compression positive; fem.interface)."""
        written = []
        for (surface, region), facets in mech.interfaces.items():
            d = facets()
            data = self.comm.gather(np.hstack([d["reference_centroid_mm"], d["centroid_mm"], d["area_mm2"][:, None],
                                               d["pressure_kPa"][:, None]]), root=0)
            if self.comm.rank != 0:
                continue
            name = f"interface_{surface}.csv"
            with (self.path / name).open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["X_mm", "Y_mm", "Z_mm", "x_mm", "y_mm", "z_mm", "area_mm2", f"{region}_pressure_kPa"])
                w.writerows([[f"{v:.8g}" for v in r] for r in np.vstack(data)])
            written.append(name)
        return written

    def write_mode(self, name: str, phi: fem.Function) -> str:
        """<name>.xdmf: a displacement-like field (a critical mode) on the mesh's own Lagrange
        space, at the reference configuration; returns the file name."""
        mesh = phi.function_space.mesh
        gdeg = mesh.ufl_domain().ufl_coordinate_element().degree()
        out = fem.Function(fem.VectorFunctionSpace(mesh, ("CG", gdeg)), name=phi.name)
        out.interpolate(phi)
        with io.XDMFFile(self.comm, str(self.path / f"{name}.xdmf"), "w") as xdmf:
            xdmf.write_mesh(mesh)
            xdmf.write_function(out)
        # the nodal values with their points, gathered: what a scene's [imperfection] reads
        V = phi.function_space
        n = V.dofmap.index_map.size_local
        X = self.comm.gather(dof_coordinates(V)[:n], root=0)
        values = self.comm.gather(phi.x.array.reshape(-1, 3)[:n], root=0)
        if self.comm.rank == 0:
            np.savez(self.path / f"{name}.npz", X_mm=np.concatenate(X), phi=np.concatenate(values))
        return f"{name}.xdmf"

    def write_json(self, name: str, data: dict[str, Any]) -> None:
        if self.comm.rank == 0:
            (self.path / name).write_text(json.dumps(data, indent=1, default=_jsonable))

    def write_text(self, name: str, text: str) -> None:
        if self.comm.rank == 0:
            (self.path / name).write_text(text)

    # ---------------------------------------------------------------- render
    def render(self, title: str, mirror: tuple[str, ...] = (), png: bool = True) -> str:
        """final_state.vtu, the ParaView script view.py and (``png``) deformed.png of the last
        converged state (``fem.view``); ``mirror``: the axes of the symmetry planes to mirror on."""
        from .view import render_png, write_final_state, write_paraview_script

        # the solution space itself (P2 on straight cells too): quadratic cells render curved
        if write_final_state(self.path, self._drawn(), self.region_out, self.comm) is None:
            return ""
        if self.comm.rank == 0:
            write_paraview_script(self.path)
        return render_png(self.path, title, mirror) if png else ""

    def write_state(self, name: str) -> str:
        """``name`` (a .vtu, as final_state.vtu) of the displacement ``mech.u`` holds now."""
        from .view import write_final_state

        write_final_state(self.path, self._drawn(), self.region_out, self.comm, name=name)
        return name

    def _drawn(self) -> fem.Function:
        """The displacement a .vtu draws: u in its own space if that is Lagrange; the serendipity
        brick's (whose edge DOFs are moments, which VTK cannot place) interpolated now at the
        geometry's nodes (the hexahedra's corners, which the drawing keeps of Q2 too)."""
        if self.mech.fidelity.element == "lagrange":
            return self.mech.u
        self.u_out.interpolate(self.mech.u)
        return self.u_out

    # ---------------------------------------------------------------- finish
    def close(self) -> None:
        if self.xdmf is not None:
            self.xdmf.close()
            self.xdmf = None

    def commit(self, complete: bool = True) -> Path:
        """Move the finished folder into place.  A complete run replaces an older result of the
        same name; an incomplete one never replaces a complete result (it goes to
        ``<out>.incomplete``)."""
        self.close()
        self.comm.barrier()

        def move() -> Path:
            target = self.final
            if not complete and result_status(self.final) in ("completed", "stopped"):
                target = self.final.with_name(f"{self.final.name}.incomplete")
            if target.exists():
                if result_status(target) is None and any(target.iterdir()):
                    raise SceneError(f"--out {target}: appeared during the run and is not a result folder")
                shutil.rmtree(target)
            self.path.rename(target)
            self.lock.unlink(missing_ok=True)
            return target

        return _collective(self.comm, move)

    def discard(self) -> None:
        self.close()
        self.comm.barrier()
        if self.comm.rank == 0:
            shutil.rmtree(self.path, ignore_errors=True)
            self.lock.unlink(missing_ok=True)


    def abandon(self) -> None:
        """Remove the partial folder from this rank alone, without a collective call: a rank
        that failed on its own (the job is being aborted) cannot wait for the others."""
        shutil.rmtree(self.path, ignore_errors=True)
        self.lock.unlink(missing_ok=True)


def _jsonable(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return str(o)


def command_line() -> str:
    """The command as a shell can take it back: ``python -m fem ...`` for the CLI."""
    import shlex

    argv = list(sys.argv)
    if argv and argv[0].endswith(("fem/__main__.py", "fem/cli.py")):
        argv = [sys.executable, "-m", "fem", *argv[1:]]
    return shlex.join(argv)


def project_version() -> dict[str, str]:
    """This package's version and, in a git checkout, its commit (with '+dirty' for local edits)."""
    from importlib import metadata

    try:
        version = metadata.version("spa-fem")
    except metadata.PackageNotFoundError:
        version = "unknown"
    here = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        commit, dirty = "", ""
    return {"version": version, "git_commit": (commit + ("+dirty" if dirty else "")) or "not a git checkout"}
