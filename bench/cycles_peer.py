"""Blender Cycles as a benchmark peer, run in its own interpreter (build/venv-cycles: the
`bpy` wheel pins numpy < 2 and Python 3.11, which the project's venv does not share).

    build/venv-cycles/bin/python bench/cycles_peer.py scene.json

builds the scene that bench/textured_scene.py or bench/material_ball_scene.py described,
then answers one command per line on stdin, `render <spp> <seed> <out.exr>`, with one JSON
line on stdout: {"seconds": ..., "file": ...}. The seconds are bpy.ops.render.render's
(Cycles' sync of an unchanged scene, its render and the film; the EXR write after it is not
counted).

USD is Y-up and Blender Z-up: points map as (x, y, z) -> (x, -z, y), and the environment
texture is turned by a quarter turn about Z so that the lat-long map's centre (+Z in
UsdLux's OpenEXR convention) falls where it does for Tessera and Mitsuba.
"""

from __future__ import annotations

import json
import math
import sys
import time

import bpy
import numpy as np
from mathutils import Matrix

USD_TO_BLENDER = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=np.float64)


def _reset() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _image(path: str, non_color: bool):
    image = bpy.data.images.load(path)
    image.colorspace_settings.name = "Non-Color" if non_color else "sRGB"
    return image


def _emission(mat, radiance) -> None:
    """An Emission shader whose strength 1 and colour `radiance` is that radiance."""
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    out = nodes.new("ShaderNodeOutputMaterial")
    emit = nodes.new("ShaderNodeEmission")
    emit.inputs["Color"].default_value = (*radiance, 1.0)
    emit.inputs["Strength"].default_value = 1.0
    links.new(emit.outputs["Emission"], out.inputs["Surface"])


