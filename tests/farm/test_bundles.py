"""Bundle extraction and the asset-root check refuse everything that leaves the bundle."""

import os
import stat
import zipfile
from pathlib import Path

import pytest

from tessera.farm.errors import AssetOutsideRootsError, BundleError
from tessera.farm.job.bundles import BundleLimits, find_stage, install_bundle, safe_extract
from tessera.farm.manager.assets import check_stage

LIMITS = BundleLimits(max_bytes=10 * 1024 * 1024, max_files=100, max_ratio=50.0)
STAGE = '#usda 1.0\ndef Xform "W" {\n    asset tex = @textures/wood.png@\n}\n'


def make_zip(path: Path, entries: dict[str, bytes], links: dict[str, str] | None = None) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
        for name, target in (links or {}).items():
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, target)
    return path


def test_a_clean_bundle_extracts_and_its_stage_is_found(tmp_path: Path) -> None:
    archive = make_zip(tmp_path / "shot.zip", {"shot.usda": STAGE.encode(), "textures/wood.png": b"png"},
                       links={"textures/alias.png": "wood.png"})
    info = install_bundle(archive, "shot.zip", tmp_path / "bundles", LIMITS)
    assert (info.tree / "textures" / "wood.png").read_bytes() == b"png"
    assert os.readlink(info.tree / "textures" / "alias.png") == "wood.png"
    assert find_stage(info.tree, None) == "shot.usda"
    check_stage(info.tree / "shot.usda", [info.tree])


@pytest.mark.parametrize(("entries", "links", "message"), [
    ({"../evil.usda": b"x"}, None, "'..'"),
    ({"a/../../evil.usda": b"x"}, None, "'..'"),
    ({"/etc/evil.usda": b"x"}, None, "absolute"),
    ({"C:/evil.usda": b"x"}, None, "absolute"),
    ({"s.usda": b"x"}, {"link": "/etc/passwd"}, "outside"),
    ({"s.usda": b"x"}, {"d/link": "../../outside"}, "outside"),
])
def test_unsafe_entries_are_refused_and_nothing_is_left(tmp_path: Path, entries, links, message) -> None:  # type: ignore[no-untyped-def]
    archive = make_zip(tmp_path / "bad.zip", entries, links)
    dest = tmp_path / "out" / "tree"
    with pytest.raises(BundleError, match=message):
        safe_extract(archive, dest, LIMITS)
    assert not dest.exists() and not (tmp_path / "evil.usda").exists()
    assert not list((tmp_path / "out").glob("*")) if (tmp_path / "out").exists() else True


def test_zip_bombs_are_refused(tmp_path: Path) -> None:
    bomb = make_zip(tmp_path / "bomb.zip", {"s.usda": b"x", "zeros.bin": b"\0" * (8 * 1024 * 1024)})
    with pytest.raises(BundleError, match="zip bomb"):
        safe_extract(bomb, tmp_path / "tree", LIMITS)
    many = make_zip(tmp_path / "many.zip", {f"f{i}.txt": b"x" for i in range(101)})
    with pytest.raises(BundleError, match="entries"):
        safe_extract(many, tmp_path / "tree2", LIMITS)


def test_stage_referencing_outside_its_roots_is_refused(tmp_path: Path) -> None:
    bundle = tmp_path / "jobA"
    other = tmp_path / "jobB"
    bundle.mkdir()
    other.mkdir()
    (other / "secret.usda").write_text('#usda 1.0\ndef Xform "S" {}\n')
    (bundle / "ok.usda").write_text('#usda 1.0\ndef Xform "S" {}\n')
    cases = {
        "passwd": '#usda 1.0\n(\n    subLayers = [@/etc/passwd@]\n)\n',
        "other_job": '#usda 1.0\ndef Xform "W" ( references = @../jobB/secret.usda@ ) {}\n',
        "texture": '#usda 1.0\ndef Xform "W" {\n    asset t = @/etc/hostname@\n}\n',
        "missing_abs": '#usda 1.0\ndef Xform "W" {\n    asset t = @/nonexistent/tex.png@\n}\n',
    }
    for name, text in cases.items():
        stage = bundle / f"{name}.usda"
        stage.write_text(text)
        with pytest.raises(AssetOutsideRootsError, match="outside") as info:
            check_stage(stage, [bundle])
        assert info.value.detail["outside"], name
    fine = bundle / "fine.usda"
    fine.write_text('#usda 1.0\ndef Xform "W" ( references = @./ok.usda@ ) {\n    asset t = @missing.png@\n}\n')
    check_stage(fine, [bundle])  # a missing texture inside the bundle is the renderer's warning
    check_stage(bundle / "other_job.usda", [bundle, other])  # allowed once jobB is a shared root


def test_a_file_that_is_not_usd_is_a_bundle_error(tmp_path: Path) -> None:
    bad = tmp_path / "x.usda"
    bad.write_text("this is not usd")
    with pytest.raises(BundleError):
        check_stage(bad, [tmp_path])


def test_checks_are_served_by_one_fork_server_that_is_replaced_when_gone(tmp_path: Path) -> None:
    """Checks are forked from one server process (no Python and USD start-up per
    submission; each stage is parsed in a child of its own), and a server that died is
    replaced on the next check."""
    from tessera.farm.manager import assets

    stage = tmp_path / "s.usda"
    stage.write_text('#usda 1.0\ndef Xform "S" {}\n')
    server = assets._fork_server
    check_stage(stage, [tmp_path])
    first = server._proc.pid
    check_stage(stage, [tmp_path])
    assert server._proc.pid == first  # the same server answered both
    server._proc.kill()
    server._proc.wait()
    check_stage(stage, [tmp_path])  # a dead server is restarted transparently
    assert server._proc.pid != first
    with pytest.raises(BundleError, match="not a readable USD layer"):
        check_stage(tmp_path / "missing.usda", [tmp_path])
    check_stage(stage, [tmp_path])  # an error in one child leaves the server serving


def test_a_check_that_overruns_its_time_is_killed(tmp_path: Path) -> None:
    """A stage that never finishes reading (a FIFO nobody writes to) costs its own
    submission a clear error after the timeout, not the next submission's check."""
    from tessera.farm.manager import assets

    hang = tmp_path / "hang.usda"
    os.mkfifo(hang)
    with pytest.raises(BundleError, match="took longer than 0.5 s"):
        assets.check_stage(hang, [tmp_path], timeout=0.5)
    stage = tmp_path / "s.usda"
    stage.write_text('#usda 1.0\ndef Xform "S" {}\n')
    check_stage(stage, [tmp_path])  # the next check gets a fresh server


def test_a_fork_server_that_dies_mid_check_fails_only_that_check(tmp_path: Path) -> None:
    import threading

    from tessera.farm.manager import assets

    hang = tmp_path / "hang.usda"
    os.mkfifo(hang)
    assets.prestart_checker()
    server = assets._fork_server._proc
    killer = threading.Timer(0.3, server.kill)
    killer.start()
    try:
        with pytest.raises(BundleError, match="fork server exited"):
            assets.check_stage(hang, [tmp_path], timeout=30)
    finally:
        killer.cancel()
    stage = tmp_path / "s.usda"
    stage.write_text('#usda 1.0\ndef Xform "S" {}\n')
    check_stage(stage, [tmp_path])
