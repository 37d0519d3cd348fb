"""Write the OpenAPI document to schemas/openapi.json: `python -m service.openapi`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from tessera.service.app import openapi_document

PATH = Path(__file__).resolve().parents[1] / "schemas" / "openapi.json"


def render() -> str:
    return json.dumps(openapi_document(), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else PATH
    target.write_text(render())
