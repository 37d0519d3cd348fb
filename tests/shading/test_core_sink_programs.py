"""CoreSink turns a program description into exactly the `_core.ShadingProgram` calls of
the issue 14 interface, and hands meshes their primvars and tangents. A recorder stands
in for the core's classes, so this runs whether or not the core has them yet."""

import numpy as np
import pytest

from tessera.renderer.delegate import core_sink
from tessera.renderer.delegate.records import MaterialDesc, MeshData
from tessera.renderer.delegate.shading.program import (
    Binding,
    Constant,
    PrimvarRead,
    ShadingProgramDesc,
    TextureFile,
    TextureLookup,
    Transform2d,
)


class RecordingProgram:
    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        def call(*args):
            self.calls.append((name, *args))
            return len([c for c in self.calls if c[0] == name]) - 1
        return call


class RecordingScene:
    def __init__(self):
        self.calls = []

    def add_material(self, surface, program=None):
        self.calls.append(("add_material", surface, program))
        return 7

    def add_mesh(self, *args, **kwargs):
        self.calls.append(("add_mesh", args, kwargs))
        return 3


PROGRAM = ShadingProgramDesc(
    textures=(TextureFile("/cache/a.tx", "repeat", "clamp"), TextureFile("/cache/b.<UDIM>.tx")),
    instructions=(
        PrimvarRead(0, "st", (0.0, 0.0, 0.0, 0.0)),
        Transform2d(1, 0, 45.0, (2.0, 2.0), (0.5, 0.0)),
        TextureLookup(2, 1, 0, (2.0, 2.0, 2.0, 1.0), (-1.0, -1.0, -1.0, 0.0), (0.0, 0.0, 1.0, 1.0)),
        TextureLookup(3, 0, 1),
        Constant(4, (0.25, 0.0, 0.0, 0.0)),
    ),
    bindings=(Binding("normal", 2, 0), Binding("diffuseColor", 3, 0), Binding("roughness", 4, 0),
              Binding("opacity", 3, 3)),
    primvars=(("st", 2),), normal_st="st")


@pytest.fixture
def sink(monkeypatch):
    monkeypatch.setattr(core_sink._core, "ShadingProgram", RecordingProgram, raising=False)
    s = core_sink.CoreSink.__new__(core_sink.CoreSink)
    s.scene = RecordingScene()
    return s


def test_the_description_becomes_the_interfaces_calls_in_order(sink):
    assert sink.add_material(MaterialDesc(roughness=0.9), PROGRAM) == 7
    (_, surface, program), = sink.scene.calls
    assert surface.roughness == pytest.approx(0.9)
    assert program.calls == [
        ("add_texture", "/cache/a.tx", "repeat", "clamp"),
        ("add_texture", "/cache/b.<UDIM>.tx", "metadata", "metadata"),
        ("primvar", 0, "st", (0.0, 0.0, 0.0, 0.0)),
        ("transform2d", 1, 0, 45.0, (2.0, 2.0), (0.5, 0.0)),
        ("texture", 2, 1, 0, (2.0, 2.0, 2.0, 1.0), (-1.0, -1.0, -1.0, 0.0), (0.0, 0.0, 1.0, 1.0)),
        ("texture", 3, 0, 1, (1.0, 1.0, 1.0, 1.0), (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
        ("constant", 4, (0.25, 0.0, 0.0, 0.0)),
        ("bind", "normal", 2, 0), ("bind", "diffuseColor", 3, 0), ("bind", "roughness", 4, 0),
        ("bind", "opacity", 3, 3),
    ]


def test_a_material_without_a_program_makes_the_call_it_always_made(sink):
    sink.add_material(MaterialDesc())
    (_, _, program), = sink.scene.calls
    assert program is None


def test_meshes_get_their_primvars_and_tangents(sink):
    tri = np.zeros((1, 3), np.uint32)
    st = np.zeros((1, 3, 2), np.float64)
    tangents = np.ones((1, 3, 4), np.float64)
    sink.add_mesh(MeshData(np.zeros((3, 3)), tri, np.zeros(1, np.uint32),
                           primvars={"st": st}, tangents=tangents))
    sink.add_mesh(MeshData(np.zeros((3, 3)), tri, np.zeros(1, np.uint32)))
    (_, _, with_program), (_, _, plain) = sink.scene.calls
    assert with_program["primvars"]["st"].dtype == np.float32
    assert with_program["tangents"].dtype == np.float32 and with_program["tangents"].shape == (1, 3, 4)
    assert "primvars" not in plain and "tangents" not in plain


def test_the_description_is_checked_as_the_core_checks_it():
    bad = ShadingProgramDesc(instructions=(Transform2d(1, 0),), bindings=(Binding("roughness", 1),))
    with pytest.raises(ValueError, match="register 0 before it is written"):
        bad.validate()
    with pytest.raises(ValueError, match="unknown input"):
        ShadingProgramDesc(instructions=(Constant(0, (0, 0, 0, 0)),),
                           bindings=(Binding("sheen", 0),)).validate()
