"""The one place the delegate's records become `renderer._core` objects.

Everything here follows renderer/core/README.md. The core is imported lazily so that the
rest of the scene layer works (and is tested) without it being built.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from renderer.delegate.types import CameraDesc, LightDesc, MaterialDesc, MeshData
from renderer.errors import CoreUnavailableError


def load_core():
    """The `renderer._core` module, or CoreUnavailableError naming the fix."""
    try:
        from renderer import _core  # type: ignore[attr-defined]
    except ImportError as error:
        raise CoreUnavailableError(
            f"the C++ core renderer._core is not built ({error}); run `make core`"
        ) from None
    return _core


def make_struct(cls: Any, fields: dict[str, Any]) -> Any:
    """Build a nanobind struct from keyword fields; falls back to default construction
    plus attribute assignment for bindings that expose fields but no keyword init."""
    try:
        return cls(**fields)
    except TypeError:
        obj = cls()
        for name, value in fields.items():
            setattr(obj, name, value)
        return obj


def _matrix(m: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(m, dtype=np.float64).reshape(4, 4)


def render_settings(core, **fields):
    """`_core.RenderSettings`; `pixel_aspect` is passed only to a core that has it (the
    built core maps the conformed apertures onto the pixels independently in x and y,
    which already gives non-square pixels their shape)."""
    if "pixel_aspect" in fields and not hasattr(core.RenderSettings(), "pixel_aspect"):
        fields.pop("pixel_aspect")
    return make_struct(core.RenderSettings, fields)


class CoreSink:
    """A SceneSink over one `_core.Scene`."""

    def __init__(self, core=None):
        self.core = core or load_core()
        self.scene = self.core.Scene()

    def add_mesh(self, mesh: MeshData) -> int:
        def opt(a):
            return None if a is None else np.ascontiguousarray(a, dtype=np.float32)

        return int(self.scene.add_mesh(
            np.ascontiguousarray(mesh.points, dtype=np.float32),
            np.ascontiguousarray(mesh.triangles, dtype=np.uint32),
            np.ascontiguousarray(mesh.material_ids, dtype=np.uint32),
            normals=opt(mesh.normals), uvs=opt(mesh.uvs), colors=opt(mesh.colors),
        ))

    def set_mesh_points(self, geometry: int, points: np.ndarray, normals=None) -> None:
        self.scene.set_mesh_points(
            geometry, np.ascontiguousarray(points, dtype=np.float32),
            normals=None if normals is None else np.ascontiguousarray(normals, dtype=np.float32),
        )

    def add_material(self, material: MaterialDesc) -> int:
        fields = dataclasses.asdict(material)
        return int(self.scene.add_material(make_struct(self.core.PreviewSurface, fields)))

    def add_instance(self, geometry, xform, prim_id, instance_id, double_sided=True,
                     left_handed=False) -> int:
        return int(self.scene.add_instance(
            geometry, _matrix(xform), prim_id, instance_id,
            double_sided=double_sided, left_handed=left_handed,
        ))

    def set_instance_transform(self, instance: int, xform: np.ndarray) -> None:
        self.scene.set_instance_transform(instance, _matrix(xform))

    def add_instances(self, geometry: int, xforms: np.ndarray, prim_id: int,
                      instance_ids: np.ndarray, double_sided: bool = True) -> list[int]:
        """Many instances of one geometry in one call (point instancers)."""
        ids = self.scene.add_instances(
            geometry, np.ascontiguousarray(xforms, dtype=np.float64).reshape(-1, 4, 4), prim_id,
            np.ascontiguousarray(instance_ids, dtype=np.int32), double_sided=double_sided)
        return [int(i) for i in ids]

    def set_instance_transforms(self, instances: list[int], xforms: np.ndarray) -> None:
        self.scene.set_instance_transforms(
            np.ascontiguousarray(instances, dtype=np.uint32),
            np.ascontiguousarray(xforms, dtype=np.float64).reshape(-1, 4, 4))

    def _light(self, light: LightDesc):
        fields = dataclasses.asdict(light)
        fields["kind"] = getattr(self.core.LightKind, light.kind)
        fields["xform"] = _matrix(light.xform)
        return make_struct(self.core.Light, fields)

    def add_light(self, light: LightDesc) -> int:
        return int(self.scene.add_light(self._light(light)))

    def set_light(self, light_id: int, light: LightDesc) -> None:
        self.scene.set_light(light_id, self._light(light))

    def set_camera(self, camera: CameraDesc) -> None:
        fields = dataclasses.asdict(camera)
        fields.pop("path")
        fields["xform"] = _matrix(camera.xform)
        if not hasattr(self.core.Camera(), "projection"):
            # The built core takes a bool instead of README's projection string.
            fields["orthographic"] = fields.pop("projection") == "orthographic"
        self.scene.set_camera(make_struct(self.core.Camera, fields))

    # Volumes (renderer/delegate/volumes.py builds the records; grids are core handles)

    def load_grid(self, path: str, grid: str, index: int = -1):
        return self.core.load_vdb_grid(path, grid, index)

    def add_volume(self, volume) -> int:
        shader = make_struct(self.core.VolumeShader, dataclasses.asdict(volume.shader))
        return int(self.scene.add_volume(
            shader, _matrix(volume.xform), density=volume.density,
            temperature=volume.temperature, emission=volume.emission, color=volume.color,
            bounds=volume.bounds, prim_id=volume.prim_id))

    def set_volume_transform(self, volume: int, xform: np.ndarray) -> None:
        self.scene.set_volume_transform(volume, _matrix(xform))

    def set_volume(self, volume_id: int, volume) -> None:
        """Replace a volume's shader and grids; `volume` None leaves it empty."""
        if volume is None:
            self.scene.set_volume(volume_id, self.core.VolumeShader(), _matrix(np.eye(4)))
            return
        shader = make_struct(self.core.VolumeShader, dataclasses.asdict(volume.shader))
        self.scene.set_volume(
            volume_id, shader, _matrix(volume.xform), density=volume.density,
            temperature=volume.temperature, emission=volume.emission, color=volume.color,
            bounds=volume.bounds, prim_id=volume.prim_id)

    def set_blackbody_table(self, table: np.ndarray, max_kelvin: float) -> None:
        self.scene.set_blackbody_table(np.ascontiguousarray(table, dtype=np.float32),
                                       float(max_kelvin))

    def commit(self) -> None:
        self.scene.commit()
