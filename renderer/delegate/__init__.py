"""USD to the core: one adapter module per prim family, and the stage walk.

- mesh.py: UsdGeom.Mesh and the gprims (tessellated)
- materials.py: UsdShade binding and UsdPreviewSurface
- lights.py: UsdLux
- camera.py: UsdGeom.Camera, aperture conforming, the default camera
- scene.py: the stage walk, instancing, change tracking between frames
- types.py: the records handed to the core; core_bridge.py turns them into core objects

Nothing here traces a ray, and nothing here is imported by the core.
"""

from renderer.delegate.scene import DelegateOptions, StageDelegate, UpdateStats
from renderer.delegate.types import RecordingSink

__all__ = ["DelegateOptions", "RecordingSink", "StageDelegate", "UpdateStats"]
