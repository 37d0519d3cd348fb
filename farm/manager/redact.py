"""The server's folders never reach an API answer or a job's record.

Messages about a submission or an assembly are built from paths under `--data-dir`
(bundles, job folders, uploads), and USD's own errors name the file they parsed. Before
such a message leaves the server (an HTTP error, a frame's assembly message) the folders
are replaced by names: a bundle's folder by `<bundle>`, the rest of the data folder by
`<data>`. The server's log keeps the real paths.
"""

from __future__ import annotations

import os
import re
from typing import Any, TypeVar

from tessera.farm.errors import FarmError
from tessera.farm.manager.config import FarmConfig

E = TypeVar("E", bound=FarmError)


def _spellings(path: os.PathLike[str] | str) -> list[str]:
    return sorted({os.fspath(path), os.path.abspath(path), os.path.realpath(path)}, key=len, reverse=True)


def redact(text: str, config: FarmConfig) -> str:
    for bundles in _spellings(config.bundles_dir):
        text = re.sub(re.escape(bundles) + r"/[0-9a-f]{64}/tree", "<bundle>", text)
        text = re.sub(re.escape(bundles) + r"/[0-9a-f]{64}", "<bundle-store>", text)
    if config.store_dir is not None and config.store_dir != config.data_dir:
        for store in _spellings(config.store_dir):
            text = text.replace(store, "<store>")
    for data in _spellings(config.data_dir):
        text = text.replace(data, "<data>")
    return text


def _redact_value(value: Any, config: FarmConfig) -> Any:
    if isinstance(value, str):
        return redact(value, config)
    if isinstance(value, list):
        return [_redact_value(v, config) for v in value]
    if isinstance(value, dict):
        return {k: _redact_value(v, config) for k, v in value.items()}
    return value


def redacted(error: E, config: FarmConfig) -> E:
    """The same error, its message and detail without the server's folders."""
    clean = type(error)(redact(error.message, config), detail=_redact_value(error.detail, config))
    return clean
