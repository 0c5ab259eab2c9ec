"""A geometric imperfection in the shape of a critical mode (scene ``[imperfection]``).

A perfect structure at a bifurcation has two branches and load stepping stays on the
fundamental one.  Seeding the reference geometry X with a small multiple of the critical mode,
X -> X + a phi / max|phi|, turns the bifurcation into a smooth path that leaves the fundamental
branch along the mode: below the critical load the mode's amplitude grows as
a P / (P_cr - P) (an imperfect Euler column; Southwell), and past it the structure follows the
buckled branch.

The mode comes from a run's ``critical_mode_*.npz`` (nodal points and values, fem.output).  A
half model's mode is extended to the whole body through its symmetry plane, normal to axis k,
with Q the reflection x_k -> -x_k: an antisymmetric mode (a sideways bifurcation) continues as
phi(Q X) = -Q phi(X) (the in-plane components change sign, the normal one does not), a
symmetric one as phi(Q X) = Q phi(X).  The whole body's geometry nodes take the mode by linear
interpolation between the mode's nodes (scipy's Delaunay-based LinearNDInterpolator).  A node
on a curved boundary falls just outside the hull of the mode's nodes (the hull is faceted; on
the tube column a third of the nodes did) and takes the nearest mode node's value: both lie on
the same surface of the same geometry, a fraction of a cell apart.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from dolfinx import mesh as dmesh
from mpi4py import MPI

from scenes import COMPONENTS, ImperfectionSpec

from .errors import SceneError


def mode_cloud(spec: ImperfectionSpec, file: Path) -> tuple[np.ndarray, np.ndarray]:
    """The mode's points and values, extended through the mirror plane when ``spec.mirror``."""
    try:
        data = np.load(file)
        X, phi = np.asarray(data["X_mm"], float), np.asarray(data["phi"], float)
    except (OSError, ValueError, KeyError) as exc:
        raise SceneError(f"scene.imperfection.mode: cannot read {file} ({exc})") from None
    if X.ndim != 2 or X.shape[1] != 3 or phi.shape != X.shape:
        raise SceneError(f"scene.imperfection.mode: {file} does not hold a 3D mode (X_mm and phi of shape (n, 3))")
    if spec.mirror:
        k = COMPONENTS[spec.mirror]
        QX, Qphi = X.copy(), phi.copy()
        QX[:, k] *= -1.0
        Qphi[:, k] *= -1.0
        off = np.abs(X[:, k]) > 1e-9  # the plane's own nodes are there once
        X = np.vstack([X, QX[off]])
        phi = np.vstack([phi, (-Qphi if spec.parity == "antisymmetric" else Qphi)[off]])
    return X, phi


def apply_imperfection(mesh: dmesh.Mesh, spec: ImperfectionSpec, scene_dir: Path) -> dict[str, Any]:
    """Move the mesh's geometry nodes by amplitude_mm x the mode (largest nodal length 1);
    returns the sidecar record."""
    from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

    file = Path(spec.mode) if Path(spec.mode).is_absolute() else scene_dir / spec.mode
    X, phi = mode_cloud(spec, file)
    top = float(np.max(np.linalg.norm(phi, axis=1)))
    if not top > 0.0:
        raise SceneError(f"scene.imperfection.mode: {file} is zero everywhere")
    x = mesh.geometry.x
    comm = mesh.comm
    owned = mesh.geometry.index_map().size_local  # counts over the ranks take each node once
    # nodes of this body that the mode's points do not reach (another geometry?) are refused
    lo, hi = X.min(axis=0), X.max(axis=0)
    span = float(np.max(hi - lo))
    far = np.any((x < lo - 0.05 * span) | (x > hi + 0.05 * span), axis=1)
    n_far = comm.allreduce(int(far[:owned].sum()), op=MPI.SUM)
    if n_far:
        raise SceneError(f"scene.imperfection.mode: {n_far} node(s) of the mesh lie outside the mode's body ({file}); "
                         "is it a mode of this geometry (and is mirror set for a half model's mode)?")
    delta = LinearNDInterpolator(X, phi / top)(x)
    outside = np.isnan(delta).any(axis=1)
    if outside.any():
        delta[outside] = NearestNDInterpolator(X, phi / top)(x[outside])
    x[:, :3] += spec.amplitude_mm * delta
    moved = comm.allreduce(float(np.max(np.linalg.norm(delta, axis=1))) if len(x) else 0.0, op=MPI.MAX)
    return {"mode": str(file), "amplitude_mm": spec.amplitude_mm, "mirror": spec.mirror, "parity": spec.parity,
            "largest_node_shift_mm": spec.amplitude_mm * moved, "interpolated_nearest_nodes":
            comm.allreduce(int(outside[:owned].sum()), op=MPI.SUM)}
