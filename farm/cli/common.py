"""Options and error handling shared by the `submit` and `jobs` CLIs."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

import httpx

from tessera.farm.client import FarmClient
from tessera.farm.errors import FarmError

# Exit codes (documented in docs/farm.md): 0 ok, 1 a farm error (the server said no),
# 2 usage, 3 the server is unreachable, 4 the job ended failed or cancelled (--wait).
EXIT_ERROR, EXIT_USAGE, EXIT_UNREACHABLE, EXIT_JOB_FAILED = 1, 2, 3, 4


def add_server_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--server", default=os.environ.get("TESSERA_SERVER", "http://127.0.0.1:8440"),
                   help="farm URL (or $TESSERA_SERVER)")
    p.add_argument("--token", default=os.environ.get("TESSERA_TOKEN"), help="bearer token (or $TESSERA_TOKEN)")


def run(prog: str, args: argparse.Namespace, body: Callable[[FarmClient], int]) -> int:
    if not args.token:
        print(f"{prog}: --token (or $TESSERA_TOKEN) is required", file=sys.stderr)
        return EXIT_USAGE
    try:
        with FarmClient(args.server, args.token) as client:
            return body(client)
    except FarmError as exc:
        print(f"{prog}: {exc.message}", file=sys.stderr)
        return EXIT_ERROR
    except httpx.TransportError as exc:
        print(f"{prog}: cannot reach {args.server}: {exc}", file=sys.stderr)
        return EXIT_UNREACHABLE
