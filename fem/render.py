"""Off-screen PNG of a deformed mesh: ``python -m fem.render mesh.vtu out.png [title]``.

Runs in its own process (see ``fem.output.ResultFolder.render``).  Colours are |u| in mm.
"""

from __future__ import annotations

import sys


def render(vtu: str, png: str, title: str = "", scalars: str = "u_magnitude_mm") -> None:
    import pyvista

    pyvista.OFF_SCREEN = True
    grid = pyvista.read(vtu)
    pl = pyvista.Plotter(off_screen=True, window_size=(1200, 900))
    pl.add_mesh(grid, scalars=scalars, cmap="viridis", scalar_bar_args={"title": "|u| [mm]"})
    pl.add_text(title, font_size=10)
    pl.show_axes()
    pl.camera_position = "iso"
    pl.screenshot(png)
    pl.close()


if __name__ == "__main__":
    render(sys.argv[1], sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else "")
