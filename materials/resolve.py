"""A scene's material table (``scenes.MaterialSpec``) turned into laws.

The isochoric law comes from a preset or from the law's own parameters, is scaled by the
table's ``stress_scale`` (1 unless the calibration protocol sets it), gets its volumetric
energy from ``kappa_MPa`` or ``kappa_over_mu`` and its fiber families; its Drucker stability
over the three standard tests is checked once here (the run then reports whether its strains
reached an unstable range, see ``StabilityReport.onset_I1bar_minus_3``).
"""

from __future__ import annotations

from dataclasses import dataclass

from scenes import FiberSpec, MaterialSpec, SceneError

from .errors import MaterialError
from .laws import Fiber, IsoLaw, Volumetric, scale_law
from .presets import law_from_preset, make_law, preset
from .stability import StabilityReport, drucker_check


@dataclass(frozen=True)
class ResolvedMaterial:
    iso: IsoLaw
    vol: Volumetric
    fibers: tuple[tuple[Fiber, FiberSpec], ...]
    density_kg_m3: float
    stability: StabilityReport


def resolve_material(region: str, spec: MaterialSpec) -> ResolvedMaterial:
    """Turn a material table into laws; apply the scene's policy on Drucker instability
    (``on_unstable = "refuse"`` refuses a law with any unstable range at all)."""
    where = f"scene.materials.{region}"
    try:
        if spec.preset:
            iso = law_from_preset(spec.preset)
            density = spec.density_kg_m3 or float(preset(spec.preset).get("density_kg_m3", 0.0))
        else:
            iso = make_law(spec.law, spec.params)
            density = spec.density_kg_m3
        iso = scale_law(iso, spec.stress_scale)
        kappa = spec.kappa_MPa if spec.kappa_MPa > 0 else spec.kappa_over_mu * iso.mu0
        vol = Volumetric(kappa_MPa=kappa)
        fibers = tuple((Fiber(E_MPa=f.E_MPa, tension_only=f.tension_only, toe_I4=f.toe_I4), f) for f in spec.fibers)
    except MaterialError as exc:
        raise SceneError(f"{where}.{exc.key}: {exc}" if exc.key else f"{where}: {exc}") from None
    report = drucker_check(iso)
    if not report.stable and spec.on_unstable == "refuse":
        raise SceneError(f"{where}: law is not Drucker-stable (unstable in {report.summary()}); "
                         "on_unstable = 'refuse'")
    return ResolvedMaterial(iso=iso, vol=vol, fibers=fibers, density_kg_m3=density, stability=report)
