"""The progress callback every long job takes: (stage, done, total), e.g. ("label", 40, 256)."""

from __future__ import annotations

from collections.abc import Callable

Progress = Callable[[str, int, int], None]
