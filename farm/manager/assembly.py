"""Assembling a frame from its parts: tiles (pasted by data window) or sample passes
(merged by weight), into one EXR with every channel, subimage and metadata of the parts.

Pixels travel as float32 for half and float channels, which represents both exactly, so
a frame assembled from tiles is bit-identical to the same frame rendered whole (the
renderer's tiles are deterministic, DESIGN.md principle 1). OIIO converts integer
channels through float when a file mixes integer and float channels, which is exact only
below 2**24; a uint channel above that in a mixed file is refused rather than corrupted.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from tessera.farm.errors import AssemblyError

# AOVs whose value comes from one sample (the closest hit) rather than a filtered
# average: merging passes keeps the first pass's value instead of averaging them.
CLOSEST_AOVS = frozenset({"z", "depth", "n", "normal", "p", "position", "primid", "instanceid", "id"})
# AOVs that count samples add up across passes.
SUM_AOVS = frozenset({"samplecount"})

_EXACT_UINT_IN_FLOAT = 2**24
# Per-render metadata that adds up over the parts of a frame (the renderer's names).
SUM_METADATA = ("tessera:renderTime", "tessera:nanCount", "tessera:sampleTotal")


def _sum_metadata(spec: oiio.ImageSpec, parts: list[oiio.ImageSpec], extra: tuple[str, ...] = ()) -> None:
    for name in SUM_METADATA + extra:
        values = [p.getattribute(name) for p in parts]
        if values and all(isinstance(v, (int, float)) for v in values):
            total = sum(values)
            spec.attribute(name, float(total) if isinstance(values[0], float) else int(total))


@dataclass
class Part:
    spec: oiio.ImageSpec
    pixels: np.ndarray  # (height, width, channels)


def _formats(spec: oiio.ImageSpec) -> list[str]:
    if spec.channelformats:
        return [str(t) for t in spec.channelformats]
    return [str(spec.format)] * spec.nchannels


def _read_format(spec: oiio.ImageSpec) -> str:
    # float32 holds every half and float value exactly, at half the memory of double.
    formats = set(_formats(spec))
    if "double" in formats:
        return "double"
    if formats <= {"half", "float"}:
        return "float"
    if len(formats) == 1:
        return formats.pop()  # uniform integer file: exact in its own type
    return "float"  # mixed integer + float: exact below 2**24, checked on read


def read_parts(path: Path) -> list[Part]:
    """Every subimage of an image file, with its pixels in an exact working type."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise AssemblyError(f"cannot read {path}: {oiio.geterror()}")
    parts: list[Part] = []
    try:
        subimage = 0
        while inp.seek_subimage(subimage, 0):
            spec = inp.spec()
            fmt = _read_format(spec)
            pixels = inp.read_image(subimage, 0, 0, spec.nchannels, fmt)
            if pixels is None:
                raise AssemblyError(f"cannot read pixels of {path}: {inp.geterror()}")
            if fmt in ("float", "double"):
                for c, channel_format in enumerate(_formats(spec)):
                    if channel_format.startswith(("uint", "int")):
                        exact = inp.read_image(subimage, 0, c, c + 1, channel_format)
                        if exact is not None and np.max(exact) >= _EXACT_UINT_IN_FLOAT:
                            raise AssemblyError(
                                f"{path}: integer channel {spec.channelnames[c]!r} has values >= 2**24 in a "
                                "file that mixes integer and float channels; it cannot be assembled exactly")
            parts.append(Part(spec=oiio.ImageSpec(spec),
                              pixels=np.asarray(pixels).reshape(spec.height, spec.width, spec.nchannels)))
            subimage += 1
    finally:
        inp.close()
    return parts


def _output_spec(template: oiio.ImageSpec) -> oiio.ImageSpec:
    spec = oiio.ImageSpec(template)
    spec.x, spec.y = template.full_x, template.full_y
    spec.width, spec.height = template.full_width, template.full_height
    spec.tile_width = spec.tile_height = 0
    spec.erase_attribute("oiio:subimages")
    return spec


