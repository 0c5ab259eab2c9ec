"""Cross-section of the fiber-reinforced bending actuator, as rectangles.

Coordinates of the cross-section: y up from the bottom face (y = 0, the bottom of the
strain-constraining layer, SCL), z across.  Profile "wc-wf-wo" (mm):
    channel       square wc, centred at (0, y_c), y_c = wo/2
    inner bladder silicone between the channel and the fiber wall (square wf)
    fiber wall    a thin thread layer on the square wf (a line in the beam models)
    outer layer   silicone between the fiber wall and the outer square wo
    SCL           the bottom slab y in [0, t_s] of the outer layer, full width wo
The actuator height is wo, so the channel centroid sits at half the height above the SCL
bottom.  Every dimension is in mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Rect:
    """Width (z extent) and y-interval of an axis-aligned rectangle."""

    width: float
    y0: float
    y1: float

    @property
    def area(self) -> float:
        return self.width * (self.y1 - self.y0)

    def moment(self, k: int) -> float:
        """int y^k dA."""
        return self.width * (self.y1 ** (k + 1) - self.y0 ** (k + 1)) / (k + 1)


def square_annulus(inner: float, outer: float, yc: float, cut_below: float = 0.0) -> list[Rect]:
    """Rectangles of the region between two concentric squares (side lengths), minus y < cut_below."""
    t = 0.5 * (outer - inner)
    parts = [Rect(outer, yc - outer / 2, yc - inner / 2),  # bottom strip
             Rect(outer - inner, yc - inner / 2, yc + inner / 2),  # the two side strips
             Rect(outer, yc + inner / 2, yc + outer / 2)]  # top strip
    out = []
    for r in parts:
        y0 = max(r.y0, cut_below)
        if r.y1 > y0:
            out.append(Rect(r.width, y0, r.y1))
    assert t >= 0
    return out


@dataclass(frozen=True)
class BendingDesign:
    """Design inputs of the actuator.  Defaults are those of cases/bending/base_free.toml (the
    paper's geometry and the stated assumptions); ``from_scene`` reads them from a scene file so
    that the FEM and the beam models cannot disagree on a dimension."""

    wc_mm: float = 8.0
    wf_mm: float = 10.0
    wo_mm: float = 16.0
    length_mm: float = 60.0
    scl_thickness_mm: float = 1.0
    scl_E_MPa: float = 100.0
    fiber_pitch_mm: float = 0.4  # axial advance of the thread per turn
    # rigid length beyond the bending segment to the point where the load cell pushes
    # (block force): the tip and the force-test cube
    tip_extension_mm: float = 0.0

    def __post_init__(self) -> None:
        checks = [
            (self.wc_mm > 0, f"wc_mm = {self.wc_mm} must be positive"),
            (self.wf_mm > self.wc_mm, f"wf_mm = {self.wf_mm} must exceed wc_mm = {self.wc_mm}"),
            (self.wo_mm > self.wf_mm, f"wo_mm = {self.wo_mm} must exceed wf_mm = {self.wf_mm}"),
            (self.length_mm > 0, f"length_mm = {self.length_mm} must be positive"),
            (0 < self.scl_thickness_mm <= 0.5 * (self.wo_mm - self.wf_mm),
             f"scl_thickness_mm = {self.scl_thickness_mm} must fit in the outer wall "
             f"({0.5 * (self.wo_mm - self.wf_mm)} mm)"),
            (self.scl_E_MPa > 0, f"scl_E_MPa = {self.scl_E_MPa} must be positive"),
            (self.fiber_pitch_mm > 0, f"fiber_pitch_mm = {self.fiber_pitch_mm} must be positive"),
            (self.tip_extension_mm >= 0, f"tip_extension_mm = {self.tip_extension_mm} must not be negative"),
        ]
        for ok, msg in checks:
            if not ok:
                raise ValueError(f"design: {msg}")

    @classmethod
    def from_profile(cls, profile: str, **kw: float) -> BendingDesign:
        """'8-10-16' -> wc = 8, wf = 10, wo = 16."""
        try:
            wc, wf, wo = (float(v) for v in profile.split("-"))
        except ValueError:
            raise ValueError(f"profile '{profile}' must read wc-wf-wo, e.g. 8-10-16") from None
        return cls(wc_mm=wc, wf_mm=wf, wo_mm=wo, **kw)

    @classmethod
    def from_scene(cls, path: str | Path) -> tuple[BendingDesign, dict[str, Any]]:
        """The design of an actuator scene (``extends`` resolved) and the silicone's material
        table (``materials.outer``: preset or law, and its stress_scale).

        Geometry from [geometry]; the SCL modulus from the first fiber family of
        materials.scl; the thread pitch from the |lead_mm| of materials.fiber's first family;
        the tip extension from cap_mm + cube_mm."""
        from scenes import load_scene_data

        data, _ = load_scene_data(path)
        g, mats = data.get("geometry", {}), data.get("materials", {})
        fields = {f: float(g[f]) for f in ("wc_mm", "wf_mm", "wo_mm", "length_mm", "scl_thickness_mm") if f in g}
        scl = mats.get("scl", {}).get("fibers", [])
        if scl:
            fields["scl_E_MPa"] = float(scl[0]["E_MPa"])
        fib = mats.get("fiber", {}).get("fibers", [])
        if fib and fib[0].get("lead_mm"):
            fields["fiber_pitch_mm"] = abs(float(fib[0]["lead_mm"]))
        fields["tip_extension_mm"] = float(g.get("cap_mm", 10.0)) + float(g.get("cube_mm", 0.0))
        return cls(**fields), dict(mats.get("outer", {}))

    @property
    def profile(self) -> str:
        return f"{self.wc_mm:g}-{self.wf_mm:g}-{self.wo_mm:g}"

    @property
    def yc(self) -> float:
        return 0.5 * self.wo_mm

    def inner(self) -> list[Rect]:
        return square_annulus(self.wc_mm, self.wf_mm, self.yc)

    def outer(self) -> list[Rect]:
        return square_annulus(self.wf_mm, self.wo_mm, self.yc, cut_below=self.scl_thickness_mm)

    def scl(self) -> list[Rect]:
        return [Rect(self.wo_mm, 0.0, self.scl_thickness_mm)]

    @property
    def fiber_angle_rad(self) -> float:
        """Angle of the thread from the axis at the fiber wall: tan(alpha) = perimeter / pitch."""
        return math.atan(4 * self.wf_mm / self.fiber_pitch_mm)
