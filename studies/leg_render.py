"""Off-screen PNG of the cuff wrapped on the leg, inflated: a run's ``peak_state.vtu`` (the
state of the largest total pressure, fem.run), mirrored on the symmetry plane Y = 0, the cuff's
layers coloured by |u| over the skin.

    python -m studies.leg_render peak_state.vtu out.png [title]

Runs in its own process (see fem.view: VTK's software OpenGL and PETSc do not share one).
"""

from __future__ import annotations

import sys

import numpy as np

from geometry.leg import REGIONS

CUFF_REGIONS = ("top", "wall", "base")
REGION_IDS = {name: i + 1 for i, name in enumerate(REGIONS)}  # the physical groups' tags, in order


def render(vtu: str, png: str, title: str = "") -> None:
    import pyvista

    pyvista.OFF_SCREEN = True
    grid = pyvista.read(vtu)
    pl = pyvista.Plotter(off_screen=True, window_size=(1400, 900))
    parts = [grid, grid.reflect((0.0, 1.0, 0.0), point=(0.0, 0.0, 0.0), transform_all_input_vectors=True)]
    hi = float(grid.point_data["u_magnitude_mm"].max()) or 1.0
    cuff_ids = [REGION_IDS[r] for r in CUFF_REGIONS]
    for i, part in enumerate(parts):
        warped = part.warp_by_vector("displacement_mm")
        region = np.asarray(part.cell_data["region"])
        skin = warped.extract_cells(region == REGION_IDS["skin"]).extract_surface(nonlinear_subdivision=1)
        cuff = warped.extract_cells(np.isin(region, cuff_ids)).extract_surface(nonlinear_subdivision=2)
        pl.add_mesh(skin, color="#d9b99b")
        pl.add_mesh(cuff, scalars="u_magnitude_mm", cmap="viridis", clim=(0.0, hi), show_scalar_bar=i == 0,
                    scalar_bar_args={"title": "displacement magnitude [mm]"})
    if title:
        pl.add_text(title, font_size=10)
    pl.camera_position = [(-420.0, -520.0, 420.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)]
    pl.screenshot(png)
    pl.close()


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        print(__doc__, file=sys.stderr)
        raise SystemExit(2)
    render(*sys.argv[1:])
