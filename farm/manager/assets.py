"""Checking that a stage reads files only inside its bundle or the shared roots.

Every layer (sublayers, references, payloads, in every variant) and every asset path
(textures, VDBs) is collected with `UsdUtils.ComputeAllDependencies`, resolved, and must
lie under an allowed root (a `.mtlx` adds its xi:includes and the textures it names);
an unresolved path that is absolute or climbs out with `..` is refused too (a missing
texture inside the bundle is the renderer's warning to give, not a security matter).
The check opens untrusted USD, so every stage is parsed in a process of its own: a
parser crash costs a 4xx, not the service, and a hostile layer
cannot touch another submission's check. Those processes are forked, one per check, from
a fork server (`python -m farm.manager.assets --fork-server`) that has imported USD and loaded
its plugins (on a built-in layer) but never opens a submitted stage itself: a check
costs a fork and the stage's own parse (about 5 ms for a small stage) rather than
starting Python and loading USD (measured: 0.23 s of CPU per submission, taken from the
renders when the service shares its machine with workers).
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path, PurePosixPath

from tessera.farm.errors import AssetOutsideRootsError, BundleError


def _outer_file(path: str) -> str:
    """`/b/x.usdz[tex/a.png]` -> `/b/x.usdz` (a file inside a package is as safe as it)."""
    return path.split("[", 1)[0] if "[" in path else path


def dependency_report(stage: str) -> dict[str, list[str]]:
    from pxr import Sdf, UsdUtils

    if Sdf.Layer.FindOrOpen(stage) is None:
        return {"error": [f"{stage} is not a readable USD layer"]}
    layers, assets, unresolved = UsdUtils.ComputeAllDependencies(stage)
    # What each layer read names by sublayer, reference or payload, anchored: a layer the
    # check could not open (a confined check cannot open one outside the roots) is in
    # neither list above, but is named here.
    named: set[str] = set()
    for layer in layers:
        for dep in layer.GetCompositionAssetDependencies():
            if dep and not dep.startswith("`"):  # an expression has no path to check
                named.add(_outer_file(Sdf.ComputeAssetPathRelativeToLayer(layer, dep)))
    # A .mtlx (which usd-core cannot open) makes the render read its xi:includes and
    # the textures it names: renderer/delegate/mtlx/dependencies.py.
    mtlx_files: set[str] = set()
    for path in sorted(named):
        if path.lower().endswith(".mtlx") and os.path.isfile(path):
            from tessera.renderer.delegate.mtlx.dependencies import mtlx_dependencies

            mtlx_files.update(mtlx_dependencies(path)[0])
    return {
        "layers": sorted({_outer_file(layer.realPath) for layer in layers if layer.realPath}),
        "assets": sorted({_outer_file(str(a)) for a in assets if str(a)} | named | mtlx_files),
        "unresolved": sorted({str(u) for u in unresolved if str(u)}),
    }


def violations(report: dict[str, list[str]], stage: Path, roots: list[Path]) -> list[str]:
    resolved_roots = [r.resolve() for r in roots]

    def inside(p: str) -> bool:
        real = Path(os.path.realpath(p))
        return any(real.is_relative_to(r) for r in resolved_roots)

    bad = [p for p in report.get("layers", []) + report.get("assets", []) if not inside(p)]
    for path in report.get("unresolved", []):
        pure = PurePosixPath(path)
        if pure.is_absolute():
            if not inside(path):
                bad.append(path)
        elif ".." in pure.parts and not inside(str(stage.parent / path)):
            bad.append(path)
    return sorted(set(bad))


class _ForkServer:
    """The service's side of the fork server: one conversation at a time, restarted
    whenever it is gone (or killed after a check overran its time)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._proc: subprocess.Popen[bytes] | None = None
        self._pending = b""

    def _ensure(self) -> subprocess.Popen[bytes]:
        if self._proc is None or self._proc.poll() is not None:
            self._proc = subprocess.Popen([sys.executable, "-m", "tessera.farm.manager.assets", "--fork-server"],
                                          stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                          stderr=subprocess.DEVNULL)
            self._pending = b""
        return self._proc

    def _read_line(self, proc: subprocess.Popen[bytes], deadline: float) -> dict | None:
        assert proc.stdout is not None
        fd = proc.stdout.fileno()
        while b"\n" not in self._pending:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([fd], [], [], remaining)[0]:
                return None
            chunk = os.read(fd, 65536)
            if not chunk:
                raise EOFError("the dependency checker's fork server exited")
            self._pending += chunk
        line, self._pending = self._pending.split(b"\n", 1)
        return json.loads(line)

    def _kill(self, child_pid: int | None) -> None:
        if child_pid:
            try:
                os.kill(child_pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if self._proc is not None:
            self._proc.kill()
            self._proc.communicate()
            self._proc = None

    def _send(self, request: str) -> subprocess.Popen[bytes]:
        """Ask the server to check `stage`; a server that died since its last answer is
        replaced once."""
        for attempt in range(2):
            proc = self._ensure()
            assert proc.stdin is not None
            try:
                proc.stdin.write(request.encode() + b"\n")
                proc.stdin.flush()
                return proc
            except BrokenPipeError:
                if attempt:
                    raise
                self._kill(None)
        raise AssertionError("unreachable")

    def prestart(self) -> None:
        with self._lock:
            self._ensure()

    def check(self, stage: str, timeout: float, roots: list[str] | None = None) -> dict | None:
        """The child's verdict ({"returncode", "report", "stderr"}), or None on timeout
        (the child and the server are killed then)."""
        with self._lock:
            deadline = time.monotonic() + timeout
            proc = self._send(json.dumps({"stage": stage, "roots": roots}) if roots is not None else stage)
            started = None
            try:
                started = self._read_line(proc, deadline)
                verdict = self._read_line(proc, deadline) if started else None
            except EOFError as exc:  # the server itself died: this check fails, the next restarts it
                self._kill(started.get("pid") if started else None)
                return {"returncode": -1, "report": "", "stderr": str(exc)}
            if verdict is None:
                self._kill(started.get("pid") if started else None)
            return verdict

    def stop(self) -> None:
        with self._lock:
            self._kill(None)


_fork_server = _ForkServer()


def prestart_checker() -> None:
    """Start the fork server now, so the first submission's check does not wait for it."""
    _fork_server.prestart()


def stop_checker() -> None:
    _fork_server.stop()


def check_stage(stage: Path, roots: list[Path], timeout: float = 120.0) -> dict[str, list[str]]:
    """Raise AssetOutsideRootsError (or BundleError for unreadable USD) unless every file
    the stage depends on lies under one of `roots`."""
    stage = stage.resolve()
    if not any(stage.is_relative_to(r.resolve()) for r in roots):
        raise AssetOutsideRootsError(f"stage {stage} is outside the allowed roots",
                                     detail={"outside": [str(stage)]})
    verdict = _fork_server.check(str(stage), timeout, [str(r) for r in roots])
    if verdict is None:
        raise BundleError(f"reading the dependencies of {stage.name} took longer than {timeout:g} s")
    if verdict["returncode"] != 0 or not verdict["report"].strip():
        tail = verdict["stderr"].strip().splitlines()[-3:]
        code = verdict["returncode"]
        raise BundleError(f"{stage.name} could not be read as USD: {' '.join(tail) or f'exit {code}'}")
    report = json.loads(verdict["report"].strip().splitlines()[-1])
    if "error" in report:
        raise BundleError("; ".join(report["error"]))
    bad = violations(report, stage, roots)
    if bad:
        shown = ", ".join(bad[:5]) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
        raise AssetOutsideRootsError(
            f"stage {stage.name} references files outside its bundle and the shared roots: {shown}",
            detail={"outside": bad},
        )
    return report


_WARM_UP_LAYER = """#usda 1.0
def Xform "World"
{
    def Sphere "Ball"
    {
    }
}
"""


def _warm_up_usd() -> None:
    """Load USD's plugins (file formats, schemas, the resolver) in the fork server, so that
    each forked check does not load them again: 22-25 ms -> 4-6 ms a check on a small
    stage. It opens only this built-in layer, never a submitted one."""
    import tempfile

    from pxr import Sdf, Usd, UsdUtils

    try:
        with tempfile.TemporaryDirectory(prefix="tessera-checker-") as folder:
            layer = Sdf.Layer.CreateNew(os.path.join(folder, "warm_up.usda"))
            layer.ImportFromString(_WARM_UP_LAYER)
            layer.Save()
            Usd.Stage.Open(layer)
            UsdUtils.ComputeAllDependencies(layer.realPath)
    except Exception as exc:  # any failure: only slower checks follow
        print(f"checker warm-up failed (each check loads USD's plugins): {exc!r}", file=sys.stderr)


def _serve_forks() -> None:
    """The fork server: USD imported once; each stage path read on stdin is checked by a
    forked child (its report on a pipe, its stderr in a file) while this process only
    waits, then answers two lines: {"pid"} when the child starts, then its verdict."""
    import tempfile

    import pxr.Sdf
    import pxr.UsdUtils  # noqa: F401

    # Imported here, before any check confines itself (a confined check cannot read the
    # checkout): what reads a .mtlx's includes and textures.
    import tessera.renderer.delegate.mtlx.dependencies
    import tessera.renderer.delegate.mtlx.values  # noqa: F401
    _warm_up_usd()
    from tessera.farm.worker.confine import interpreter_folders

    system = interpreter_folders()  # once: every forked check confines itself to these and its roots

    def answer(message: dict) -> None:
        sys.stdout.write(json.dumps(message) + "\n")
        sys.stdout.flush()

    for line in sys.stdin:
        path = line.strip()
        if not path:
            continue
        roots: list[str] | None = None
        if path.startswith("{"):  # {"stage", "roots"}; a bare line is a stage path
            request = json.loads(path)
            path, roots = str(request["stage"]), request.get("roots")
        read_end, write_end = os.pipe()
        with tempfile.TemporaryFile() as errors:
            pid = os.fork()
            if pid == 0:  # the child: check, report, and leave without cleaning up
                os.close(read_end)
                # Off the server's pipes, so that the service sees the server's end
                # (EOF) even while a child still runs.
                devnull = os.open(os.devnull, os.O_RDWR)
                os.dup2(devnull, 0)
                os.dup2(devnull, 1)
                os.dup2(errors.fileno(), 2)
                try:
                    if roots is not None:
                        # Where the kernel allows, the check itself cannot open a file
                        # outside the roots: one outside is unresolved whether it exists
                        # or not, and none is parsed (no oracle, none of its text in an
                        # error). farm/worker/confine.py; docs/security.md.
                        from tessera.farm.worker.confine import confine

                        confine(read=roots, write=[], system=system)
                    report = json.dumps(dependency_report(path))
                except Exception as exc:  # any failure: the verdict carries it
                    report = json.dumps({"error": [f"{type(exc).__name__}: {exc}"]})
                os.write(write_end, report.encode())
                os._exit(0)
            os.close(write_end)
            answer({"pid": pid})
            chunks = []
            while chunk := os.read(read_end, 65536):
                chunks.append(chunk)
            os.close(read_end)
            _, status = os.waitpid(pid, 0)
            errors.seek(0)
            answer({"returncode": os.waitstatus_to_exitcode(status),
                    "report": b"".join(chunks).decode(errors="replace"),
                    "stderr": errors.read()[-4000:].decode(errors="replace")})


if __name__ == "__main__":
    if sys.argv[1:] == ["--fork-server"]:
        _serve_forks()
    elif len(sys.argv) > 1:  # by hand: python -m farm.manager.assets stage.usda
        print(json.dumps(dependency_report(sys.argv[1])))
    else:
        sys.exit("usage: python -m farm.manager.assets (--fork-server | STAGE)")
