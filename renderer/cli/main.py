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
    "render": "renderer.cli.render",
    "serve": "service.cli",
    "worker": "farm.cli.worker",
    "submit": "farm.cli.submit",
    "jobs": "farm.cli.jobs",
}

USAGE = "usage: tessera {" + ",".join(SUBCOMMANDS) + "} [options]\n"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        sys.stdout.write(USAGE)
        for name, module in SUBCOMMANDS.items():
            sys.stdout.write(f"  {name:<8} ({module})\n")
        return 0 if argv else 2
    if argv[0] in ("-V", "--version"):
        from renderer import __version__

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
