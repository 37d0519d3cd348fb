"""`tessera render`: render a USD stage to EXRs, with husk's command-line conventions.

The options only build a RenderOverrides and a frame list; renderer.session does the
work and renderer.errors decides the exit code (docs/cli.md lists them).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
import traceback
from dataclasses import dataclass

from tessera.renderer.errors import ExitCode, TesseraError, UsageError, exit_code_for

PROG = "tessera render"
_STARTED = [0.0]  # perf_counter() at main(): -v reports the time to the first pixel from it


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # usage errors: exit 2 without a traceback
        self.print_usage(sys.stderr)
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Render a USD stage to OpenEXR (husk-style options).")
    p.add_argument("stage", help="the USD stage (.usd, .usda, .usdc, .usdz)")
    frames = p.add_argument_group("frames")
    frames.add_argument("-f", "--frame", type=float, metavar="F",
                        help="first frame (default: the stage's startTimeCode, else 1)")
    frames.add_argument("-n", "--frame-count", type=int, default=1, metavar="N",
                        help="number of frames (default 1)")
    frames.add_argument("-i", "--frame-inc", type=float, default=1.0, metavar="INC",
                        help="frame increment (default 1)")
    frames.add_argument("--frame-range", metavar="RANGE",
                        help="frames as comma-separated START, START-END or START-ENDxSTEP items, end "
                             "inclusive (e.g. 1-100x2 or 1,5,9); replaces -f/-n/-i")
    out = p.add_argument_group("output")
    out.add_argument("-o", "--output", metavar="PATH[,PATH...]",
                     help="output EXR path(s) overriding the products' productName, in order; "
                          "frame tokens $F, $F4, ${F4}, <F4>, %%04d, $FF")
    out.add_argument("--preview", metavar="PNG",
                     help="also write a display-referred 8-bit preview (frame tokens allowed)")
    out.add_argument("--display", metavar="NAME",
                     help="OCIO display of the preview (default: the config's default display)")
    out.add_argument("--view", metavar="NAME",
                     help="OCIO view of the preview (default: the display's default view, e.g. "
                          "'Un-tone-mapped' for no tone mapping)")
    out.add_argument("--compression", metavar="NAME",
                     help="EXR compression (zip, piz, dwaa, none, ...), overriding the settings")
    settings = p.add_argument_group("render settings (override the stage's)")
    settings.add_argument("-s", "--settings", metavar="PRIM",
                          help="RenderSettings prim path (default: the stage's)")
    settings.add_argument("-c", "--camera", metavar="PRIM", help="camera prim path")
    settings.add_argument("-r", "--resolution", type=int, nargs=2, metavar=("W", "H"),
                          help="image size in pixels")
    settings.add_argument("--samples", type=int, metavar="N", help="samples per pixel")
    settings.add_argument("--max-depth", type=int, metavar="N", help="maximum path depth")
    settings.add_argument("--seed", type=int, metavar="N", help="sampler seed")
    settings.add_argument("-j", "--threads", type=int, metavar="N",
                          help="render threads (default: all cores)")
    settings.add_argument("--default-lights", action="store_true",
                          help="light a stage that has no light with the default rig: a white "
                               "dome and a key light (docs/lights.md); off by default")
    tiles = p.add_argument_group("tiles (for farms: render one tile of the data window)")
    tiles.add_argument("--tile-count", type=int, nargs=2, metavar=("X", "Y"),
                       help="split the data window into X x Y tiles")
    tiles.add_argument("--tile-index", type=int, metavar="N",
                       help="the tile to render, row-major from the top-left (0-based)")
    report = p.add_argument_group("reporting")
    report.add_argument("--dry-run", action="store_true",
                        help="check the stage and print what would be rendered (frames, files, "
                             "products, channels, camera, resolution), then exit")
    report.add_argument("--alf-progress", action="store_true",
                        help="print 'ALF_PROGRESS nn%%' lines on stdout for farm wrappers")
    report.add_argument("-v", "--verbose", action="count", default=0,
                        help="more output: per-frame statistics (-v), tracebacks (-vv)")
    report.add_argument("-q", "--quiet", action="store_true",
                        help="only errors (no warnings, no 'wrote' lines)")
    return p


@dataclass
class _Progress:
    """Terminal progress bar and/or ALF lines; also the place a signal cancels."""

    bar: bool
    alf: bool
    label: str = ""
    frame_index: int = 0  # ALF progress covers the whole frame list, as farm wrappers expect
    frame_count: int = 1
    cancelled: bool = False
    _last_alf: int = -1
    _last_bar: int = -1

    def __call__(self, fraction: float) -> bool:
        percent = int(fraction * 100)
        overall = int(100 * (self.frame_index + fraction) / max(self.frame_count, 1))
        if self.alf and overall != self._last_alf:
            self._last_alf = overall
            sys.stdout.write(f"ALF_PROGRESS {overall}%\n")
            sys.stdout.flush()
        if self.bar:
            step = int(fraction * 400)
            if step != self._last_bar:
                self._last_bar = step
                filled = int(fraction * 30)
                sys.stderr.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] {percent:3d}%")
                sys.stderr.flush()
        return not self.cancelled

    def end(self) -> None:
        if self.bar and self._last_bar >= 0:
            sys.stderr.write("\n")
            sys.stderr.flush()
        self._last_bar = -1


def _frames(args, stage_path: str) -> list[float]:
    from tessera.renderer.frames import frame_sequence, parse_frame_range

    if args.frame_range is not None:  # an empty range is an error, not the default frame
        if args.frame is not None or args.frame_count != 1 or args.frame_inc != 1.0:
            raise UsageError("--frame-range replaces -f/-n/-i; give one or the other")
        return parse_frame_range(args.frame_range)
    start = args.frame
    if start is None:
        from tessera.renderer.session import default_frame, open_stage

        start = default_frame(open_stage(stage_path))
    return frame_sequence(start, args.frame_count, args.frame_inc)


def _tile(args) -> tuple[int, int, int] | None:
    if args.tile_count is None and args.tile_index is None:
        return None
    if args.tile_count is None or args.tile_index is None:
        raise UsageError("--tile-count and --tile-index go together")
    return (args.tile_count[0], args.tile_count[1], args.tile_index)


def _print_plan(session, frames: list[float], tile) -> None:
    """--dry-run: what a render of these frames would write, on stdout."""
    from tessera.renderer.output import channel_names
    from tessera.renderer.settings import AOV_KIND

    spec = session.render_spec(frames[0])
    print(f"stage: {session.file}")
    print(f"settings: {spec.settings_path or '(none: defaults)'}")
    print(f"samples: {spec.samples}, max depth: {spec.max_depth}, seed: {spec.seed}, "
          f"filter: {spec.pixel_filter} {spec.pixel_filter_width:g}")
    print(f"rendering color space: {session.color.rendering_space}")
    for product in spec.products:
        view = product.view
        size = f"{view.resolution[0]}x{view.resolution[1]}" if view.resolution else "1280 wide"
        print(f"product {product.path or '(default)'}: {size}, camera "
              f"{view.camera_path or '(first or default)'}, compression {product.compression}")
        primary, alpha = False, False
        for var in product.vars:
            names = channel_names(var, var.aov == "color" and not primary, alpha)
            if var.aov == "color" and not primary:
                primary, alpha = True, len(names) == 4
            storage = "half" if var.data_type.half else "float"
            print(f"  {var.layer}: {var.aov} ({AOV_KIND[var.aov]}) -> {','.join(names)} {storage}")
    for frame in frames:
        paths = session.product_paths(frame, tile=tile)
        print(f"frame {frame:g}: " + " ".join(str(p) for p in paths))


def texture_statistics() -> str:
    """The texture cache's counters since the process started (`_core.texture_stats`)."""
    from tessera.renderer import _core

    t = _core.texture_stats()
    mb = 1024 * 1024
    return (f"textures: {t.get('files_opened', 0)} files opened, cache "
            f"{t.get('cache_memory_bytes', 0) / mb:.1f} MB in use of "
            f"{t.get('cache_memory_limit_mb', 0):g} MB ({t.get('peak_tiles', 0)} tiles at "
            f"most), {t.get('bytes_read', 0) / mb:.1f} MB read, "
            f"tile hit rate {100 * t.get('hit_rate', 1.0):.1f}% "
            f"({t.get('tile_misses', 0)} misses of {t.get('tile_lookups', 0)}), "
            f"{t.get('lookups', 0)} lookups, {t.get('resident_textures', 0)} files held whole in memory "
            f"({t.get('resident_bytes', 0) / mb:.1f} MB)")


