"""What a user looks at in a result folder, all of the last converged state.

``final_state.vtu``  the mesh in its reference configuration (P2 cells as VTK's quadratic
                     tetrahedra) with point data ``displacement_mm`` and ``u_magnitude_mm`` and
                     cell data ``region``.  The coordinates are not deformed: one WarpByVector
                     by ``displacement_mm`` shows the deformed body.
``deformed.png``     an off-screen render (``fem.render``, in a child process): the whole body
                     (the model mirrored on the symmetry planes it is cut on), curved P2 faces,
                     the undeformed outline, a colour bar of |u| in mm.
``peak_state.vtu``   the same at the step of the largest total applied pressure, where that is
                     not the last step (the top of a cycle; fem.run), or where no
                     final_state.vtu is written (``--no-render``).
``view.py``          a ParaView script of the same view (``fem/paraview_view.py``): ``xvfb-run -a
                     pvpython view.py`` writes ``view.png`` beside it, ``paraview
                     --script=view.py`` opens it; ``--series`` reads ``fields.xdmf`` instead.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

VTU = "final_state.vtu"


def write_final_state(path: Path, u, region, comm: MPI.Comm, name: str = VTU) -> Path | None:
    """final_state.vtu (or ``name``) of the displacement ``u`` in its own space (gathered on rank
    0): a P2 field gives VTK quadratic tetrahedra even on a straight-sided mesh."""
    from dolfinx import plot

    topo, _, x = plot.create_vtk_mesh(u.function_space)
    disp = u.x.array.reshape(-1, 3)[: len(x)]
    n_cells = len(topo) // (int(topo[0]) + 1)
    cell_region = region.x.array[:n_cells] if region.x.array.size >= n_cells else np.zeros(n_cells)
    gathered = comm.gather((topo, x, disp, cell_region), root=0)
    if comm.rank != 0:
        return None
    import meshio

    # VTK connectivity of a P2 tet lists its 10 nodes in VTK order: meshio's tetra10.  A Q2
    # hexahedron's 27 are VTK's Lagrange order, not meshio's hexahedron27: its 8 corners (first
    # in both) are kept, which draws the straight-sided cell exactly.
    npe = int(topo[0])
    keep = {4: 4, 10: 10, 8: 8, 27: 8}[npe]
    cells, points, ulist, regions, offset = [], [], [], [], 0
    for topo_r, x_r, d_r, reg_r in gathered:
        cells.append(topo_r.reshape(-1, npe + 1)[:, 1:1 + keep] + offset)
        points.append(x_r)
        ulist.append(d_r)
        regions.append(reg_r)
        offset += len(x_r)
    kind = {4: "tetra", 10: "tetra10", 8: "hexahedron"}[keep]
    # nodes on a partition boundary come from every rank that has them: merge them, so the
    # body is one connected mesh (no seams in the outline)
    pts = np.concatenate(points)
    _, first, inverse = np.unique(np.round(pts, 9), axis=0, return_index=True, return_inverse=True)
    u_all = np.concatenate(ulist)[first]
    m = meshio.Mesh(pts[first], [(kind, inverse.reshape(-1)[np.concatenate(cells)])],
                    point_data={"displacement_mm": u_all, "u_magnitude_mm": np.linalg.norm(u_all, axis=1)},
                    cell_data={"region": [np.concatenate(regions).astype(np.int32)]})
    vtu = path / name
    m.write(vtu)
    return vtu


def render_png(path: Path, title: str, mirror: tuple[str, ...]) -> str:
    """deformed.png from final_state.vtu in a child process: VTK's software OpenGL crashes
    (std::bad_alloc) when it shares a process with the PETSc/MUMPS stack here."""
    png = path / "deformed.png"
    cmd = [sys.executable, "-m", "fem.render", str(path / VTU), str(png), title, *(["--mirror", *mirror] if mirror
                                                                                    else [])]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"render failed: {exc}"
    if proc.returncode != 0 or not png.exists():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        print(f"warning: no PNG render ({tail[0]})", flush=True)
        return f"render failed: {tail[0]}"
    return png.name


def write_paraview_script(path: Path) -> Path:
    """view.py: the pvpython script ``fem/paraview_view.py``, which reads the folder's sidecar."""
    script = path / "view.py"
    shutil.copyfile(Path(__file__).with_name("paraview_view.py"), script)
    return script
