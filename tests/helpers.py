"""Small helpers to derive test variants of the shipped scenes (cases are data)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from fem.scene import scene_from_dict
from scenes import Scene, load_scene_data

ROOT = Path(__file__).resolve().parents[1]


def scene_data(name: str) -> dict[str, Any]:
    """Tables of cases/<name>.toml (``extends`` resolved); name may contain a folder."""
    return load_scene_data(ROOT / "cases" / f"{name}.toml")[0]


def run(scene: Scene, tmp_path: Path, name: str = "run", **kw: Any):
    """Run a scene in-process into tmp_path/name, quietly, without fields or render."""
    from fem.run import run_scene

    return run_scene(scene, out=tmp_path / name, quiet=True, fields=False, render=False, **kw)


def variant(name: str, edit=None, **fidelity: Any) -> Scene:
    """The scene ``name`` after ``edit(data)``, with its default fidelity's fields replaced."""
    data = scene_data(name)
    if edit is not None:
        edit(data)
    scene = scene_from_dict(data, path=f"cases/{name}.toml (variant)")
    if fidelity:
        key = scene.default_fidelity
        fids = {**scene.fidelities, key: dataclasses.replace(scene.fidelities[key], **fidelity)}
        scene = dataclasses.replace(scene, fidelities=fids)
    return scene


def cut_run(scene: Scene, tmp_path: Path, monkeypatch: Any, n: int, name: str = "cut", **kw: Any):
    """Run ``scene`` with ``--checkpoint``, asked to stop after its n-th converged step as a
    scheduler's SIGTERM would (the run's own signal flag), into tmp_path/name; the stop is undone
    afterwards."""
    from fem import stepping

    real = stepping._converged

    def converged(steps, *a, **k):
        values = real(steps, *a, **k)
        if len(steps) == n:
            stepping.INTERRUPT["signal"] = 15
        return values
    monkeypatch.setattr(stepping, "_converged", converged)
    try:
        return run(scene, tmp_path, name, checkpoint=True, **kw)
    finally:
        stepping.INTERRUPT["signal"] = 0
        monkeypatch.setattr(stepping, "_converged", real)
