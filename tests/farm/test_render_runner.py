"""The long-lived render subprocess: warm reuse, crashes, cancel with a grace period.

These use the protocol-compatible stand-in (tests/farm/fake_render_child.py) because
they are about process handling; tests/service/test_end_to_end.py renders for real.
"""

import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest
from farmtest import write_fake_stage

from tessera.farm.errors import RenderCancelledError, RenderCrashError, RenderError, SceneRenderError
from tessera.farm.worker.render_runner import RenderRunner

FAKE = [sys.executable, str(Path(__file__).with_name("fake_render_child.py"))]
SCENES = Path(__file__).with_name("scenes")


def runner(grace: float = 2.0, **kw: Any) -> tuple[RenderRunner, list[str]]:
    lines: list[str] = []
    return RenderRunner(lines.append, command=FAKE, grace_seconds=grace, **kw), lines


def pids(folder: Path) -> set[int]:
    return {int(p.stem) for p in folder.glob("*.pid")}


def test_the_scene_stays_warm_across_tasks_of_a_job(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", pid_dir=str(tmp_path / "pids"))
    r, lines = runner()
    try:
        assert r.open("job-a", str(stage), {}, str(tmp_path / "w")) is False
        first = r.render(1, None)
        assert r.open("job-a", str(stage), {}, str(tmp_path / "w")) is True
        second = r.render(2, [2, 2, 1])
        assert len(pids(tmp_path / "pids")) == 1  # one process served both
        assert Path(first.outputs[0]).exists() and Path(second.outputs[0]).exists()
        assert r.open("job-b", str(stage), {}, str(tmp_path / "w")) is False  # another job: new process
        assert any("opened" in line for line in lines)
    finally:
        r.close()


def test_a_crash_is_raised_and_the_next_task_gets_a_fresh_process(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", crash_frames=[2], fail_frames=[3])
    r, _ = runner()
    try:
        r.open("j", str(stage), {}, str(tmp_path / "w"))
        with pytest.raises(RenderCrashError, match="SIGSEGV"):
            r.render(2, None)
        assert r.warm_key is None
        r.open("j", str(stage), {}, str(tmp_path / "w"))
        with pytest.raises(RenderError, match="prim </bad>"):
            r.render(3, None)
        assert r.render(4, None).outputs  # an error report leaves the process usable
    finally:
        r.close()


def test_running_out_of_memory_is_a_crash_and_the_next_task_gets_a_fresh_process(tmp_path: Path) -> None:
    hungry = write_fake_stage(tmp_path / "hungry.usda", allocate_mb=2048)
    modest = write_fake_stage(tmp_path / "modest.usda")
    lines: list[str] = []
    r = RenderRunner(lines.append, command=FAKE, grace_seconds=2.0, memory_limit_mb=1024)
    try:
        r.open("hungry", str(hungry), {}, str(tmp_path / "w"))
        with pytest.raises(RenderCrashError, match="exited with status 1"):
            r.render(1, None)
        assert any("MemoryError" in line for line in lines)
        r.open("modest", str(modest), {}, str(tmp_path / "w"))
        assert r.render(1, None).outputs
    finally:
        r.close()


def test_cancel_stops_a_render_with_sigterm(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=30.0)
    r, _ = runner(grace=5.0)
    try:
        r.open("j", str(stage), {}, str(tmp_path / "w"))
        start = time.monotonic()
        import threading

        threading.Timer(0.5, r.cancel, args=("test cancel",)).start()
        with pytest.raises(RenderCancelledError, match="test cancel"):
            r.render(1, None)
        assert time.monotonic() - start < 3.0
    finally:
        r.close()


def test_a_render_ignoring_sigterm_is_killed_after_the_grace_period(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=60.0, ignore_sigterm=True,
                             pid_dir=str(tmp_path / "pids"))
    r, lines = runner(grace=1.0)
    try:
        r.open("j", str(stage), {}, str(tmp_path / "w"))
        (pid,) = pids(tmp_path / "pids")
        import threading

        threading.Timer(0.3, r.cancel, args=("cancel",)).start()
        start = time.monotonic()
        with pytest.raises(RenderCancelledError, match="SIGKILL"):
            r.render(1, None)
        elapsed = time.monotonic() - start
        assert 1.0 <= elapsed < 4.0
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
        assert any("ignored SIGTERM" in line for line in lines)
    finally:
        r.close()


def test_the_render_dies_with_its_worker(tmp_path: Path) -> None:
    """PR_SET_PDEATHSIG: a worker killed with -9 leaves no orphan render behind."""
    stage = write_fake_stage(tmp_path / "s.usda", fake_seconds=60.0, pid_dir=str(tmp_path / "pids"))
    code = (
        "import sys, time\n"
        "from tessera.farm.worker.render_runner import RenderRunner\n"
        f"r = RenderRunner(lambda l: None, command={FAKE!r})\n"
        f"r.open('j', {str(stage)!r}, {{}}, {str(tmp_path / 'w')!r})\n"
        "print('ready', flush=True)\n"
        "r.render(1, None)\n"
    )
    import subprocess

    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                              cwd=Path(__file__).resolve().parents[2])
    try:
        assert parent.stdout.readline().strip() == "ready"
        (child,) = pids(tmp_path / "pids")
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            try:
                os.kill(child, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            os.kill(child, signal.SIGKILL)
            pytest.fail("the render subprocess outlived its killed worker")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def test_a_prestarted_subprocess_serves_the_next_open(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", pid_dir=str(tmp_path / "pids"))
    r, _ = runner()
    try:
        r.prestart()
        spare = r.spare_pid
        assert spare is not None and r.pid is None and r.warm_key is None  # running, no scene yet
        r.prestart()  # a running spare is kept
        assert r.spare_pid == spare
        assert r.open("j", str(stage), {}, str(tmp_path / "w")) is False
        assert pids(tmp_path / "pids") == {spare}  # the prestarted process opened the scene
        assert r.pid == spare and r.spare_pid is None
        assert r.open("j", str(stage), {}, str(tmp_path / "w")) is True
        assert r.render(1, None).outputs
    finally:
        r.close()


def test_a_spare_waits_next_to_the_warm_job_and_serves_the_next_job(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", pid_dir=str(tmp_path / "pids"))
    r, _ = runner()
    try:
        r.open("job-a", str(stage), {}, str(tmp_path / "w"))
        job_a = r.pid
        r.prestart()  # the worker goes idle: job A's scene stays warm, and a spare starts
        spare = r.spare_pid
        assert spare is not None and spare != job_a and r.pid == job_a
        assert r.open("job-a", str(stage), {}, str(tmp_path / "w")) is True  # more of job A: still warm
        assert r.pid == job_a and r.spare_pid == spare
        assert r.open("job-b", str(stage), {}, str(tmp_path / "w")) is False
        assert r.pid == spare and r.spare_pid is None  # job B did not wait for a process to start
        assert r.render(1, None).outputs
        assert job_a is not None
        deadline = time.monotonic() + 10  # job A's process exits in the background
        while time.monotonic() < deadline and os.path.exists(f"/proc/{job_a}"):
            time.sleep(0.02)
        assert not os.path.exists(f"/proc/{job_a}")  # gone and reaped, not left behind
    finally:
        r.close()
    assert r.pid is None and r.spare_pid is None


def test_without_spare_an_idle_worker_keeps_only_the_last_jobs_subprocess(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", pid_dir=str(tmp_path / "pids"))
    r, _ = runner(spare=False)
    try:
        r.prestart()  # nothing running: start one ahead of work, as with a spare
        first = r.spare_pid
        assert first is not None
        r.open("job-a", str(stage), {}, str(tmp_path / "w"))
        r.prestart()
        assert r.spare_pid is None and r.pid == first  # no second process beside job A's
        assert r.open("job-b", str(stage), {}, str(tmp_path / "w")) is False
        assert r.pid not in (None, first) and r.render(1, None).outputs
    finally:
        r.close()


def test_a_dead_spare_is_replaced(tmp_path: Path) -> None:
    stage = write_fake_stage(tmp_path / "s.usda", pid_dir=str(tmp_path / "pids"))
    r, _ = runner()
    try:
        r.prestart()
        dead = r.spare_pid
        assert dead is not None
        os.kill(dead, signal.SIGKILL)
        deadline = time.monotonic() + 10
        while r.spare_pid is not None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert r.open("j", str(stage), {}, str(tmp_path / "w")) is False  # a fresh process, no crash
        assert r.pid not in (None, dead) and r.render(1, None).outputs
    finally:
        r.close()


def test_the_real_render_child_warms_up_cleanly_and_then_renders(tmp_path: Path) -> None:
    """The spare renders renderer/warm_up.py's scene before its first request: it must
    be a valid scene (no warning, no skipped prim), leave no file behind, and leave the
    child able to render a job's stage."""
    from tessera.renderer.warm_up import warm_up

    before = set(Path(tempfile.gettempdir()).glob("tessera-warm-up-*"))
    stats = warm_up(threads=1)
    assert stats.samples > 0 and not stats.warnings and not stats.errors
    assert set(Path(tempfile.gettempdir()).glob("tessera-warm-up-*")) == before

    lines: list[str] = []
    r = RenderRunner(lines.append, grace_seconds=5.0)
    try:
        r.prestart()
        assert r.open("job", str(SCENES / "sphere.usda"), {"resolution": [24, 16], "samples": 2},
                      str(tmp_path / "w")) is False
        result = r.render(1, None)
        assert Path(result.outputs[0]).stat().st_size > 0
        assert not [line for line in lines if "warm-up failed" in line], lines
    finally:
        r.close()


@pytest.mark.parametrize(("status", "final"), [(3, True), (4, True), (2, False), (1, False), (5, False)])
def test_a_render_command_exiting_with_a_scene_exit_code_is_a_scene_error(tmp_path: Path, status: int,
                                                                          final: bool) -> None:
    """A command that exits instead of answering (a wrapper around `tessera render`) is
    judged by `tessera render`'s exit codes: 3 (the stage does not open) and 4 (cannot be
    rendered as asked) are the stage's own, never retried; 2 is also what Python says of
    a command line it cannot run (the worker's fault), 1 a bug, 5 an unwritable output."""
    r = RenderRunner(lambda _line: None, command=["sh", "-c", f"read line; exit {status}"], grace_seconds=1.0)
    try:
        with pytest.raises((SceneRenderError, RenderCrashError), match=f"exited with status {status}") as raised:
            r.open("j", str(tmp_path / "s.usda"), {}, str(tmp_path / "w"))
        assert isinstance(raised.value, SceneRenderError) == final
        assert isinstance(raised.value, RenderCrashError) == (not final)
    finally:
        r.close()
