"""Off-screen PNG of a result's last state:
``python -m fem.render final_state.vtu out.png [title] [--mirror z ...]``.

Runs in its own process (see ``fem.view``).  The reference mesh is mirrored on each named
symmetry plane (the displacement with it), warped by ``displacement_mm``, its quadratic faces
subdivided so curved P2 cells look curved, and drawn coloured by |u| [mm] over the grey
feature edges of the undeformed body.
"""

from __future__ import annotations

import sys

NORMALS = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def whole_body(grid, mirror: list[str]) -> list:
    """The model and its mirror images on the symmetry planes x_i = 0 (vectors reflected)."""
    parts = [grid]
    for axis in mirror:
        parts += [p.reflect(NORMALS[axis], point=(0.0, 0.0, 0.0), transform_all_input_vectors=True) for p in parts]
    return parts


def render(vtu: str, png: str, title: str = "", mirror: list[str] | None = None) -> None:
    import pyvista

    pyvista.OFF_SCREEN = True
    grid = pyvista.read(vtu)
    pl = pyvista.Plotter(off_screen=True, window_size=(1200, 900))
    parts = whole_body(grid, mirror or [])
    lo = min(float(p["u_magnitude_mm"].min()) for p in parts)
    hi = max(float(p["u_magnitude_mm"].max()) for p in parts)
    for i, part in enumerate(parts):
        ref = part.extract_surface()
        pl.add_mesh(ref.extract_feature_edges(feature_angle=30.0, boundary_edges=True, non_manifold_edges=False,
                                              manifold_edges=False), color="grey", line_width=1, opacity=0.6)
        warped = part.warp_by_vector("displacement_mm").extract_surface(nonlinear_subdivision=3)
        pl.add_mesh(warped, scalars="u_magnitude_mm", cmap="viridis", clim=(lo, hi or 1.0), show_scalar_bar=i == 0,
                    scalar_bar_args={"title": "displacement magnitude [mm]"})
    pl.add_text(title, font_size=10)
    pl.show_axes()
    pl.camera_position = "iso"
    pl.screenshot(png)
    pl.close()


if __name__ == "__main__":
    args = sys.argv[1:]
    mirror = args[args.index("--mirror") + 1:] if "--mirror" in args else []
    args = args[: args.index("--mirror")] if "--mirror" in args else args
    render(args[0], args[1], args[2] if len(args) > 2 else "", mirror)
