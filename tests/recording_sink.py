"""A SceneSink that keeps what it is given, for the scene-layer tests (no core needed).

It implements all of renderer/delegate/sink.py's SceneSink, as CoreSink does, and logs
the calls that change the scene after it was built (`updates()`): the delegate's tests
check change tracking against it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tessera.renderer.delegate.records import CameraDesc, LightDesc, MaterialDesc, MeshData, VolumeDesc
from tessera.renderer.delegate.shading.program import ShadingProgramDesc
from tessera.renderer.delegate.sink import Box, VolumeGrid


@dataclass
class InstanceRecord:
    geometry: int
    xform: np.ndarray
    prim_id: int
    instance_id: int
    double_sided: bool
    left_handed: bool


@dataclass
class GridRecord:
    """A grid handle that loads nothing (renderer/delegate/sink.py, VolumeGrid)."""

    path: str
    grid: str
    index: int = -1
    value_type: str = "float"
    active_voxels: int = 1
    nan_voxels: int = 0
    world_bounds: Box | None = None


@dataclass
class RecordingSink:
    """Everything the delegate hands the core, in lists indexed by the ids it returned.

    Grids are GridRecords (a scalar grid unless `value_types` names the grid), or what
    `loader` returns (e.g. `_core.load_vdb_grid`, or a stand-in that fails as it does)."""

    meshes: list[MeshData] = field(default_factory=list)
    materials: list[MaterialDesc] = field(default_factory=list)
    programs: list[ShadingProgramDesc | None] = field(default_factory=list)  # per material
    openpbr: list[dict | None] = field(default_factory=list)  # per material: OpenPBR constants
    instances: list[InstanceRecord] = field(default_factory=list)
    lights: list[LightDesc] = field(default_factory=list)
    camera: CameraDesc | None = None
    volumes: list[VolumeDesc | None] = field(default_factory=list)
    grids: list[GridRecord] = field(default_factory=list)
    blackbody_table: tuple[np.ndarray, float] | None = None
    loader: Callable[[str, str, int], VolumeGrid] | None = None
    value_types: dict[str, str] = field(default_factory=dict)  # grid name -> "vec3"
    commits: int = 0
    calls: list[tuple[str, int]] = field(default_factory=list)

    # meshes and their instances

    def add_mesh(self, mesh: MeshData) -> int:
        self.meshes.append(mesh)
        self.calls.append(("add_mesh", len(self.meshes) - 1))
        return len(self.meshes) - 1

    def set_mesh_points(self, geometry: int, points: np.ndarray,
                        normals: np.ndarray | None = None) -> None:
        mesh = self.meshes[geometry]
        mesh.points = points
        if normals is not None:
            mesh.normals = normals
        self.calls.append(("set_mesh_points", geometry))

    def add_material(self, material: MaterialDesc, program: ShadingProgramDesc | None = None,
                     openpbr: dict[str, object] | None = None) -> int:
        if program is not None and openpbr is None:
            program.validate()  # what the core's add_material checks
        self.openpbr.append(openpbr)
        self.materials.append(material)
        self.programs.append(program)
        return len(self.materials) - 1

    def add_instance(self, geometry: int, xform: np.ndarray, prim_id: int, instance_id: int,
                     double_sided: bool = True, left_handed: bool = False) -> int:
        self.instances.append(InstanceRecord(geometry, np.array(xform), prim_id, instance_id,
                                             double_sided, left_handed))
        self.calls.append(("add_instance", len(self.instances) - 1))
        return len(self.instances) - 1

    def add_instances(self, geometry: int, xforms: np.ndarray, prim_id: int,
                      instance_ids: np.ndarray, double_sided: bool = True) -> list[int]:
        return [self.add_instance(geometry, xform, prim_id, int(i), double_sided, False)
                for xform, i in zip(xforms, instance_ids)]

    def set_instance_transform(self, instance: int, xform: np.ndarray) -> None:
        self.instances[instance].xform = np.array(xform)
        self.calls.append(("set_instance_transform", instance))

    def set_instance_transforms(self, instances: list[int], xforms: np.ndarray) -> None:
        for instance, xform in zip(instances, xforms):
            self.set_instance_transform(instance, xform)

    # lights and the camera

    def add_light(self, light: LightDesc) -> int:
        self.lights.append(light)
        self.calls.append(("add_light", len(self.lights) - 1))
        return len(self.lights) - 1

    def set_light(self, light_id: int, light: LightDesc) -> None:
        self.lights[light_id] = light
        self.calls.append(("set_light", light_id))

    def set_camera(self, camera: CameraDesc) -> None:
        self.camera = camera

    # volumes

    def load_grid(self, path: str, grid: str, index: int = -1) -> VolumeGrid:
        if self.loader is not None:
            return self.loader(path, grid, index)
        record = GridRecord(path, grid, index, self.value_types.get(grid, "float"))
        self.grids.append(record)
        return record

    def add_volume(self, volume: VolumeDesc) -> int:
        self.volumes.append(volume)
        self.calls.append(("add_volume", len(self.volumes) - 1))
        return len(self.volumes) - 1

    def set_volume_transform(self, volume: int, xform: np.ndarray) -> None:
        self.volumes[volume].xform = np.array(xform)
        self.calls.append(("set_volume_transform", volume))

    def set_volume(self, volume_id: int, volume: VolumeDesc | None) -> None:
        self.volumes[volume_id] = volume
        self.calls.append(("set_volume", volume_id))

    def set_blackbody_table(self, table: np.ndarray, max_kelvin: float) -> None:
        self.blackbody_table = (np.array(table), float(max_kelvin))

    def commit(self) -> None:
        self.commits += 1

    def updates(self) -> list[tuple[str, int]]:
        """Calls other than the initial adds."""
        return [c for c in self.calls if c[0].startswith("set_")]
