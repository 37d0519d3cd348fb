"""The scene sink: everything the adapters call on the core scene, in record form.

`SceneSink` is `renderer._core.Scene`'s interface (renderer/core/README.md) with the
delegate's records in place of the core's structs. Every sink implements all of it:
`CoreSink` (renderer/delegate/core_sink.py) for rendering, and the tests' recording
sink (tests/recording_sink.py), so an adapter never asks a sink what it can do.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from tessera.renderer.delegate.records import CameraDesc, LightDesc, MaterialDesc, MeshData, VolumeDesc
from tessera.renderer.delegate.shading.program import ShadingProgramDesc

Box = tuple[tuple[float, float, float], tuple[float, float, float]]


class VolumeGrid(Protocol):
    """A grid handle as `_core.load_vdb_grid` returns it (only what the adapter reads)."""

    @property
    def value_type(self) -> str: ...  # "float" | "vec3"

    @property
    def active_voxels(self) -> int: ...

    @property
    def nan_voxels(self) -> int: ...  # NaN/Inf voxels the core made inactive

    @property
    def world_bounds(self) -> Box | None: ...  # in the volume's local space


class SceneSink(Protocol):
    """What the adapters call; ids are the core's (geometry, instance, light, volume)."""

    # meshes and their instances
    def add_mesh(self, mesh: MeshData) -> int: ...
    def set_mesh_points(self, geometry: int, points: np.ndarray,
                        normals: np.ndarray | None = None) -> None: ...
    # `program` drives the inputs it binds; the others keep `material`'s constants. With
    # `openpbr` (OpenPBR parameter name -> constant: an OpenPBR surface), the material is
    # an OpenPBR Surface and `program` binds OpenPBR names; `material` is then unused.
    def add_material(self, material: MaterialDesc, program: ShadingProgramDesc | None = None,
                     openpbr: dict[str, object] | None = None) -> int: ...
    def add_instance(self, geometry: int, xform: np.ndarray, prim_id: int, instance_id: int,
                     double_sided: bool = True, left_handed: bool = False) -> int: ...
    def add_instances(self, geometry: int, xforms: np.ndarray, prim_id: int,
                      instance_ids: np.ndarray, double_sided: bool = True) -> list[int]: ...
    def set_instance_transform(self, instance: int, xform: np.ndarray) -> None: ...
    def set_instance_transforms(self, instances: list[int], xforms: np.ndarray) -> None: ...

    # lights and the camera
    def add_light(self, light: LightDesc) -> int: ...
    def set_light(self, light_id: int, light: LightDesc) -> None: ...
    def set_camera(self, camera: CameraDesc) -> None: ...

    # volumes
    def load_grid(self, path: str, grid: str, index: int = -1) -> VolumeGrid: ...
    def add_volume(self, volume: VolumeDesc) -> int: ...
    def set_volume_transform(self, volume: int, xform: np.ndarray) -> None: ...
    def set_volume(self, volume_id: int, volume: VolumeDesc | None) -> None: ...
    def set_blackbody_table(self, table: np.ndarray, max_kelvin: float) -> None: ...

    def commit(self) -> None: ...
