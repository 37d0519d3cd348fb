"""End to end with the real renderer: farm jobs rendered by `renderer.session` in the
workers' render subprocesses, compared with bare `tessera render` of the same work."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from farmtest import PYTHON, REPO, SCENES, FarmServer, create_database, real_renderer_problem

from tessera.farm.job.split import PASS_SEED_STRIDE

STAGE = SCENES / "sphere.usda"


@pytest.fixture(scope="module", autouse=True)
def renderer_works() -> None:
    """The renderer has landed: if it cannot render the test scene these tests fail (with
    the renderer's own message) rather than skip, so CI cannot pass without them."""
    problem = real_renderer_problem()
    if problem:
        pytest.fail(problem)


def read(path: Path) -> tuple[oiio.ImageSpec, np.ndarray]:
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    spec = oiio.ImageSpec(inp.spec())
    data = inp.read_image(0, 0, 0, spec.nchannels, "double")
    inp.close()
    return spec, data


def bare_render(tmp: Path, frame: int, *args: str) -> Path:
    out = tmp / f"bare.{frame:04d}.exr"
    subprocess.run([PYTHON, "-m", "tessera.renderer.cli.main", "render", str(STAGE), "-f", str(frame), "-o", str(out),
                    "-q", *args], cwd=REPO, check=True, timeout=300)
    return out


def test_tiles_assembled_by_the_farm_are_bit_identical_to_a_full_frame_render(tmp_path: Path) -> None:
    farm = FarmServer(data_dir=tmp_path / "data", render_command=None).start()
    try:
        job = farm.upload({"name": "tiles-4x4", "frames": "3", "split": {"mode": "tiles", "tiles_x": 4, "tiles_y": 4},
                           "overrides": {"samples": 4}}, STAGE).json()
        farm.start_worker("w1")
        farm.start_worker("w2")
        done = farm.wait_job(job["id"], timeout=300)
        assert done["state"] == "completed", (done, farm.tasks(job["id"]))
        (output,) = farm.outputs(job["id"])
        assembled_spec, assembled = read(farm.data_dir / "jobs" / job["id"] / output["name"])
        full_spec, full = read(bare_render(tmp_path, 3, "--samples", "4"))
        assert tuple(assembled_spec.channelnames) == tuple(full_spec.channelnames)
        assert [str(t) for t in assembled_spec.channelformats] == [str(t) for t in full_spec.channelformats]
        assert (assembled_spec.width, assembled_spec.height) == (full_spec.width, full_spec.height)
        assert np.array_equal(assembled.view(np.uint64), full.view(np.uint64))
        for name in ("tessera:camera", "tessera:samples", "tessera:colorSpace", "worldToCamera"):
            assert assembled_spec.getattribute(name) == full_spec.getattribute(name), name
        assert assembled_spec.getattribute("tessera:assembledTiles") == 16
        tasks = farm.tasks(job["id"])
        assert len({t["worker_id"] for t in tasks}) == 2  # both workers took tiles
        # The first tile's worker probed the frame before rendering it (and the probe left
        # the pixels as they were: checked above): every tile has an estimate.
        assert all(t["cost_estimate"] is not None for t in tasks), tasks
    finally:
        farm.close()


def test_a_16_frame_job_on_postgresql_matches_bare_renders(tmp_path: Path, pg_server: str) -> None:
    farm = FarmServer(data_dir=tmp_path / "data", db_url=create_database(pg_server), render_command=None).start()
    try:
        job = farm.upload({"name": "sixteen", "frames": "1-16", "overrides": {"samples": 2, "resolution": [32, 24]}},
                          STAGE).json()
        farm.start_worker("w1")
        farm.start_worker("w2")
        done = farm.wait_job(job["id"], timeout=300)
        assert done["state"] == "completed", (done, farm.tasks(job["id"]))
        outputs = farm.outputs(job["id"])
        assert [o["frame"] for o in outputs] == list(range(1, 17))
        for frame in (1, 9, 16):  # the ball moves: frames differ, and each equals its bare render
            farm_spec, farm_pixels = read(farm.data_dir / "jobs" / job["id"] / outputs[frame - 1]["name"])
            _bare_spec, bare_pixels = read(bare_render(tmp_path, frame, "--samples", "2", "-r", "32", "24"))
            assert np.array_equal(farm_pixels.view(np.uint64), bare_pixels.view(np.uint64)), frame
        _s, first = read(farm.data_dir / "jobs" / job["id"] / outputs[0]["name"])
        _s, last = read(farm.data_dir / "jobs" / job["id"] / outputs[-1]["name"])
        assert not np.array_equal(first, last)
        logs = [c["text"] for t in farm.tasks(job["id"])
                for c in farm.api().get(f"/api/v1/tasks/{t['id']}/log").json()["chunks"]]
        assert sum("scene warm" in text for text in logs) >= 14  # one load per worker, then warm
    finally:
        farm.close()


def test_sample_passes_merge_to_the_sum_of_their_samples(tmp_path: Path) -> None:
    farm = FarmServer(data_dir=tmp_path / "data", render_command=None).start()
    try:
        job = farm.upload({"name": "passes", "frames": "2", "split": {"mode": "samples", "passes": [2, 2, 4]},
                           "overrides": {"resolution": [32, 24]}}, STAGE).json()
        farm.start_worker("w1")
        done = farm.wait_job(job["id"], timeout=300)
        assert done["state"] == "completed", (done, farm.tasks(job["id"]))
        (output,) = farm.outputs(job["id"])
        spec, merged = read(farm.data_dir / "jobs" / job["id"] / output["name"])
        assert spec.getattribute("tessera:samples") == 8 and spec.getattribute("tessera:mergedPasses") == 3
        # Each pass is the bare render with its samples and seed (docs/job-spec.md, split
        # modes); the merge is their mean weighted by samples, rounded once to the file's
        # half floats: within half an ulp of half precision of that mean.
        rgb = [i for i, n in enumerate(spec.channelnames) if n in ("R", "G", "B")]
        expected = np.zeros_like(merged[..., rgb])
        for i, samples in enumerate((2, 2, 4)):
            _s, bare = read(bare_render(tmp_path / f"pass{i}", 2, "--samples", str(samples),
                                        "--seed", str(i * PASS_SEED_STRIDE), "-r", "32", "24"))
            expected += bare[..., rgb] * (samples / 8)
        assert np.allclose(merged[..., rgb], expected, rtol=2**-11, atol=2**-24)
        logs = [c["text"] for t in farm.tasks(job["id"])
                for c in farm.api().get(f"/api/v1/tasks/{t['id']}/log").json()["chunks"]]
        assert sum("scene warm" in text for text in logs) == 2  # passes differ in settings only
    finally:
        farm.close()


def test_an_exported_openjd_template_runs_with_openjd_run(tmp_path: Path) -> None:
    """`openjd run` (openjd-cli) executes the exported template: tiles rendered by
    `tessera render`, assembled by the Assemble step, equal to a whole-frame render."""
    openjd = Path(PYTHON).with_name("openjd")
    # openjd-cli is a test requirement (pyproject.toml): missing, this must fail, not skip.
    assert openjd.exists(), "openjd-cli is not installed in the venv (make test installs it)"
    from tessera.farm.job.openjd import export_template
    from tessera.farm.job.spec import JobSpec

    spec = JobSpec(name="ojd", stage=str(STAGE), frames="3", split={"mode": "tiles", "tiles_x": 2, "tiles_y": 2},
                   overrides={"samples": 2, "resolution": (32, 24)})
    template = tmp_path / "template.json"
    template.write_text(json.dumps(export_template(spec)))
    env = dict(os.environ, PATH=f"{Path(PYTHON).parent}:{os.environ['PATH']}")  # tessera, python of the venv
    run = subprocess.run([str(openjd), "run", str(template), "--step", "Assemble", "--run-dependencies",
                          "-p", f"Stage={STAGE}", "-p", f"OutputDir={tmp_path / 'out'}"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    _s, assembled = read(tmp_path / "out" / "beauty.0003.exr")
    _s, full = read(bare_render(tmp_path, 3, "--samples", "2", "-r", "32", "24"))
    assert np.array_equal(assembled.view(np.uint64), full.view(np.uint64))


def test_every_render_product_of_a_tile_job_is_assembled(tmp_path: Path) -> None:
    """Two RenderProducts (one in a sub-folder of its productName): each is assembled
    under its own file name, inside the job folder, bit-identical to a bare render."""
    stage = SCENES / "two_products.usda"
    farm = FarmServer(data_dir=tmp_path / "data", render_command=None).start()
    try:
        job = farm.upload({"name": "aovs", "frames": "3", "split": {"mode": "tiles", "tiles_x": 2, "tiles_y": 2},
                           "overrides": {"samples": 2}}, stage).json()
        farm.start_worker("w1")
        assert farm.wait_job(job["id"], timeout=300)["state"] == "completed"
        names = [o["name"] for o in farm.outputs(job["id"])]
        assert names == ["outputs/aux.0003.exr", "outputs/beauty.0003.exr"]  # folders of productName dropped
        bare = [tmp_path / "beauty.exr", tmp_path / "aux.exr"]
        subprocess.run([PYTHON, "-m", "tessera.renderer.cli.main", "render", str(stage), "-f", "3", "--samples", "2",
                        "-q", "-o", ",".join(map(str, bare))], cwd=REPO, check=True, timeout=300)
        for name, reference in (("beauty.0003.exr", bare[0]), ("aux.0003.exr", bare[1])):
            got_spec, got = read(farm.data_dir / "jobs" / job["id"] / "outputs" / name)
            ref_spec, ref = read(reference)
            assert tuple(got_spec.channelnames) == tuple(ref_spec.channelnames)
            assert np.array_equal(got.view(np.uint64), ref.view(np.uint64)), name
    finally:
        farm.close()
