"""`tessera jobs`: list, inspect and control jobs, tasks and workers of a farm."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from tessera.farm.cli.common import add_server_options, run
from tessera.farm.cli.submit import wait_for
from tessera.farm.client import FarmClient


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tessera jobs", description="Inspect and control Tessera farm jobs.")
    add_server_options(p)
    p.add_argument("--json", action="store_true", help="print the API's JSON")
    sub = p.add_subparsers(dest="command", required=True)
    ls = sub.add_parser("list", help="list jobs")
    ls.add_argument("--state", action="append")
    ls.add_argument("--pool")
    ls.add_argument("--name")
    ls.add_argument("--limit", type=int, default=50)
    ps = sub.add_parser("pause", help="stop leasing new tasks")
    ps.add_argument("job")
    ps.add_argument("--stop-running", action="store_true", help="also stop and requeue running tasks")
    for name, helptext in (("show", "job detail with progress"), ("tasks", "tasks of a job"),
                           ("resume", "resume a paused job"),
                           ("cancel", "cancel (running renders are stopped)"), ("retry", "requeue failed tasks"),
                           ("outputs", "list output files"), ("export", "print the OpenJD template"),
                           ("wait", "wait until the job finishes")):
        sp = sub.add_parser(name, help=helptext)
        sp.add_argument("job")
    dl = sub.add_parser("download", help="download output files")
    dl.add_argument("job")
    dl.add_argument("dest", type=Path)
    lg = sub.add_parser("log", help="log of a task")
    lg.add_argument("task")
    rt = sub.add_parser("retry-task", help="requeue one failed or cancelled task")
    rt.add_argument("task")
    pr = sub.add_parser("priority", help="change a live job's priority")
    pr.add_argument("job")
    pr.add_argument("priority", type=int)
    dp = sub.add_parser("depend", help="make a job that has not started wait for other jobs as well")
    dp.add_argument("job")
    dp.add_argument("after", help="job ids, comma-separated")
    ud = sub.add_parser("undepend", help="stop a job waiting for another job")
    ud.add_argument("job")
    ud.add_argument("after", help="the job id it waits for")
    for name in ("disable-worker", "enable-worker"):
        wk = sub.add_parser(name, help=f"{name.split('-')[0]} a worker (admin)")
        wk.add_argument("worker")
    sub.add_parser("workers", help="list workers")
    tk = sub.add_parser("token", help="create a token (admin)")
    tk.add_argument("name")
    tk.add_argument("role", choices=["submitter", "wrangler", "worker", "admin"])
    tk.add_argument("--expires-in", type=_duration, help="lifetime, e.g. 3600, 12h, 30d (default: never expires)")
    rt = sub.add_parser("rotate-token", help="a new secret for a token; the old one stops working (admin, or "
                                             "the token itself)")
    rt.add_argument("id", nargs="?", help="token id (default: the token in use)")
    rt.add_argument("--expires-in", type=_duration, help="lifetime of the new secret (default: as before)")
    rv = sub.add_parser("revoke-token", help="revoke a token (admin; never the last admin token)")
    rv.add_argument("id")
    return p


def _duration(text: str) -> float:
    """Seconds from `3600`, `90m`, `12h` or `30d`."""
    units = {"s": 1, "m": 60, "h": 3600, "d": 86400}
    try:
        if text and text[-1] in units:
            return float(text[:-1]) * units[text[-1]]
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a duration: {text!r} (e.g. 3600, 90m, 12h, 30d)") from None


def _table(rows: list[list[Any]], header: list[str]) -> None:
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows, strict=False)]
    for row in [header, *rows]:
        print("  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=False)).rstrip())


def _eta(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    s = int(seconds)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def main(argv: list[str]) -> int:
    args = parser().parse_args(argv)

    def body(client: FarmClient) -> int:
        c = args.command
        if c == "list":
            page = client.get("/jobs", state=args.state, pool=args.pool, name=args.name, limit=args.limit)
            if args.json:
                print(json.dumps(page, indent=2))
            else:
                _table([[j["id"], j["name"], j["state"], f"{j['progress']['percent']:.1f}%",
                         _eta(j["progress"]["eta_seconds"]), j["priority"], j["pool"], j["task_count"]]
                        for j in page["jobs"]], ["ID", "NAME", "STATE", "DONE", "ETA", "PRI", "POOL", "TASKS"])
        elif c in ("show", "pause", "resume", "cancel", "retry"):
            if c == "show":
                job = client.get(f"/jobs/{args.job}")
            elif c == "pause":
                job = client.post(f"/jobs/{args.job}/pause", stop_running=args.stop_running or None)
            else:
                job = client.post(f"/jobs/{args.job}/{c}")
            if args.json or c != "show":
                print(json.dumps(job, indent=2) if args.json else f"{job['id']} {job['state']}")
            else:
                p = job["progress"]
                print(f"{job['id']}  {job['name']}  {job['state']}  {p['percent']:.1f}%  eta {_eta(p['eta_seconds'])}")
                print(f"frames {p['frames_done']}/{p['frames_total']}  tasks " +
                      " ".join(f"{k}={v}" for k, v in p["tasks"].items() if v))
                for label, key in (("waits for", "depends_on"), ("waited for by", "dependents")):
                    if job.get(key):
                        print(f"{label} " + ", ".join(f"{d['id']} ({d['name']}, {d['state']})" for d in job[key]))
                if job["message"]:
                    print(job["message"])
        elif c == "tasks":
            tasks = client.job_tasks(args.job)
            if args.json:
                print(json.dumps(tasks, indent=2))
            else:
                _table([[t["index"], t["id"], t["name"], t["state"], t.get("runs", t["attempts"]),
                         t.get("worker_name") or t["worker_id"] or "",
                         f"{100 * t['progress']:.0f}%", (t["last_error"] or "")[:60]] for t in tasks],
                       ["#", "ID", "NAME", "STATE", "RUNS", "WORKER", "DONE", "LAST ERROR"])
        elif c == "log":
            for chunk in client.get(f"/tasks/{args.task}/log")["chunks"]:
                stamp = time.strftime("%H:%M:%S", time.localtime(chunk["at"]))
                for line in chunk["text"].splitlines():
                    print(f"{stamp} {line}")
        elif c == "priority":
            job = client.patch(f"/jobs/{args.job}", {"priority": args.priority})
            print(f"{job['id']} priority {job['priority']}")
        elif c in ("depend", "undepend"):
            if c == "depend":
                ids = [i.strip() for i in args.after.split(",") if i.strip()]
                job = client.post(f"/jobs/{args.job}/dependencies", {"depends_on": ids})
            else:
                job = client.delete(f"/jobs/{args.job}/dependencies/{args.after}")
            print(json.dumps(job, indent=2) if args.json else
                  f"{job['id']} {job['state']} waits for: {' '.join(d['id'] for d in job['depends_on']) or 'nothing'}")
        elif c in ("disable-worker", "enable-worker"):
            worker = client.post(f"/workers/{args.worker}/{c.split('-')[0]}")
            print(f"{worker['id']} {worker['name']} {'enabled' if worker['enabled'] else 'disabled'}")
        elif c == "retry-task":
            task = client.post(f"/tasks/{args.task}/retry")
            print(f"{task['id']} {task['state']}")
        elif c == "outputs":
            outs = client.get(f"/jobs/{args.job}/outputs")
            if args.json:
                print(json.dumps(outs, indent=2))
            else:
                _table([[o["id"], o["frame"], o["name"], o["size"], o["sha256"][:12]] for o in outs],
                       ["ID", "FRAME", "NAME", "BYTES", "SHA256"])
        elif c == "download":
            for o in client.get(f"/jobs/{args.job}/outputs"):
                target = args.dest / Path(o["name"]).name
                client.download(f"/jobs/{args.job}/outputs/{o['id']}", target)
                print(target)
        elif c == "export":
            print(json.dumps(client.get(f"/jobs/{args.job}/openjd"), indent=2))
        elif c == "wait":
            job = wait_for(client, args.job)
            print(f"{job['id']} {job['state']}")
            return 0 if job["state"] == "completed" else 4
        elif c == "workers":
            workers = client.get("/workers")
            if args.json:
                print(json.dumps(workers, indent=2))
            else:
                _table([[w["id"], w["name"], w["hostname"], w["state"] + ("" if w["enabled"] else " (disabled)"),
                         ",".join(w["pools"]), w["warm_job_id"] or ""]
                        for w in workers], ["ID", "NAME", "HOST", "STATE", "POOLS", "WARM JOB"])
        elif c == "token":
            token = client.post("/tokens", {"name": args.name, "role": args.role, "expires_in": args.expires_in})
            print(token["token"])
            print(f"(id {token['id']}, role {token['role']}: shown once, stored hashed)", file=sys.stderr)
        elif c == "rotate-token":
            target = args.id or client.get("/tokens/self")["id"]
            token = client.post(f"/tokens/{target}/rotate", {"expires_in": args.expires_in})
            print(token["token"])
            print(f"(id {token['id']}: the previous secret no longer works)", file=sys.stderr)
        elif c == "revoke-token":
            client.delete(f"/tokens/{args.id}")
        return 0

    return run("tessera jobs", args, body)
