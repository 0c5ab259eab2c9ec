"""Checkpoints: a load-stepping run that was cut off (a scheduler's time limit, a signal, a lost
node) resumes from its last converged step instead of from the unloaded state.

``fem run SCENE --checkpoint`` keeps ``<out>.checkpoint/state.npz`` beside the result folder and
rewrites it after every converged step.  It is one file, written under another name and renamed
into place, so a kill during the write leaves the previous step's.  It holds:

* the path (``fem.stepping.LoadSteps.snapshot``): the load parameter t, the step size, the last
  three converged states (the predictors' history) and their loads, the counters, every step's
  record;
* the run's own history (``fem.run``): each step's pressures, the peak state's load and
  displacement, the strain range reached, the line-deflection curves;
* the identity of the run: the resolved scene tables, the fidelity and the PETSc options.

A run started again with ``--checkpoint`` on the same ``--out`` continues from it if the identity
matches, and refuses with one line naming the first key that differs if it does not.

**Any number of ranks.**  The states are stored by the coordinates of their DOF nodes, not in
the partition's numbering.  On resume each rank looks its owned nodes up among the saved ones
(a k-d tree).  A node farther than 1e-9 of the model's size from every saved node means that the
mesh differs, and the run stops with that message.  A run checkpointed on 1 rank can therefore go
on on 2, or on the nodes of a cluster.

The checkpoint is removed once the run commits its result: completed, stopped, or incomplete
because the path failed, since a resumed run would fail the same way.  It is kept when a signal
interrupted the run.

Only load stepping in the displacement formulation is covered.  Arc length, volume control, the
mixed formulation, viscous regularization, stability monitors and tied interfaces carry state
that this file does not hold, and are refused before meshing.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import SceneError

if TYPE_CHECKING:  # the studies' drivers read checkpoint_folder without starting MPI
    from mpi4py import MPI
    from petsc4py import PETSc

FILE = "state.npz"


def checkpoint_folder(out: Path) -> Path:
    """Where the run on ``out`` keeps its checkpoint: ``<out>.checkpoint``, beside it."""
    out = Path(os.path.abspath(out))
    return out.with_name(f"{out.name}.checkpoint")


def run_identity(scene: Any, fidelity_name: str, fidelity: Any) -> dict[str, Any]:
    """What makes a checkpoint this run's: the resolved scene tables, the fidelity (name and
    fields) and the solver as resolved (``fem.scene.resolve_run``: PETSc options, tolerance)."""
    return {"scene_data": scene.data, "fidelity": {"name": fidelity_name, **dataclasses.asdict(fidelity)},
            "solver": dataclasses.asdict(scene.solver)}


def refusal(scene: Any) -> str | None:
    """Why this scene's path cannot be checkpointed (None if it can): what the file would not hold."""
    s = scene.solver
    if s.continuation != "load":
        return f"--checkpoint: scene.solver.continuation = '{s.continuation}' is not resumable (load stepping only)"
    if s.stability_eigenvalues:
        return "--checkpoint: scene.solver.stability_eigenvalues: the stability monitor's history is not resumable"
    if s.stabilization_viscosity_MPa_s:
        return ("--checkpoint: scene.solver.stabilization_viscosity_MPa_s: the viscous regularization's state is "
                "not resumable")
    if any(q.kind == "interface" for q in scene.qois):
        return "--checkpoint: scene.qoi kind = 'interface': the tied interface's peak fields are not resumable"
    return None


