"""USD to the core: one adapter per prim family, and the stage walk.

- scene.py: the stage walk (StageDelegate) and frame updates
- sync.py: what the adapters of one scene share (SyncContext) and their interface
- mesh/: UsdGeom.Mesh and the gprims (topology, reader, gprims, subdiv, adapter)
- instancers.py: UsdGeom.PointInstancer
- lights.py: UsdLux
- volumes/: UsdVol (shader, fields, blackbody, adapter)
- materials.py: UsdShade binding, UsdPreviewSurface and MaterialX surfaces
- mtlx/: MaterialX: `.mtlx` documents composed into the stage as usdMtlx would (reader,
  composition hook), and stdlib.py: the standard library's node definitions and graphs
- skel.py: UsdSkel skinning
- camera.py: UsdGeom.Camera, aperture conforming, the default camera
- records.py: the records handed to the core; sink.py: the interface they go through;
  core_sink.py: that interface over `renderer._core`
- bounds.py: world-space boxes

Nothing here traces a ray, and only core_sink.py imports the core.
"""
