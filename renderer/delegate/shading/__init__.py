"""UsdShade networks for the core's shading programs: nodes.py (the UsdPreviewSurface
spec's nodes, inputs and defaults), network.py (the compiler: connections, registers,
bad-network warnings), program.py (the program description CoreSink hands the core),
textures.py (texture preparation: Ar resolution, usdz, UDIM, colour, the .tx cache),
mtlx_network.py (the compiler of MaterialX networks, `mtlx` render context), over
mtlx_graph.py (its nodes from USD and from the library's node graphs), mtlx_registers.py
(virtual registers allocated by liveness) and mtlx_nodes.py (MaterialX nodes as core
ops),
openpbr_surfaces.py (MaterialX open_pbr_surface, standard_surface and gltf_pbr onto the
core's OpenPbrSurface parameters)."""