def _say(kind: str, message: str) -> None:
    sys.stderr.write(f"tessera: {kind}: {message}\n")
    sys.stderr.flush()


def main(argv: list[str]) -> int:
    _STARTED[0] = time.perf_counter()
    verbose = 0
    try:
        args = build_parser().parse_args(argv)
    except UsageError as error:
        _say("error", str(error))
        return int(ExitCode.USAGE)
    except SystemExit as done:  # --help
        return int(done.code or 0)
    verbose = args.verbose
    progress = _Progress(bar=sys.stderr.isatty() and not args.quiet, alf=args.alf_progress)

    def on_signal(signum, frame):  # first signal: stop cleanly at the next progress call
        if progress.cancelled:
            raise KeyboardInterrupt
        progress.cancelled = True

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run(args, progress)
    except TesseraError as error:
        progress.end()
        _say("error", str(error))
        return int(exit_code_for(error))
    except KeyboardInterrupt:
        progress.end()
        _say("error", "interrupted")
        return int(ExitCode.INTERRUPTED)
    except Exception:  # a bug: say so, with what a report needs
        progress.end()
        _say("internal error", "this is a bug in Tessera; please report it with this output")
        if verbose >= 0:
            traceback.print_exc(file=sys.stderr)
        return int(ExitCode.INTERNAL)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _run(args, progress: _Progress) -> int:
    from tessera.renderer.session import RenderOverrides, RenderSession

    frames = _frames(args, args.stage)
    tile = _tile(args)
    outputs = [p.strip() for p in args.output.split(",")] if args.output else None
    if outputs is not None and any(not p for p in outputs):
        raise UsageError(f"empty path in -o {args.output!r}")
    overrides = RenderOverrides(
        settings_prim=args.settings, camera=args.camera,
        resolution=tuple(args.resolution) if args.resolution else None,
        samples=args.samples, seed=args.seed, threads=args.threads, output_paths=outputs,
        max_depth=args.max_depth, compression=args.compression, preview=args.preview,
        preview_display=args.display, preview_view=args.view,
        default_lights=args.default_lights)
    session = RenderSession(args.stage, overrides)
    seen: set[str] = set()
    partial = False
    if args.dry_run:
        try:
            _print_plan(session, frames, tile)
        finally:
            session.close()
        return int(ExitCode.OK)
    if len(frames) > 1 and not args.quiet:
        first, second = session.product_paths(frames[0]), session.product_paths(frames[1])
        for a, b in zip(first, second):
            if a == b:
                _say("warning", f"{a}: the output path has no frame token ($F4, <F4>, %04d): "
                                "every frame overwrites it")
    try:
        for n, frame in enumerate(frames, 1):
            progress.label = f"frame {frame:g} ({n}/{len(frames)})"
            progress.frame_index, progress.frame_count = n - 1, len(frames)
            if progress.cancelled:
                raise KeyboardInterrupt
            result = session.render_frame(frame, tile=tile, progress=progress)
            progress.end()
            for message in result.stats.warnings:
                if message not in seen and not args.quiet:
                    _say("warning", message)
                seen.add(message)
            for message in result.stats.errors:
                if message not in seen:
                    _say("error", message)
                seen.add(message)
            partial = partial or result.stats.partial
            if not args.quiet:
                for path in result.outputs:
                    sys.stderr.write(f"tessera: wrote {path}\n")
                if result.preview:
                    sys.stderr.write(f"tessera: wrote {result.preview}\n")
            if args.verbose:
                s = result.stats
                if n == 1:
                    first = (session.first_render_at or _STARTED[0]) - _STARTED[0]
                    sys.stderr.write(f"tessera: stage opened in {session.open_seconds:.2f} s, "
                                     f"first pixel {first:.2f} s after start\n")
                sys.stderr.write(
                    f"tessera: frame {frame:g}: {s.samples} spp, render {s.seconds:.2f} s, "
                    f"scene sync {s.sync_seconds:.2f} s (USD {s.delegate_seconds:.2f} s, BVH "
                    f"{s.commit_seconds:.2f} s; {'rebuilt' if s.rebuilt else 'updated'}: "
                    f"{s.instances_moved} moved, {s.meshes_refit} refit, {s.lights_updated} "
                    f"lights), write {s.write_seconds:.2f} s, {s.nan_count} NaN samples\n")
                sys.stderr.write(f"tessera: {texture_statistics()}\n")
    finally:
        session.close()
    return int(ExitCode.PARTIAL if partial else ExitCode.OK)
