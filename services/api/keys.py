"""API keys: from PRISM_API_KEYS, or on a fresh local start one generated into the data dir."""

from __future__ import annotations

import os
import secrets
import sys
from pathlib import Path

from services.settings import Settings

KEY_FILE = "api_key"


def resolve_keys(settings: Settings) -> dict[str, frozenset[str]]:
    """Configured keys win; otherwise a read+write key stored (mode 600) at data_dir/api_key."""
    keys = settings.parsed_keys()
    if keys:
        return keys
    path = settings.data_dir / KEY_FILE
    if path.is_file():
        key = path.read_text().strip()
    else:
        key = _generate(path)
        sys.stderr.write(
            f"No PRISM_API_KEYS configured: generated a read+write key, stored in {path}\n"
            f"  use it as: curl -H 'Authorization: Bearer {key}' http://HOST:PORT/v1/campaigns\n"
        )
    return {key: frozenset({"read", "write"})}


def _generate(path: Path) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    key = "prism_" + secrets.token_urlsafe(24)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(key + "\n")
    return key
