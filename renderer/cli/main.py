"""The `tessera` command: one entry point, one subcommand per concern.

`render` belongs to the renderer; `serve`, `worker`, `submit` and `jobs` to the farm and
the service. Subcommand modules are imported only when used, so `tessera render` never
pays for FastAPI or SQLAlchemy.
"""

from __future__ import annotations

import importlib
import sys

# subcommand -> module exposing `main(argv: list[str]) -> int`
SUBCOMMANDS: dict[str, str] = {
    "render": "tessera.renderer.cli.render",
    "serve": "tessera.service.cli",
    "worker": "tessera.farm.cli.worker",
    "submit": "tessera.farm.cli.submit",
    "jobs": "tessera.farm.cli.jobs",
}

# What `tessera --help` says of each subcommand (each has its own --help for the options).
SUMMARIES: dict[str, str] = {
    "render": "render a USD stage to OpenEXR files on this machine (husk-style flags)",
    "serve": "run the farm service: REST API, dashboard, job store and a local worker pool",
    "worker": "join a farm as a worker and render the tasks it leases",
    "submit": "send a render job (a stage on shared storage or an uploaded bundle) to a farm",
    "jobs": "list, inspect and control a farm's jobs, tasks and workers",
}

USAGE = "usage: tessera [-h] [-V] {" + ",".join(SUBCOMMANDS) + "} [options]\n"
HELP = (
    USAGE
    + "\nTessera renders USD stages to colour-managed, multi-AOV OpenEXR files, on one machine,\n"
    "on a render farm, or through a REST service.\n\ncommands:\n"
    + "".join(f"  {name:<8} {SUMMARIES[name]}\n" for name in SUBCOMMANDS)
    + "\noptions:\n"
    "  -h, --help     show this message; `tessera COMMAND --help` shows a command's options\n"
    "  -V, --version  print Tessera's version\n"
    "\nDocumentation: docs/cli.md (render), docs/farm.md (serve, worker, submit, jobs).\n"
)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        (sys.stdout if argv else sys.stderr).write(HELP)
        return 0 if argv else 2
    if argv[0] in ("-V", "--version"):
        from tessera.renderer import __version__

        print(f"tessera {__version__}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        sys.stderr.write(f"tessera: unknown command {name!r}\n{USAGE}")
        return 2
    module = importlib.import_module(SUBCOMMANDS[name])
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
