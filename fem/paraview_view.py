"""ParaView view of a spa-fem result folder (copied into each one as ``view.py``; mm, |u| in mm).

    xvfb-run -a pvpython view.py            writes view.png beside this file (no display needed;
                                            if VTK aborts opening the display, run it again)
    xvfb-run -a pvpython view.py --series   the same from fields.xdmf at its last time: view_series.png
    paraview --script=view.py               opens the view in the GUI

``final_state.vtu`` holds the reference mesh and the displacement, so it is warped once here.
The model is mirrored on the symmetry planes it is cut on (``sidecar.json`` ``view.mirror``) to
show the whole body; the undeformed body is drawn as grey feature edges; the colour bar is the
displacement magnitude in mm.  ``fields.xdmf`` (dolfinx) holds the mesh, the region tags and
each field as separate, unnamed blocks: the one holding ``displacement_mm`` is extracted before
the warp.  Its time axis is ``sidecar.json`` ``fields_time_axis`` (e.g. the pressure in kPa).
This file runs under pvpython only; the simulator never imports it.
"""

import json
import os
import sys

from paraview.simple import (
    Calculator,
    ColorBy,
    ExtractBlock,
    ExtractSurface,
    FeatureEdges,
    GetActiveViewOrCreate,
    GetAnimationScene,
    GetColorTransferFunction,
    GetScalarBar,
    MergeBlocks,
    Reflect,
    Render,
    ResetCamera,
    SaveScreenshot,
    Show,
    WarpByVector,
    Xdmf3ReaderT,
    XMLUnstructuredGridReader,
)

HERE = os.path.dirname(os.path.abspath(__file__))
with open(os.path.join(HERE, "sidecar.json")) as fh:
    SIDE = json.load(fh)
MIRROR = SIDE.get("view", {}).get("mirror", [])
SERIES = "--series" in sys.argv

if SERIES:
    reader = Xdmf3ReaderT(registrationName="fields", FileName=[os.path.join(HERE, "fields.xdmf")])
    reader.UpdatePipelineInformation()
    last = reader.TimestepValues[-1] if reader.TimestepValues else 0.0
    scene = GetAnimationScene()
    scene.UpdateAnimationUsingDataTimeSteps()
    scene.AnimationTime = last
    for i in range(16):  # the blocks carry no names: take the one whose points hold the displacement
        block = ExtractBlock(Input=reader, Selectors=[f"/Root/Block{i}"])
        block.UpdatePipeline(last)
        if "displacement_mm" in block.PointData.keys():
            break
    source = Calculator(Input=MergeBlocks(Input=block), ResultArrayName="u_magnitude_mm",
                        Function="mag(displacement_mm)")
else:
    source = XMLUnstructuredGridReader(registrationName="final_state",
                                       FileName=[os.path.join(HERE, "final_state.vtu")])
for axis in MIRROR:  # x_axis = 0 planes; the displacement's normal component flips with the body
    source = Reflect(Input=source, Plane=axis.upper(), Center=0.0, CopyInput=1, FlipAllInputArrays=1)
source = MergeBlocks(Input=source)
warped = WarpByVector(Input=source, Vectors=["POINTS", "displacement_mm"], ScaleFactor=1.0)

view = GetActiveViewOrCreate("RenderView")
view.ViewSize = [1200, 900]
view.OrientationAxesVisibility = 1
outline = Show(FeatureEdges(Input=ExtractSurface(Input=source), FeatureAngle=30.0, NonManifoldEdges=0), view)
outline.ColorArrayName = ["POINTS", ""]
outline.AmbientColor = outline.DiffuseColor = [0.55, 0.55, 0.55]
shown = Show(warped, view)
ColorBy(shown, ("POINTS", "u_magnitude_mm"))
shown.RescaleTransferFunctionToDataRange(True, False)
shown.SetScalarBarVisibility(view, True)
bar = GetScalarBar(GetColorTransferFunction("u_magnitude_mm"), view)
bar.Title = "displacement magnitude [mm]"
bar.ComponentTitle = ""
view.CameraPosition = [1.0, 1.0, 1.0]  # isometric, z up: the view of deformed.png
view.CameraFocalPoint = [0.0, 0.0, 0.0]
view.CameraViewUp = [0.0, 0.0, 1.0]
ResetCamera(view)
Render(view)
SaveScreenshot(os.path.join(HERE, "view_series.png" if SERIES else "view.png"), view, ImageResolution=[1200, 900])