def _write(path: Path, specs: list[oiio.ImageSpec], images: list[np.ndarray]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.exr")
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise AssemblyError(f"cannot write {path}: {oiio.geterror()}")
    try:
        # Multi-part files: open with every subimage's spec, then append each in turn.
        ok = out.open(str(tmp), specs) if len(specs) > 1 else out.open(str(tmp), specs[0])
        for i, image in enumerate(images):
            if i > 0:
                ok = out.open(str(tmp), specs[i], "AppendSubimage")
            if not ok or not out.write_image(image):
                raise AssemblyError(f"cannot write {path}: {out.geterror()}")
    finally:
        out.close()
    os.replace(tmp, path)  # readers never see a half-written frame


def assemble_tiles(tile_paths: list[Path], out_path: Path) -> None:
    """Paste tiles (each with the full display window and its own data window) into one
    full-frame image. Tiles are read one at a time: the peak memory is the frame plus one
    tile, whatever the tile count."""
    if not tile_paths:
        raise AssemblyError("no tiles to assemble")
    first = read_parts(tile_paths[0])
    templates = [p.spec for p in first]
    specs = [_output_spec(t) for t in templates]
    images = [np.zeros((sp.height, sp.width, sp.nchannels), dtype=part.pixels.dtype)
              for sp, part in zip(specs, first, strict=True)]
    covered = [np.zeros((sp.height, sp.width), dtype=np.int32) for sp in specs]
    tile_specs: list[list[oiio.ImageSpec]] = [[] for _ in specs]
    for index, path in enumerate(tile_paths):
        parts = first if index == 0 else read_parts(path)
        if len(parts) != len(templates):
            raise AssemblyError(f"{path} has {len(parts)} subimages, {tile_paths[0]} has {len(templates)}")
        for s, (part, template, spec) in enumerate(zip(parts, templates, specs, strict=True)):
            ps = part.spec
            display = (ps.full_x, ps.full_y, ps.full_width, ps.full_height)
            if display != (template.full_x, template.full_y, template.full_width, template.full_height):
                raise AssemblyError(f"{path}: display window differs from {tile_paths[0]}")
            if tuple(ps.channelnames) != tuple(template.channelnames):
                raise AssemblyError(f"{path}: channels {ps.channelnames} differ from {template.channelnames}")
            x0, y0 = ps.x - spec.x, ps.y - spec.y
            if x0 < 0 or y0 < 0 or x0 + ps.width > spec.width or y0 + ps.height > spec.height:
                raise AssemblyError(f"{path}: data window lies outside the display window")
            images[s][y0 : y0 + ps.height, x0 : x0 + ps.width] = part.pixels
            covered[s][y0 : y0 + ps.height, x0 : x0 + ps.width] += 1
            tile_specs[s].append(ps)
        del parts
    for s, spec in enumerate(specs):
        if covered[s].min() != 1 or covered[s].max() != 1:
            missing = int((covered[s] == 0).sum())
            raise AssemblyError(f"tiles do not cover the frame exactly once ({missing} pixels missing, "
                                f"{int((covered[s] > 1).sum())} covered twice)")
        spec.attribute("tessera:assembledTiles", len(tile_paths))
        _sum_metadata(spec, tile_specs[s])
    _write(out_path, specs, images)


def merge_passes(pass_paths: list[Path], weights: list[float], out_path: Path) -> None:
    """Merge full-frame sample passes: filtered AOVs by weight (weights are each pass's
    share of the samples, so the result is the estimate of all samples together),
    closest-sample AOVs from the first pass, sample counts summed."""
    if len(pass_paths) != len(weights) or not pass_paths:
        raise AssemblyError("need one weight per pass")
    total = float(sum(weights))
    passes = [read_parts(p) for p in pass_paths]
    specs, images = [], []
    for s, base in enumerate(passes[0]):
        spec = oiio.ImageSpec(base.spec)
        spec.erase_attribute("oiio:subimages")
        names = list(base.spec.channelnames)
        merged = np.zeros(base.pixels.shape, dtype=np.float64)
        for path, parts, weight in zip(pass_paths, passes, weights, strict=True):
            part = parts[s]
            if tuple(part.spec.channelnames) != tuple(names) or part.pixels.shape != base.pixels.shape:
                raise AssemblyError(f"{path}: channels or size differ from {pass_paths[0]}")
            merged += part.pixels * (weight / total)
        for c, name in enumerate(names):
            layer = name.split(".")[0].lower()
            if layer in CLOSEST_AOVS or name.lower() in CLOSEST_AOVS:
                merged[..., c] = base.pixels[..., c]
            elif layer in SUM_AOVS:
                merged[..., c] = sum(parts[s].pixels[..., c] for parts in passes)
        spec.attribute("tessera:mergedPasses", len(pass_paths))
        _sum_metadata(spec, [parts[s].spec for parts in passes], ("tessera:samples",))
        specs.append(spec)
        # Floating channels are written from the float64 sum (one rounding, to the file's
        # half or float); a uniform integer file keeps its integer type.
        images.append(merged.astype(base.pixels.dtype) if base.pixels.dtype.kind in "ui" else merged)
    _write(out_path, specs, images)


def write_preview(exr_path: Path, png_path: Path, max_size: int = 1024) -> None:
    """The dashboard's preview of a frame: the renderer's own preview of the EXR (the
    file's color space through the OCIO view, renderer/output.py), as `tessera render
    --preview` writes it."""
    # Imported here: the renderer's color module loads USD, which the service needs
    # for nothing else.
    from tessera.renderer.errors import OutputError
    from tessera.renderer.output import write_preview_of_exr

    try:
        write_preview_of_exr(exr_path, png_path, max_size=max_size)
    except OutputError as exc:
        raise AssemblyError(f"cannot make the preview of {exr_path.name}: {exc.message}") from None


def main(argv: list[str] | None = None) -> int:
    """`python -m farm.manager.assembly tiles|passes --parts DIR --frame F --out PATH`: the Assemble
    step of exported OpenJD templates (parts named f<F>_p<N>.exr by the Render step)."""
    import argparse
    import sys

    from tessera.renderer.frames import expand_frame_tokens

    parser = argparse.ArgumentParser(prog="python -m farm.manager.assembly")
    parser.add_argument("mode", choices=["tiles", "passes"])
    parser.add_argument("--parts", type=Path, required=True)
    parser.add_argument("--frame", type=int, required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--weights", help="comma list of pass sample counts (passes)")
    args = parser.parse_args(argv)
    paths = sorted(args.parts.glob(f"f{args.frame}_p*.exr"), key=lambda p: int(p.stem.rsplit("_p", 1)[1]))
    out = Path(expand_frame_tokens(args.out, args.frame))
    try:
        if args.mode == "tiles":
            assemble_tiles(paths, out)
        else:
            weights = [float(w) for w in (args.weights or "").split(",") if w]
            merge_passes(paths, weights, out)
    except AssemblyError as exc:
        print(f"assembly: {exc.message}", file=sys.stderr)
        return 1
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
