"""Helpers of the shading tests: images written by OIIO, stages from USDA text, and the
program and warnings a material compiles to."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from stagekit import populate

from tessera.renderer._usd import Sdf, Usd
from tessera.renderer.color import ColorManager

# usd-wg's TextureFileFormatTests among the public assets beside the checkouts
# (/work/shared/assets; README there), or a path that does not exist.
TEXTURE_FORMAT_TESTS = next((p / "shared" / "assets" / "usd-wg" / "TextureFileFormatTests"
                             for p in Path(__file__).resolve().parents if (p / "shared" / "assets").is_dir()),
                            Path("/nonexistent"))


def write_image(path: Path, pixels: np.ndarray, fmt=oiio.UINT8, **attributes) -> Path:
    """An image file of `pixels` (H, W, C), stored as `fmt` (ints are taken as stored)."""
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    spec.attribute("oiio:UnassociatedAlpha", 1)  # the texels as given, not un-premultiplied
    for name, value in attributes.items():
        spec.attribute(name.replace("__", ":"), value)
    out = oiio.ImageOutput.create(str(path))
    assert out is not None, oiio.geterror()
    assert out.open(str(path), spec), out.geterror()
    assert out.write_image(pixels), out.geterror()
    out.close()
    return path


def read_texels(path: str, fmt=oiio.FLOAT) -> np.ndarray:
    """The texels as stored (straight alpha: OIIO does not premultiply them)."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    buf = oiio.ImageBuf(str(path), 0, 0, config)
    assert not buf.has_error, buf.geterror()
    return np.asarray(buf.get_pixels(fmt))


def stage_from_usda(directory: Path, text: str, name: str = "stage.usda") -> Usd.Stage:
    path = directory / name
    path.write_text(text)
    stage = Usd.Stage.Open(str(path))
    assert stage is not None
    return stage


def compile_stage(stage: Usd.Stage, rendering: str = "lin_rec709_scene"):
    """(delegate, sink, {material path: (MaterialDesc, program)})."""
    delegate, sink = populate(stage, color=ColorManager(rendering))
    return delegate, sink


def material_of(sink, mesh: int = 0, triangle: int = 0):
    index = int(sink.meshes[mesh].material_ids[triangle])
    return sink.materials[index], sink.programs[index]


def warnings_of(delegate, prim: str) -> list[str]:
    return [p.message for p in delegate.problems if p.prim == prim]


QUAD = """
def Mesh "Quad" (prepend apiSchemas = ["MaterialBindingAPI"])
{{
    rel material:binding = <{material}>
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
    float2[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")
    uniform token subdivisionScheme = "none"
}}
"""


def usda(body: str, *quads: str) -> str:
    """A stage: `body` (materials) and a quad bound to each material path given."""
    meshes = "".join(QUAD.replace('"Quad"', f'"Quad{i}"').format(material=m)
                     for i, m in enumerate(quads))
    return f"#usda 1.0\n(\n    upAxis = \"Y\"\n)\n{body}\n{meshes}\n"


def asset(path: Path | str) -> str:
    return f"@{Sdf.AssetPath(str(path)).path}@"
