"""MaterialX surface nodes onto OpenPBR parameters (renderer/delegate/shading/openpbr_surfaces.py):
defaults from MaterialX's stdlib, standard_surface through MaterialX's own translation graph,
glTF PBR by the glTF spec, driven inputs passed through where the mapping is 1:1."""

from __future__ import annotations

import math

import pytest

from tessera.renderer import _core as core
from tessera.renderer.delegate.shading import openpbr_surfaces as ops
from tessera.renderer.delegate.shading.openpbr_surfaces import Bound, openpbr_parameters


def test_open_pbr_surface_maps_one_to_one_with_stdlib_defaults():
    params, warnings = openpbr_parameters("ND_open_pbr_surface_surfaceshader", {"base_color": (0.1, 0.2, 0.3)})
    assert warnings == []
    assert params["base_color"] == (0.1, 0.2, 0.3)
    assert params["specular_ior"] == 1.5 and params["coat_ior"] == pytest.approx(1.6)
    assert set(params) == set(ops.openpbr_defaults())
    assert len(params) == 37


def test_open_pbr_surface_passes_driven_inputs_through():
    marker = Bound("base_color")
    params, warnings = openpbr_parameters(
        "ND_open_pbr_surface_surfaceshader", {"base_color": marker, "geometry_normal": Bound("geometry_normal")}
    )
    assert params["base_color"] is marker
    assert params["geometry_normal"] == Bound("geometry_normal")
    assert ops.core_field("geometry_normal") == "normal"


def test_unknown_input_warns():
    _, warnings = openpbr_parameters("ND_open_pbr_surface_surfaceshader", {"base_colour": (1, 0, 0)})
    assert any("base_colour" in w for w in warnings)


def test_standard_surface_defaults_translate_by_materialx_graph():
    params, warnings = openpbr_parameters("ND_standard_surface_surfaceshader", {})
    assert warnings == []
    assert params["base_weight"] == pytest.approx(1.0)
    assert params["base_color"] == pytest.approx((0.8, 0.8, 0.8))
    assert params["specular_roughness"] == pytest.approx(0.2)
    assert params["coat_ior"] == pytest.approx(1.5)
    assert params["coat_roughness"] == pytest.approx(0.1)
    # The graph's by-eye fuzz roughness: sheen_roughness ** 0.4.
    assert params["fuzz_roughness"] == pytest.approx(0.3**0.4)
    assert params["thin_film_weight"] == 0.0
    assert params["geometry_thin_walled"] is False
    assert params["geometry_opacity"] == pytest.approx(1.0)


def test_standard_surface_coat_tints_the_base_and_metal_drops_the_coat():
    params, _ = openpbr_parameters(
        "ND_standard_surface_surfaceshader", {"coat": 0.5, "coat_color": (1.0, 0.5, 0.0), "base_color": (1.0, 1.0, 1.0)}
    )
    assert params["base_color"] == pytest.approx((1.0, 0.75, 0.5))
    assert params["coat_weight"] == pytest.approx(0.5)
    params, _ = openpbr_parameters(
        "ND_standard_surface_surfaceshader", {"coat": 0.5, "metalness": 1.0, "specular": 0.3}
    )
    assert params["coat_weight"] == 0.0 and params["specular_weight"] == 1.0


def test_standard_surface_driven_input_is_one_to_one_where_the_graph_passes_it():
    marker = Bound("base_color")
    params, warnings = openpbr_parameters(
        "ND_standard_surface_surfaceshader", {"base_color": marker, "specular_roughness": Bound("specular_roughness")}
    )
    assert params["base_color"] is marker  # coat 0: multiplied by exactly 1
    assert params["specular_roughness"] == Bound("specular_roughness")
    assert warnings == []
    # A white coat multiplies it by exactly 1: still 1:1.
    params, warnings = openpbr_parameters("ND_standard_surface_surfaceshader", {"base_color": marker, "coat": 1.0})
    assert params["base_color"] is marker and warnings == []
    # A coloured coat tints it (computed): a constant and a warning.
    params, warnings = openpbr_parameters(
        "ND_standard_surface_surfaceshader", {"base_color": marker, "coat": 1.0, "coat_color": (1.0, 0.5, 0.5)}
    )
    assert params["base_color"] == pytest.approx((0.8, 0.4, 0.4))
    assert any("'base_color'" in w and "base_color" in w for w in warnings)


