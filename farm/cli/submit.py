"""`tessera submit`: send a job to a farm (like deadlinecommand -SubmitJob or cuecmd)."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Any

from tessera.farm.cli.common import EXIT_JOB_FAILED, EXIT_USAGE, add_server_options, run
from tessera.farm.client import FarmClient


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tessera submit", description="Submit a render job to a Tessera farm.")
    p.add_argument("stage", nargs="?", help="stage file (uploaded), a folder (zipped and uploaded), "
                   "or with --shared a path on shared storage")
    p.add_argument("--shared", action="store_true", help="the stage is on shared storage: do not upload it")
    p.add_argument("--stage-in-bundle", help="the stage's path inside a folder or zip bundle")
    p.add_argument("--spec", type=Path, help="a JobSpec JSON file; options given here override it")
    p.add_argument("--openjd", type=Path, help="submit an OpenJD template (JSON or YAML) instead")
    p.add_argument("-p", "--param", action="append", default=[], help="OpenJD job parameter NAME=VALUE")
    p.add_argument("--name")
    p.add_argument("-f", "--frames", help="frame range, as tessera render's --frame-range: 1-100, 1-100x2, 1,5,9")
    split = p.add_mutually_exclusive_group()
    split.add_argument("--chunk", type=int, help="frames per task")
    split.add_argument("--tiles", type=int, nargs=2, metavar=("X", "Y"), help="render each frame as X by Y tiles")
    split.add_argument("--passes", help="sample passes merged by weight, e.g. 64,64,128")
    p.add_argument("-c", "--camera")
    p.add_argument("-s", "--settings", help="RenderSettings prim path")
    p.add_argument("-r", "--resolution", type=int, nargs=2, metavar=("W", "H"))
    p.add_argument("--samples", type=int)
    p.add_argument("--seed", type=int)
    p.add_argument("-o", "--output", action="append", help="output name per RenderProduct, e.g. beauty.$F4.exr")
    p.add_argument("--priority", type=int)
    p.add_argument("--max-retries", type=int)
    p.add_argument("--timeout", type=float, help="seconds a task may run")
    p.add_argument("--pool")
    p.add_argument("--tag", action="append", help="required worker tag (repeatable)")
    p.add_argument("--after", action="append", metavar="ID[,ID]",
                   help="wait until these jobs complete (repeatable); the job fails if one of them fails")
    p.add_argument("--wait", action="store_true", help="wait for the job to finish; exit 4 if it fails")
    add_server_options(p)
    return p


def build_spec(args: argparse.Namespace) -> dict[str, Any]:
    spec: dict[str, Any] = json.loads(args.spec.read_text()) if args.spec else {}
    overrides = dict(spec.get("overrides") or {})
    for key, value in (("camera", args.camera), ("settings_prim", args.settings), ("samples", args.samples),
                       ("seed", args.seed), ("resolution", args.resolution)):
        if value is not None:
            overrides[key] = value
    if overrides:
        spec["overrides"] = overrides
    if args.chunk:
        spec["split"] = {"mode": "frames", "chunk_size": args.chunk}
    elif args.tiles:
        spec["split"] = {"mode": "tiles", "tiles_x": args.tiles[0], "tiles_y": args.tiles[1]}
    elif args.passes:
        spec["split"] = {"mode": "samples", "passes": [int(v) for v in args.passes.split(",") if v]}
    for key, value in (("frames", args.frames), ("priority", args.priority), ("max_retries", args.max_retries),
                       ("task_timeout", args.timeout), ("pool", args.pool), ("tags", args.tag),
                       ("outputs", args.output)):
        if value is not None:
            spec[key] = value
    if args.after:
        after = [i.strip() for value in args.after for i in value.split(",") if i.strip()]
        spec["depends_on"] = list(dict.fromkeys([*spec.get("depends_on", []), *after]))
    if args.stage:
        spec.setdefault("name", Path(args.stage).stem)
    if args.name:
        spec["name"] = args.name
    return spec


def _zip_folder(folder: Path, target: Path) -> Path:
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(folder.rglob("*")):
            if path.is_file() and not path.is_symlink():
                zf.write(path, path.relative_to(folder).as_posix())
    return target


def wait_for(client: FarmClient, job_id: str, interval: float = 2.0) -> dict[str, Any]:
    last = None
    while True:
        job = client.get(f"/jobs/{job_id}")
        progress = job.get("progress") or {}
        line = f"{job['state']} {progress.get('percent', 0):.1f}%"
        if line != last:
            eta = progress.get("eta_seconds")
            print(line + (f" eta {eta:.0f}s" if eta else ""), file=sys.stderr)
            last = line
        if job["state"] in ("completed", "failed", "cancelled"):
            return job
        time.sleep(interval)


def main(argv: list[str]) -> int:
    args = parser().parse_args(argv)
    if not args.stage and not args.openjd and not (args.spec and not args.shared):
        print("tessera submit: give a stage, --spec or --openjd", file=sys.stderr)
        return EXIT_USAGE

    def body(client: FarmClient) -> int:
        if args.openjd:
            text = args.openjd.read_text()
            try:
                template = json.loads(text)
            except json.JSONDecodeError:
                import yaml  # openjd-model depends on PyYAML

                template = yaml.safe_load(text)
            params = dict(p.split("=", 1) for p in args.param)
            job = client.post("/jobs/openjd", template, parameters=json.dumps(params) if params else None,
                              priority=args.priority, pool=args.pool)
        else:
            spec = build_spec(args)
            if args.shared or not args.stage:
                if args.stage:
                    spec["stage"] = str(Path(args.stage).resolve()) if not args.stage.startswith("/") else args.stage
                job = client.submit(spec)
            else:
                stage = Path(args.stage)
                if args.stage_in_bundle:
                    spec["stage"] = args.stage_in_bundle
                if stage.is_dir():
                    with tempfile.TemporaryDirectory() as tmp:
                        job = client.submit_upload(spec, _zip_folder(stage, Path(tmp) / f"{stage.name}.zip"))
                else:
                    job = client.submit_upload(spec, stage)
        print(job["id"])
        if args.wait:
            final = wait_for(client, job["id"])
            if final["state"] != "completed":
                print(f"tessera submit: job {job['id']} {final['state']}: {final['message']}", file=sys.stderr)
                return EXIT_JOB_FAILED
        return 0

    return run("tessera submit", args, body)
