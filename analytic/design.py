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
    """Design inputs of the actuator.  Defaults are the scene defaults of the FEM (not tuned)."""

    wc_mm: float = 8.0
    wf_mm: float = 10.0
    wo_mm: float = 16.0
    length_mm: float = 100.0
    scl_thickness_mm: float = 1.0
    scl_E_MPa: float = 100.0
    fiber_pitch_mm: float = 2.0  # axial advance of the thread per turn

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