def test_gltf_pbr_maps_by_the_gltf_spec():
    params, warnings = openpbr_parameters(
        "ND_gltf_pbr_surfaceshader",
        {
            "base_color": (0.5, 0.4, 0.3),
            "roughness": 0.25,
            "metallic": 0.0,
            "emissive": (1.0, 0.5, 0.0),
            "emissive_strength": 4.0,
            "sheen_color": (0.0, 0.5, 0.25),
            "sheen_roughness": 0.6,
            "iridescence_thickness": 400.0,
            "alpha": 0.3,
            "alpha_mode": 2,
            "clearcoat": 1.0,
        },
    )
    assert params["base_color"] == (0.5, 0.4, 0.3)
    assert params["specular_roughness"] == 0.25 and params["base_metalness"] == 0.0
    assert params["emission_color"] == (1.0, 0.5, 0.0) and params["emission_luminance"] == 4.0
    assert params["fuzz_weight"] == pytest.approx(0.5) and params["fuzz_color"] == pytest.approx((0, 1, 0.5))
    assert params["fuzz_roughness"] == 0.6
    assert params["thin_film_thickness"] == pytest.approx(0.4)
    assert params["geometry_opacity"] == 0.3
    assert params["coat_weight"] == 1.0 and params["coat_ior"] == 1.5
    # glTF's own defaults (stdlib): metallic 1, roughness 1, thickness 0 (thin-walled).
    params, _ = openpbr_parameters("ND_gltf_pbr_surfaceshader", {})
    assert params["base_metalness"] == 1.0 and params["specular_roughness"] == 1.0
    assert params["geometry_thin_walled"] is True and params["geometry_opacity"] == 1.0


def test_gltf_alpha_mask_and_anisotropy_rotation():
    params, _ = openpbr_parameters("ND_gltf_pbr_surfaceshader", {"alpha": 0.4, "alpha_mode": 1, "alpha_cutoff": 0.5})
    assert params["geometry_opacity"] == 0.0
    params, _ = openpbr_parameters(
        "ND_gltf_pbr_surfaceshader", {"anisotropy_strength": 0.5, "anisotropy_rotation": math.pi / 2}
    )
    assert params["specular_roughness_anisotropy"] == 0.5
    assert params["tangent"] == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)


def test_openpbr_surface_sets_constants_and_leaves_bound_at_defaults():
    params, _ = openpbr_parameters(
        "ND_open_pbr_surface_surfaceshader",
        {
            "base_color": Bound("base_color"),
            "coat_weight": 0.7,
            "geometry_thin_walled": True,
            "specular_color": (0.9, 0.8, 0.7),
        },
    )
    s = ops.openpbr_surface(params)
    assert isinstance(s, core.OpenPbrSurface)
    assert s.coat_weight == pytest.approx(0.7) and s.geometry_thin_walled is True
    assert tuple(s.specular_color) == pytest.approx((0.9, 0.8, 0.7))
    assert tuple(s.base_color) == pytest.approx((0.8, 0.8, 0.8))


def test_subsurface_and_thin_film_on_transmission_warn():
    _, warnings = openpbr_parameters(
        "ND_open_pbr_surface_surfaceshader", {"subsurface_weight": 0.5, "thin_film_weight": 1.0}
    )
    # Thin film on an opaque base is rendered: no warning for it.
    assert any("subsurface" in w for w in warnings) and not any("thin_film" in w for w in warnings)
    _, warnings = openpbr_parameters(
        "ND_open_pbr_surface_surfaceshader", {"transmission_weight": 1.0, "thin_film_weight": 1.0}
    )
    assert any("thin_film" in w and "transmission" in w for w in warnings)


def test_unknown_surface_node_is_a_key_error():
    with pytest.raises(KeyError):
        openpbr_parameters("ND_UsdPreviewSurface_surfaceshader", {})


def test_the_translation_graph_uses_only_nodes_the_evaluation_knows():
    from tessera.renderer.delegate.mtlx import stdlib

    graph = stdlib.library().getNodeGraph("NG_standard_surface_to_open_pbr_surface")
    assert graph is not None
    assert {n.getCategory() for n in graph.getNodes()} <= ops.TRANSLATION_CATEGORIES
