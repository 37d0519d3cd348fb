"""The compiler's node table is the UsdPreviewSurface spec's: usd-core's own definitions
(usdShaders' shaderDefs.usda, through the Sdr registry) name the same inputs, types,
defaults and outputs."""

import pytest

from tessera.renderer._usd import Sdr
from tessera.renderer.delegate.shading import nodes


def _sdr(node_id):
    node = Sdr.Registry().GetShaderNodeByIdentifier(node_id)
    assert node is not None, node_id
    return node


def _same(a, b) -> bool:
    if hasattr(a, "__len__") and not isinstance(a, str):
        return len(a) == len(b) and all(abs(float(x) - float(y)) < 1e-7 for x, y in zip(a, b))
    if isinstance(a, str) or isinstance(b, str):
        return str(a) == str(b)
    return abs(float(a) - float(b)) < 1e-7


@pytest.mark.parametrize("node_id", sorted(nodes.NODES))
def test_every_input_and_default_is_the_specifications(node_id):
    ours = nodes.NODES[node_id]
    sdr = _sdr(node_id)
    assert set(ours.inputs) == set(sdr.GetShaderInputNames())
    assert set(ours.outputs) == set(sdr.GetShaderOutputNames())
    for name, port in ours.inputs.items():
        prop = sdr.GetShaderInput(name)
        sdf_type = str(prop.GetTypeAsSdfType().GetSdfType())
        assert nodes.type_width(sdf_type) == port.width, (name, sdf_type)
        default = prop.GetDefaultValue()
        if port.type == "asset":
            assert str(getattr(default, "path", default) or "") == port.default
        else:
            assert _same(port.default, default), (name, port.default, default)
        # Sdr reads connectability = "interfaceOnly" as not connectable.
        assert port.interface_only == (not prop.IsConnectable()), name
    for name, port in ours.outputs.items():
        sdf_type = str(sdr.GetShaderOutput(name).GetTypeAsSdfType().GetSdfType())
        assert nodes.type_width(sdf_type) == port.width, (name, sdf_type)


def test_the_texture_st_default_is_the_origin():
    # The spec's st is (0, 0) when unconnected: one texel, not the mesh's "st" primvar.
    assert nodes.NODES["UsdUVTexture"].inputs["st"].default == (0.0, 0.0)
