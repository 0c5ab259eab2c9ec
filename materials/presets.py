"""Presets (``presets.toml``) and the factory that turns a scene's material table into laws."""

from __future__ import annotations

import dataclasses
import tomllib
from functools import cache
from pathlib import Path
from typing import Any

from .errors import MaterialError
from .laws import IsoLaw, NeoHookean, PowerLaw, Yeoh

PRESET_FILE = Path(__file__).with_name("presets.toml")
_LAWS = {"neo_hookean": NeoHookean, "yeoh": Yeoh, "power_law": PowerLaw}
_META = {"law", "provenance", "density_kg_m3", "data", "fit_min_strain"}


@cache
def presets() -> dict[str, dict[str, Any]]:
    with PRESET_FILE.open("rb") as fh:
        return tomllib.load(fh)


def preset(name: str) -> dict[str, Any]:
    try:
        return dict(presets()[name])
    except KeyError:
        raise MaterialError(f"unknown material preset '{name}' (known: {', '.join(sorted(presets()))})") from None


def make_law(law: str, params: dict[str, Any]) -> IsoLaw:
    """Build an isochoric law from its name and parameters, checking both."""
    try:
        cls = _LAWS[law]
    except KeyError:
        raise MaterialError(f"unknown material law '{law}' (known: {', '.join(sorted(_LAWS))})") from None
    kwargs = {k: v for k, v in params.items() if k not in _META}
    accepted = [f.name for f in dataclasses.fields(cls) if f.init]
    for key in kwargs:
        if key not in accepted:
            raise MaterialError(f"unknown key for law '{law}' (expected {', '.join(accepted)})", key=key)
    for f in dataclasses.fields(cls):
        if f.init and f.name not in kwargs and f.default is dataclasses.MISSING:
            raise MaterialError(f"missing (law '{law}' needs {', '.join(accepted)})", key=f.name)
    if law == "yeoh" and "C_MPa" in kwargs:
        c = kwargs["C_MPa"]
        if not isinstance(c, (list, tuple)) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                       for v in c):
            raise MaterialError(f"{c!r} must be a list of numbers [C1, C2, ...] (MPa)", key="C_MPa")
        kwargs["C_MPa"] = tuple(float(v) for v in c)
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise MaterialError(f"{law}: bad parameters {sorted(kwargs)} ({exc})") from None


def law_from_preset(name: str) -> IsoLaw:
    p = preset(name)
    return make_law(p["law"], p)
