"""OpenPBR-family MaterialX surfaces rendered end to end (USD -> delegate -> core): an
open_pbr_surface and a standard_surface whose base colour a tiledimage drives, with every
lobe but a Lambertian base off, give the pixels of the same graph on a Lambertian
UsdPreviewSurface; an emissive open_pbr_surface makes its mesh a light."""

import numpy as np
from test_mtlx_network import MATERIALX, _render, _textures

LAMBERT_PREVIEW = MATERIALX.replace(
    'float inputs:roughness.connect = </M/Graph.outputs:rough>',
    'int inputs:useSpecularWorkflow = 1\n        color3f inputs:specularColor = (0, 0, 0)')

OPENPBR = MATERIALX.replace(
    'uniform token info:id = "ND_UsdPreviewSurface_surfaceshader"\n'
    '        float inputs:roughness.connect = </M/Graph.outputs:rough>\n'
    '        color3f inputs:diffuseColor.connect = </M/Graph.outputs:color>',
    'uniform token info:id = "ND_open_pbr_surface_surfaceshader"\n'
    '        float inputs:specular_weight = 0\n'
    '        color3f inputs:base_color.connect = </M/Graph.outputs:color>')

STANDARD = MATERIALX.replace(
    'uniform token info:id = "ND_UsdPreviewSurface_surfaceshader"\n'
    '        float inputs:roughness.connect = </M/Graph.outputs:rough>\n'
    '        color3f inputs:diffuseColor.connect = </M/Graph.outputs:color>',
    'uniform token info:id = "ND_standard_surface_surfaceshader"\n'
    '        float inputs:base = 1\n'
    '        float inputs:specular = 0\n'
    '        color3f inputs:base_color.connect = </M/Graph.outputs:color>')


def test_openpbr_and_standard_surface_bases_render_as_the_lambertian_preview_surface(tmp_path):
    assert OPENPBR != MATERIALX and STANDARD != MATERIALX and LAMBERT_PREVIEW != MATERIALX
    _textures(tmp_path)
    preview, preview_warnings = _render(tmp_path, "preview", LAMBERT_PREVIEW)
    rgb = preview[..., :3]
    assert (rgb[..., 0] > 1.5 * rgb[..., 2]).sum() > 50 and (rgb[..., 2] > 1.5 * rgb[..., 0]).sum() > 50
    for name, material in (("openpbr", OPENPBR), ("standard", STANDARD)):
        image, warnings = _render(tmp_path, name, material)
        assert not [w for w in warnings if "OpenPBR surfaces are not in this build" in w], warnings
        other = image[..., :3]
        # A lone Lambertian lobe under a distant light, the same pixel samples: the same
        # radiance up to float rounding in the two BSDFs' arithmetic.
        assert abs(other.mean() / rgb.mean() - 1) < 2e-3, (name, other.mean(), rgb.mean())
        assert np.abs(other - rgb).max() < 0.02 * rgb.max() + 1e-6, name


EMISSIVE = MATERIALX.replace(
    'uniform token info:id = "ND_UsdPreviewSurface_surfaceshader"\n'
    '        float inputs:roughness.connect = </M/Graph.outputs:rough>\n'
    '        color3f inputs:diffuseColor.connect = </M/Graph.outputs:color>',
    'uniform token info:id = "ND_open_pbr_surface_surfaceshader"\n'
    '        float inputs:emission_luminance = 2\n'
    '        color3f inputs:emission_color = (1, 0.5, 0.25)\n'
    '        float inputs:base_weight = 0\n'
    '        float inputs:specular_weight = 0')


EMISSIVE_PREVIEW = MATERIALX.replace(
    'float inputs:roughness.connect = </M/Graph.outputs:rough>\n'
    '        color3f inputs:diffuseColor.connect = </M/Graph.outputs:color>',
    'color3f inputs:emissiveColor = (2, 1, 0.5)\n'
    '        color3f inputs:diffuseColor = (0, 0, 0)\n'
    '        int inputs:useSpecularWorkflow = 1\n'
    '        color3f inputs:specularColor = (0, 0, 0)')


def test_an_emissive_openpbr_surface_shows_its_radiance(tmp_path):
    _textures(tmp_path)
    unlit = ("def DistantLight", "def Xform")  # nothing else lights the scene
    image, _ = _render(tmp_path, "emissive", EMISSIVE.replace(*unlit))
    reference, _ = _render(tmp_path, "reference", EMISSIVE_PREVIEW.replace(*unlit))
    covered = image[..., 3] > 0.999
    rgb, expected = image[..., :3][covered], reference[..., :3][covered]
    assert rgb.size > 0 and EMISSIVE_PREVIEW != MATERIALX
    # emission_luminance x emission_color is the radiance (docs/materials.md), as
    # UsdPreviewSurface's emissiveColor is (both authored in the document's colour space).
    assert np.allclose(rgb.mean(axis=0), expected.mean(axis=0), rtol=1e-4), (rgb.mean(axis=0),
                                                                            expected.mean(axis=0))
    assert rgb.mean() > 0.5