def _material(name: str, spec: dict):
    """A Principled BSDF from `spec`: base_color and roughness (a value or an image file),
    and optionally metallic, normal, opacity, transmission, ior, coat_weight,
    coat_roughness, coat_ior, distribution ("GGX" or "MULTI_GGX"); or, with `emission`
    (linear RGB radiance), an Emission shader alone."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    if "emission" in spec:
        _emission(mat, spec["emission"])
        return mat
    out = nodes.new("ShaderNodeOutputMaterial")
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    if "distribution" in spec:
        bsdf.distribution = spec["distribution"]
    bsdf.inputs["IOR"].default_value = float(spec.get("ior", 1.5))
    bsdf.inputs["Specular IOR Level"].default_value = 0.5
    bsdf.inputs["Metallic"].default_value = float(spec.get("metallic", 0.0))
    bsdf.inputs["Transmission Weight"].default_value = float(spec.get("transmission", 0.0))
    bsdf.inputs["Coat Weight"].default_value = float(spec.get("coat_weight", 0.0))
    bsdf.inputs["Coat Roughness"].default_value = float(spec.get("coat_roughness", 0.03))
    bsdf.inputs["Coat IOR"].default_value = float(spec.get("coat_ior", 1.5))
    uv = nodes.new("ShaderNodeUVMap")

    def texture(path: str, non_color: bool):
        node = nodes.new("ShaderNodeTexImage")
        node.image = _image(path, non_color)
        node.interpolation = "Linear"
        node.extension = "REPEAT"
        links.new(uv.outputs["UV"], node.inputs["Vector"])
        return node

    color = None
    if isinstance(spec["base_color"], str):
        color = texture(spec["base_color"], False)
        links.new(color.outputs["Color"], bsdf.inputs["Base Color"])
    else:
        bsdf.inputs["Base Color"].default_value = (*spec["base_color"], 1.0)
    if isinstance(spec["roughness"], str):
        rough = texture(spec["roughness"], True)
        links.new(rough.outputs["Color"], bsdf.inputs["Roughness"])
    else:
        bsdf.inputs["Roughness"].default_value = float(spec["roughness"])
    if "normal" in spec:
        nmap = nodes.new("ShaderNodeNormalMap")
        nmap.space = "TANGENT"
        links.new(texture(spec["normal"], True).outputs["Color"], nmap.inputs["Color"])
        links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    if "opacity" in spec and color is not None:
        # A cut-out: alpha >= 0.5 is surface, the rest is not (UsdPreviewSurface's threshold).
        step = nodes.new("ShaderNodeMath")
        step.operation = "GREATER_THAN"
        step.inputs[1].default_value = 0.4999
        links.new(color.outputs["Alpha"], step.inputs[0])
        links.new(step.outputs["Value"], bsdf.inputs["Alpha"])
    return mat


def _mesh(name: str, arrays, material, camera_visible: bool = True) -> None:
    points = arrays[f"{name}_points"].astype(np.float64) @ USD_TO_BLENDER.T
    tris = arrays[f"{name}_triangles"]
    uvs = arrays[f"{name}_uvs"]
    normals = arrays[f"{name}_normals"].astype(np.float64) @ USD_TO_BLENDER.T
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(points.tolist(), [], tris.tolist())
    uv_layer = mesh.uv_layers.new(name="st")
    loop_vertices = np.array([loop.vertex_index for loop in mesh.loops])
    uv_layer.data.foreach_set("uv", uvs[loop_vertices].reshape(-1))
    mesh.normals_split_custom_set_from_vertices(normals.tolist())
    for poly in mesh.polygons:
        poly.use_smooth = True
    mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    obj.visible_camera = camera_visible
    bpy.context.scene.collection.objects.link(obj)


def _world(sky: str | None, color=None) -> None:
    """The background: the lat-long map `sky`, or the constant radiance `color`."""
    world = bpy.data.worlds.new("sky")
    bpy.context.scene.world = world
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputWorld")
    bg = nodes.new("ShaderNodeBackground")
    if sky is None:
        bg.inputs["Color"].default_value = (*color, 1.0)
        bg.inputs["Strength"].default_value = 1.0
        links.new(bg.outputs["Background"], out.inputs["Surface"])
        return
    env = nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(sky)
    env.image.colorspace_settings.name = "Linear Rec.709"
    env.interpolation = "Linear"
    coord = nodes.new("ShaderNodeTexCoord")
    mapping = nodes.new("ShaderNodeMapping")
    mapping.vector_type = "VECTOR"
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(90.0))
    links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    links.new(env.outputs["Color"], bg.inputs["Color"])
    links.new(bg.outputs["Background"], out.inputs["Surface"])


def _camera(matrix, fov_degrees: float) -> None:
    cam = bpy.data.cameras.new("camera")
    cam.sensor_fit = "HORIZONTAL"
    cam.angle = math.radians(fov_degrees)
    cam.clip_start, cam.clip_end = 0.01, 100.0
    obj = bpy.data.objects.new("camera", cam)
    bpy.context.scene.collection.objects.link(obj)
    m = np.array(matrix).T  # USD rows -> column-vector camera-to-world
    world = np.eye(4)
    world[:3, :3] = USD_TO_BLENDER @ m[:3, :3]
    world[:3, 3] = USD_TO_BLENDER @ m[:3, 3]
    obj.matrix_world = Matrix(world.tolist())
    bpy.context.scene.camera = obj


def build(description: dict) -> None:
    _reset()
    scene = bpy.context.scene
    arrays = np.load(description["arrays"])
    for entry in description["meshes"]:
        _mesh(entry["name"], arrays, _material(entry["name"], entry["material"]), entry.get("camera_visible", True))
    _world(description.get("sky"), description.get("sky_color"))
    _camera(description["camera_matrix"], description["fov_degrees"])
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device = "CPU"
    cycles.use_adaptive_sampling = False
    cycles.use_denoising = False
    depth = int(description["max_depth"])
    cycles.max_bounces = depth
    cycles.diffuse_bounces = cycles.glossy_bounces = cycles.transmission_bounces = depth
    cycles.transparent_max_bounces = 64
    cycles.caustics_reflective = cycles.caustics_refractive = True
    cycles.blur_glossy = 0.0
    cycles.sample_clamp_direct = cycles.sample_clamp_indirect = 0.0
    cycles.pixel_filter_type = "BOX"
    cycles.filter_width = 1.0
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2
    scene.render.resolution_x = int(description["width"])
    scene.render.resolution_y = int(description["height"])
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.view_settings.view_transform = "Standard"
    scene.render.film_transparent = False


def render(samples: int, seed: int, out: str) -> float:
    scene = bpy.context.scene
    scene.cycles.samples = samples
    scene.cycles.seed = seed
    scene.render.filepath = out
    start = time.perf_counter()
    bpy.ops.render.render(write_still=False)
    seconds = time.perf_counter() - start
    bpy.data.images["Render Result"].save_render(out)
    return seconds


def main() -> None:
    with open(sys.argv[1]) as f:
        build(json.load(f))
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "quit":
            break
        samples, seed, out = int(parts[1]), int(parts[2]), parts[3]
        print(json.dumps({"seconds": render(samples, seed, out), "file": out}), flush=True)


if __name__ == "__main__":
    main()
