"""The one place the delegate's records become `renderer._core` objects: the SceneSink
the renderer renders with (renderer/core/README.md gives every call)."""

from __future__ import annotations

import dataclasses

import numpy as np

from tessera.renderer import _core
from tessera.renderer.delegate.records import CameraDesc, LightDesc, MaterialDesc, MeshData, VolumeDesc
from tessera.renderer.delegate.shading.openpbr_surfaces import openpbr_surface
from tessera.renderer.delegate.shading.program import (
    Constant,
    Op,
    PrimvarRead,
    ShadingProgramDesc,
    TextureLookup,
    Transform2d,
)
from tessera.renderer.delegate.sink import VolumeGrid


def _matrix(m: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(m, dtype=np.float64).reshape(4, 4)


def _float32(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else np.ascontiguousarray(a, dtype=np.float32)


def shading_program(desc: ShadingProgramDesc) -> _core.ShadingProgram:
    """The description as `_core.ShadingProgram` calls, in order: textures, then the
    instructions as written (registers were allocated in topological order), then the
    bindings."""
    prog = _core.ShadingProgram()
    for texture in desc.textures:
        prog.add_texture(texture.path, texture.wrap_s, texture.wrap_t)
    for ins in desc.instructions:
        if isinstance(ins, Constant):
            prog.constant(ins.dst, ins.value)
        elif isinstance(ins, PrimvarRead):
            prog.primvar(ins.dst, ins.name, ins.fallback)
        elif isinstance(ins, Transform2d):
            prog.transform2d(ins.dst, ins.src, ins.rotation, ins.scale, ins.translation)
        elif isinstance(ins, TextureLookup):
            prog.texture(ins.dst, ins.st_src, ins.texture, ins.scale, ins.bias, ins.fallback)
        elif isinstance(ins, Op):
            prog.op(ins.name, ins.dst, list(ins.srcs), list(ins.params))
        else:
            raise TypeError(f"unknown instruction {ins!r}")
    for binding in desc.bindings:
        prog.bind(binding.input, binding.src, binding.component)
    return prog


def _volume_shader(volume: VolumeDesc) -> _core.VolumeShader:
    return _core.VolumeShader(**dataclasses.asdict(volume.shader))


class CoreSink:
    """A SceneSink over one `_core.Scene`."""

    def __init__(self) -> None:
        self.scene = _core.Scene()

    def add_mesh(self, mesh: MeshData) -> int:
        return int(self.scene.add_mesh(
            np.ascontiguousarray(mesh.points, dtype=np.float32),
            np.ascontiguousarray(mesh.triangles, dtype=np.uint32),
            np.ascontiguousarray(mesh.material_ids, dtype=np.uint32),
            normals=_float32(mesh.normals), uvs=_float32(mesh.uvs), colors=_float32(mesh.colors),
            **self._shading_arrays(mesh),
        ))

    @staticmethod
    def _shading_arrays(mesh: MeshData) -> dict:
        # Passed only when there are some, so meshes without programs make the same call
        # as before shading programs existed.
        extra = {}
        if mesh.primvars:
            extra["primvars"] = {name: np.ascontiguousarray(a, dtype=np.float32)
                                 for name, a in mesh.primvars.items()}
        if mesh.tangents is not None:
            extra["tangents"] = np.ascontiguousarray(mesh.tangents, dtype=np.float32)
        return extra

    def set_mesh_points(self, geometry: int, points: np.ndarray,
                        normals: np.ndarray | None = None) -> None:
        self.scene.set_mesh_points(geometry, np.ascontiguousarray(points, dtype=np.float32),
                                   normals=_float32(normals))

    def add_material(self, material: MaterialDesc, program: ShadingProgramDesc | None = None,
                     openpbr: dict[str, object] | None = None) -> int:
        surface = (openpbr_surface(openpbr) if openpbr is not None
                   else _core.PreviewSurface(**dataclasses.asdict(material)))
        if program is None:
            return int(self.scene.add_material(surface))
        return int(self.scene.add_material(surface, program=shading_program(program)))

    def add_instance(self, geometry: int, xform: np.ndarray, prim_id: int, instance_id: int,
                     double_sided: bool = True, left_handed: bool = False) -> int:
        return int(self.scene.add_instance(
            geometry, _matrix(xform), prim_id, instance_id,
            double_sided=double_sided, left_handed=left_handed,
        ))

    def add_instances(self, geometry: int, xforms: np.ndarray, prim_id: int,
                      instance_ids: np.ndarray, double_sided: bool = True) -> list[int]:
        """Many instances of one geometry in one call (point instancers)."""
        ids = self.scene.add_instances(
            geometry, np.ascontiguousarray(xforms, dtype=np.float64).reshape(-1, 4, 4), prim_id,
            np.ascontiguousarray(instance_ids, dtype=np.int32), double_sided=double_sided)
        return [int(i) for i in ids]

    def set_instance_transform(self, instance: int, xform: np.ndarray) -> None:
        self.scene.set_instance_transform(instance, _matrix(xform))

    def set_instance_transforms(self, instances: list[int], xforms: np.ndarray) -> None:
        self.scene.set_instance_transforms(
            np.ascontiguousarray(instances, dtype=np.uint32),
            np.ascontiguousarray(xforms, dtype=np.float64).reshape(-1, 4, 4))

    @staticmethod
    def _light(light: LightDesc) -> _core.Light:
        # Shallow: asdict would deep-copy the texture image.
        fields = {f.name: getattr(light, f.name) for f in dataclasses.fields(light)}
        fields["kind"] = getattr(_core.LightKind, light.kind)
        fields["xform"] = _matrix(light.xform)
        return _core.Light(**fields)

    def add_light(self, light: LightDesc) -> int:
        return int(self.scene.add_light(self._light(light)))

    def set_light(self, light_id: int, light: LightDesc) -> None:
        self.scene.set_light(light_id, self._light(light))

    def set_camera(self, camera: CameraDesc) -> None:
        fields = dataclasses.asdict(camera)
        fields.pop("path")
        fields["xform"] = _matrix(camera.xform)
        fields["orthographic"] = fields.pop("projection") == "orthographic"
        self.scene.set_camera(_core.Camera(**fields))

    def load_grid(self, path: str, grid: str, index: int = -1) -> VolumeGrid:
        return _core.load_vdb_grid(path, grid, index)

    def add_volume(self, volume: VolumeDesc) -> int:
        return int(self.scene.add_volume(
            _volume_shader(volume), _matrix(volume.xform), density=volume.density,
            temperature=volume.temperature, emission=volume.emission, color=volume.color,
            bounds=volume.bounds, prim_id=volume.prim_id))

    def set_volume_transform(self, volume: int, xform: np.ndarray) -> None:
        self.scene.set_volume_transform(volume, _matrix(xform))

    def set_volume(self, volume_id: int, volume: VolumeDesc | None) -> None:
        """Replace a volume's shader and grids; `volume` None leaves it empty."""
        if volume is None:
            self.scene.set_volume(volume_id, _core.VolumeShader(), _matrix(np.eye(4)))
            return
        self.scene.set_volume(
            volume_id, _volume_shader(volume), _matrix(volume.xform), density=volume.density,
            temperature=volume.temperature, emission=volume.emission, color=volume.color,
            bounds=volume.bounds, prim_id=volume.prim_id)

    def set_blackbody_table(self, table: np.ndarray, max_kelvin: float) -> None:
        self.scene.set_blackbody_table(np.ascontiguousarray(table, dtype=np.float32),
                                       float(max_kelvin))

    def commit(self) -> None:
        self.scene.commit()
