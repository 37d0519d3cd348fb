"""UsdGeom.Mesh and the gprims to core meshes: topology.py (triangulation, primvars,
normals), reader.py (Mesh prims), gprims.py (tessellated gprims), subdiv.py
(Catmull-Clark refinement), adapter.py (geometry, instances and their updates)."""