def _first_difference(a: Any, b: Any, where: str = "") -> str:
    """The first key path at which two JSON values differ ('' if they are equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                return f"{where}.{k}".lstrip(".")
            d = _first_difference(a[k], b[k], f"{where}.{k}")
            if d:
                return d
        return ""
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return next((d for i, (x, y) in enumerate(zip(a, b)) if (d := _first_difference(x, y, f"{where}[{i}]"))), "")
    return "" if a == b else (where.lstrip(".") or "(the whole record)")


class Checkpoint:
    """The checkpoint of one run on the displacement space V (collective methods)."""

    def __init__(self, folder: Path, identity: dict[str, Any], V: Any, comm: MPI.Comm) -> None:
        self.folder, self.comm, self.V = Path(folder), comm, V
        # the identity as JSON sees it (tuples become lists), so that a reloaded one compares equal
        self.identity = json.loads(json.dumps(identity, default=str))
        imap, self.bs = V.dofmap.index_map, V.dofmap.index_map_bs
        self.n_owned = imap.size_local
        from .locate import dof_coordinates

        self.X = dof_coordinates(V)[: self.n_owned]  # edge midpoints for the serendipity brick's moments
        self._coordinates: np.ndarray | None = None  # every rank's X, on rank 0: gathered once, not per step

    @property
    def file(self) -> Path:
        return self.folder / FILE

    def exists(self) -> bool:
        return bool(self.comm.bcast(self.file.is_file() if self.comm.rank == 0 else None, root=0))

    # ------------------------------------------------------------------ write
    def save(self, vectors: dict[str, PETSc.Vec | np.ndarray | None], meta: dict[str, Any],
             arrays: dict[str, np.ndarray] | None = None) -> None:
        """Write the owned values of ``vectors`` (PETSc vectors or local arrays of V, or None),
        keyed by node coordinates, with ``meta`` (JSON) and rank-independent ``arrays``
        (the same on every rank; rank 0's are written)."""
        from petsc4py import PETSc

        n = self.n_owned * self.bs
        owned = {k: (v.array_r[:n] if isinstance(v, PETSc.Vec) else np.asarray(v)[:n]).reshape(-1, self.bs)
                 for k, v in vectors.items() if v is not None}
        if self._coordinates is None:
            parts_X = self.comm.gather(self.X, root=0)
            self._coordinates = np.vstack(parts_X) if self.comm.rank == 0 else np.zeros((0, 3))
        parts = self.comm.gather(owned, root=0)
        if self.comm.rank == 0:
            assert parts is not None
            data = {"coordinates": self._coordinates}
            for k in owned:
                data[f"vec_{k}"] = np.vstack([p[k] for p in parts])
            for k, a in (arrays or {}).items():
                data[f"arr_{k}"] = np.asarray(a)
            record = {"identity": self.identity, "meta": meta, "block_size": self.bs}
            data["record"] = np.frombuffer(json.dumps(record, default=float).encode(), dtype=np.uint8)
            self.folder.mkdir(parents=True, exist_ok=True)
            tmp = self.folder / f".{FILE}.{os.getpid()}.tmp"
            buf = io.BytesIO()
            np.savez(buf, **data)
            with open(tmp, "wb") as fh:
                fh.write(buf.getvalue())
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.file)
        self.comm.barrier()

    def remove(self) -> None:
        if self.comm.rank == 0 and self.folder.is_dir():
            self.file.unlink(missing_ok=True)
            for stale in self.folder.glob(f".{FILE}.*.tmp"):
                stale.unlink(missing_ok=True)
            try:
                self.folder.rmdir()
            except OSError:  # something else in it: not ours to remove
                pass
        self.comm.barrier()

    # ------------------------------------------------------------------ read
    def load(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, np.ndarray]]:
        """(meta, owned vector values in this rank's numbering (length n_owned * bs), arrays).
        SceneError if the file is another run's or its mesh is not this one."""
        from mpi4py import MPI

        msg, payload = None, None
        if self.comm.rank == 0:
            try:
                with np.load(self.file) as z:
                    record = json.loads(bytes(z["record"]).decode())
                    payload = {k: z[k] for k in z.files if k != "record"}
            except (OSError, ValueError, KeyError) as exc:
                msg = f"--checkpoint: {self.file} is not readable ({exc}); remove it to start afresh"
            if msg is None:
                diff = _first_difference(record["identity"], self.identity)
                if diff:
                    msg = (f"--checkpoint: {self.file} was written by another run ({diff} differs); remove it to "
                           "start afresh, or give another --out")
                elif record["block_size"] != self.bs:
                    msg = f"--checkpoint: {self.file} holds block size {record['block_size']}, this space {self.bs}"
                else:
                    payload["record"] = record
        msg = self.comm.bcast(msg, root=0)
        if msg:
            raise SceneError(msg)
        payload = self.comm.bcast(payload, root=0)
        record = payload.pop("record")
        saved = payload["coordinates"]
        n_global = self.comm.allreduce(self.n_owned, op=MPI.SUM)
        if len(saved) != n_global:
            raise SceneError(f"--checkpoint: {self.file} holds {len(saved)} nodes, this mesh {n_global}: the mesh "
                             "differs; remove it to start afresh")
        from scipy.spatial import cKDTree

        size = float(np.ptp(saved, axis=0).max()) if len(saved) else 1.0
        dist, idx = cKDTree(saved).query(self.X) if self.n_owned else (np.zeros(0), np.zeros(0, dtype=int))
        worst = self.comm.allreduce(float(dist.max()) if len(dist) else 0.0, op=MPI.MAX)
        if worst > 1e-9 * size:
            raise SceneError(f"--checkpoint: {self.file}: a node of this mesh is {worst:.3g} mm from every saved "
                             "one: the mesh differs; remove it to start afresh")
        vectors = {k[4:]: v[idx].reshape(-1) for k, v in payload.items() if k.startswith("vec_")}
        arrays = {k[4:]: v for k, v in payload.items() if k.startswith("arr_")}
        return record["meta"], vectors, arrays


def put(vec: PETSc.Vec, owned: np.ndarray) -> None:
    """Set the owned entries of a ghosted PETSc vector of V and update its ghosts."""
    from petsc4py import PETSc

    vec.array[: len(owned)] = owned
    vec.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
