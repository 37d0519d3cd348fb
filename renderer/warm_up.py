"""Pay a render process's first-use costs before its first real render.

A fresh process that renders for the first time pays, besides importing, about 0.1-0.2 s
of one-off work inside the libraries: USD loads its schema and file-format plugins, OCIO
builds its processors, the core builds its GGX albedo tables (26 ms on one thread) and
its Embree device, OpenImageIO loads the EXR writer. A farm worker's spare render
subprocess (farm/worker/render_runner.py) calls `warm_up` while the worker is idle, so that a new
job's first task does not wait for any of that.

The scene is tiny and built in a temporary folder that is removed afterwards; it uses
what most stages use (a mesh and gprims, UsdPreviewSurface with a specular lobe and
clearcoat, distant, dome, rect and sphere lights, a camera, RenderSettings with a product
of several AOVs), so that the code paths a real render takes are loaded. Nothing it
touches changes what a later render computes.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from tessera.renderer.session import RenderOverrides, RenderSession, RenderStats

_STAGE = """#usda 1.0
(
    defaultPrim = "World"
    metersPerUnit = 1
    upAxis = "Y"
    renderSettingsPrimPath = "/Render/Settings"
)

def Xform "World"
{
    def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points = [(-2, -1, -2), (2, -1, -2), (2, -1, 2), (-2, -1, 2)]
        normal3f[] normals = [(0, 1, 0), (0, 1, 0), (0, 1, 0), (0, 1, 0)] (interpolation = "vertex")
        texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
        rel material:binding = </World/Looks/Glossy>
    }

    def Sphere "Ball" (prepend apiSchemas = ["MaterialBindingAPI"])
    {
        double radius = 0.5
        rel material:binding = </World/Looks/Glossy>
    }

    def Cube "Box"
    {
        double size = 0.5
        double3 xformOp:translate = (1, -0.75, 0)
        uniform token[] xformOpOrder = ["xformOp:translate"]
        color3f[] primvars:displayColor = [(0.2, 0.5, 0.8)]
    }

    def Scope "Looks"
    {
        def Material "Glossy"
        {
            token outputs:surface.connect = </World/Looks/Glossy/Surface.outputs:surface>

            def Shader "Surface"
            {
                uniform token info:id = "UsdPreviewSurface"
                color3f inputs:diffuseColor = (0.7, 0.6, 0.5)
                float inputs:roughness = 0.3
                float inputs:metallic = 0.2
                float inputs:clearcoat = 0.5
                token outputs:surface
            }
        }
    }

    def DistantLight "Sun"
    {
        float inputs:intensity = 2
        float inputs:angle = 1
        float3 xformOp:rotateXYZ = (-45, 30, 0)
        uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
    }

    def DomeLight "Sky"
    {
        float inputs:intensity = 0.2
    }

    def RectLight "Panel"
    {
        float inputs:width = 1
        float inputs:height = 1
        float inputs:intensity = 5
        double3 xformOp:translate = (0, 2, 0)
        float3 xformOp:rotateXYZ = (-90, 0, 0)
        uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]
    }

    def SphereLight "Bulb"
    {
        float inputs:radius = 0.1
        float inputs:intensity = 5
        double3 xformOp:translate = (-1, 0.5, 1)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }

    def Camera "Cam"
    {
        float focalLength = 35
        float horizontalAperture = 36
        float verticalAperture = 24
        double3 xformOp:translate = (0, 0, 5)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }
}

def Scope "Render"
{
    def RenderSettings "Settings"
    {
        rel camera = </World/Cam>
        int2 resolution = (16, 12)
        rel products = </Render/Product>
        int tessera:samples = 2
    }

    def RenderProduct "Product"
    {
        token productName = "warm_up.exr"
        rel orderedVars = [</Render/Vars/Color>, </Render/Vars/Depth>, </Render/Vars/Normal>]
    }

    def Scope "Vars"
    {
        def RenderVar "Color"
        {
            string sourceName = "color"
            token dataType = "color4h"
        }

        def RenderVar "Depth"
        {
            string sourceName = "depth"
            token dataType = "float"
        }

        def RenderVar "Normal"
        {
            string sourceName = "normal"
            token dataType = "normal3f"
        }
    }
}
"""


def warm_up(threads: int | None = None) -> RenderStats:
    """Render the built-in scene once (16x12 pixels, 2 samples) to a temporary EXR, then
    remove it; returns the render's stats (`seconds` is the whole warm-up's)."""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tessera-warm-up-") as folder:
        stage = Path(folder) / "warm_up.usda"
        stage.write_text(_STAGE)
        session = RenderSession(stage, RenderOverrides(
            threads=threads, output_paths=[str(Path(folder) / "warm_up.exr")]))
        try:
            stats = session.render_frame(0.0).stats
        finally:
            session.close()
    stats.seconds = time.perf_counter() - started
    return stats
