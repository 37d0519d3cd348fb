"""Uploaded bundles: a .usd/.usda/.usdc file, a .usdz package, or a zip of a stage with
its textures and volumes. Stored once by content hash (sha256); workers download them by
hash into a local cache and check the hash.

Extraction refuses what could write or read outside the bundle: absolute names, `..`,
drive letters, symlinks whose target leaves the bundle, and zip bombs (too many entries,
too large in total, an entry compressed more than the configured ratio; sizes are
enforced on the bytes actually written, not on what the zip headers claim).
"""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
import stat
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from tessera.farm.errors import BundleError

USD_SUFFIXES = (".usd", ".usda", ".usdc")
BUNDLE_SUFFIXES = USD_SUFFIXES + (".usdz", ".zip")
_CHUNK = 1024 * 1024


@dataclass(frozen=True)
class BundleLimits:
    max_bytes: int
    max_files: int
    max_ratio: float


@dataclass(frozen=True)
class BundleInfo:
    hash: str
    kind: str  # usd | usdz | zip
    filename: str
    archive: Path  # the file as uploaded (what workers download)
    tree: Path  # the folder the stage is opened from
    size: int


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(_CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def bundle_kind(filename: str) -> str:
    lower = filename.lower()
    if lower.endswith(USD_SUFFIXES):
        return "usd"
    if lower.endswith(".usdz"):
        return "usdz"
    if lower.endswith(".zip"):
        return "zip"
    raise BundleError(f"{filename!r} is not a bundle: upload one of {', '.join(BUNDLE_SUFFIXES)}")


def safe_filename(filename: str) -> str:
    name = PurePosixPath(filename.replace("\\", "/")).name
    if not name or name in (".", "..") or name.startswith("."):
        raise BundleError(f"bad upload file name {filename!r}")
    return name


def _member_path(name: str) -> PurePosixPath:
    if "\\" in name or "\x00" in name:
        raise BundleError(f"bundle entry {name!r} has a backslash or NUL in its name")
    path = PurePosixPath(name)
    if path.is_absolute() or (path.parts and ":" in path.parts[0]):
        raise BundleError(f"bundle entry {name!r} has an absolute path")
    if ".." in path.parts:
        raise BundleError(f"bundle entry {name!r} contains '..'")
    return path


def _is_link(info: zipfile.ZipInfo) -> bool:
    return stat.S_ISLNK(info.external_attr >> 16)


def _check_layout(infos: list[zipfile.ZipInfo]) -> None:
    """Every entry names a distinct path, and no file or link is also the folder of
    another entry (`d` a link and `d/x` a file: extracting `d/x` would write through the
    link, or the link could not be made)."""
    seen: set[PurePosixPath] = set()
    leaves: set[PurePosixPath] = set()  # files and links
    folders: set[PurePosixPath] = set()
    for info in infos:
        path = _member_path(info.filename)
        if path in seen:
            raise BundleError(f"bundle entry {info.filename!r} appears twice")
        seen.add(path)
        if info.is_dir():
            folders.add(path)
        else:
            leaves.add(path)
        folders.update(path.parents)
    clash = sorted(str(p) for p in leaves & folders)
    if clash:
        raise BundleError(f"bundle entry {clash[0]!r} is a file or link and also a folder of other entries")


def check_zip(archive: Path, limits: BundleLimits) -> list[zipfile.ZipInfo]:
    """Validate every entry's name, type and declared size; returns the entries."""
    try:
        zf = zipfile.ZipFile(archive)
    except zipfile.BadZipFile as exc:
        raise BundleError(f"{archive.name} is not a readable zip: {exc}") from None
    with zf:
        infos = zf.infolist()
        if len(infos) > limits.max_files:
            raise BundleError(f"bundle has {len(infos)} entries; the limit is {limits.max_files}")
        total = 0
        _check_layout(infos)
        for info in infos:
            total += info.file_size
            if info.file_size > 1024 * 1024 and info.file_size > limits.max_ratio * max(info.compress_size, 1):
                ratio = info.file_size // max(info.compress_size, 1)
                raise BundleError(f"bundle entry {info.filename!r} expands {ratio}x: refused as a zip bomb")
        if total > limits.max_bytes:
            raise BundleError(f"bundle expands to {total} bytes; the limit is {limits.max_bytes}")
        return infos


def safe_extract(archive: Path, dest: Path, limits: BundleLimits) -> None:
    """Extract a zip into dest (which must not exist yet), refusing anything unsafe."""
    infos = check_zip(archive, limits)
    tmp = dest.with_name(dest.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    root = tmp.resolve()
    written = 0
    try:
        with zipfile.ZipFile(archive) as zf:
            links: list[tuple[Path, str]] = []
            for info in infos:
                rel = _member_path(info.filename)
                target = root.joinpath(*rel.parts)
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                if _is_link(info):
                    links.append((target, zf.read(info).decode("utf-8", "replace")))
                    continue
                with zf.open(info) as src, open(target, "wb") as out:
                    while chunk := src.read(_CHUNK):
                        written += len(chunk)
                        if written > limits.max_bytes:
                            raise BundleError(f"bundle expands past {limits.max_bytes} bytes: refused as a zip bomb")
                        out.write(chunk)
            for link, destination in links:
                name = link.relative_to(root)
                if PurePosixPath(destination).is_absolute() or "\x00" in destination:
                    raise BundleError(f"bundle link {name} -> {destination!r} points outside the bundle")
                if not _resolves_inside(link.parent / destination, root):
                    raise BundleError(f"bundle link {name} -> {destination!r} points outside the bundle "
                                      "(or into a loop of links)")
                os.symlink(destination, link)
        # A link added later could make an earlier entry's parent escape; check every path.
        for path in root.rglob("*"):
            if not _resolves_inside(path, root):
                raise BundleError(f"bundle path {path.relative_to(root)} resolves outside the bundle "
                                  "(or into a loop of links)")
        os.replace(tmp, dest)
    except OSError as exc:
        # Whatever the layout checks missed: the entry's name, never the server's folder.
        shutil.rmtree(tmp, ignore_errors=True)
        where = Path(exc.filename).name if getattr(exc, "filename", None) else "an entry"
        raise BundleError(f"bundle cannot be extracted: {exc.strerror or 'error'} at {where!r}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _resolves_inside(path: Path, root: Path) -> bool:
    """Whether `path`, links followed, stays inside `root`; False for a loop of links."""
    try:
        return path.resolve().is_relative_to(root)
    except (RuntimeError, OSError):  # "Symlink loop" (RuntimeError before Python 3.13)
        return False


def find_stage(tree: Path, requested: str | None) -> str:
    """The stage's path inside an extracted bundle: the one asked for, else the only USD
    file at the top level."""
    root = tree.resolve()
    if requested:
        rel = _member_path(requested)
        path = root.joinpath(*rel.parts)
        if not path.resolve().is_relative_to(root):
            raise BundleError(f"stage {requested!r} resolves outside the bundle")
        if not path.is_file():
            raise BundleError(f"stage {requested!r} is not in the bundle")
        return rel.as_posix()
    candidates = sorted(p.name for p in root.iterdir() if p.is_file() and p.suffix.lower() in USD_SUFFIXES + (".usdz",))
    if len(candidates) != 1:
        raise BundleError(
            "name the stage inside the bundle (the job's `stage` field): "
            + (f"found {', '.join(candidates)}" if candidates else "no USD file at the bundle's top level")
        )
    return candidates[0]


def install_bundle(upload: Path, filename: str, bundles_dir: Path, limits: BundleLimits) -> BundleInfo:
    """Move an uploaded file into the content-addressed bundle store (idempotent)."""
    filename = safe_filename(filename)
    kind = bundle_kind(filename)
    digest = sha256_file(upload)
    home = bundles_dir / digest
    archive = home / filename
    tree = home / "tree"
    size = upload.stat().st_size
    if tree.is_dir() and archive.is_file():
        upload.unlink(missing_ok=True)
        return BundleInfo(digest, kind, filename, archive, tree, size)
    existed = home.exists()
    home.mkdir(parents=True, exist_ok=True)
    try:
        if kind == "zip":
            safe_extract(upload, tree, limits)
        else:
            if kind == "usdz":
                check_zip(upload, limits)  # USD reads it in place; its entries must still be sane
            staged = home / "tree.partial"
            shutil.rmtree(staged, ignore_errors=True)
            staged.mkdir()
            shutil.copyfile(upload, staged / filename)
            os.replace(staged, tree)
    except BaseException:
        if not existed:
            shutil.rmtree(home, ignore_errors=True)  # a refused bundle leaves nothing behind
        raise
    _move_into(upload, archive)
    return BundleInfo(digest, kind, filename, archive, tree, size)


def _move_into(source: Path, target: Path) -> None:
    """Rename `source` to `target`; across file systems (uploads spooled on the server's
    own disk, the bundle store on shared storage) a copy beside the target, then a rename,
    so no reader sees half a file."""
    try:
        os.replace(source, target)
    except OSError as exc:
        if exc.errno != errno.EXDEV:
            raise
        partial = target.with_name(f".{target.name}.{os.getpid()}.partial")
        shutil.copyfile(source, partial)
        os.replace(partial, target)
        source.unlink(missing_ok=True)


def materialize(archive: Path, filename: str, dest: Path, limits: BundleLimits) -> Path:
    """On a worker: turn a downloaded bundle into the folder the stage is opened from."""
    if dest.is_dir():
        return dest
    if bundle_kind(filename) == "zip":
        safe_extract(archive, dest, limits)
    else:
        staged = dest.with_name(dest.name + ".partial")
        shutil.rmtree(staged, ignore_errors=True)
        staged.mkdir(parents=True)
        shutil.copyfile(archive, staged / safe_filename(filename))
        os.replace(staged, dest)
    return dest
