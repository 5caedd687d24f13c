"""The shape of a channel's JSON messages, to check one without parsing its numbers.

Parsing the 60-odd numbers of a JointState costs more than reading it from the file. Messages of
one publisher differ only in their numbers, so a message that matches a checked message of its
channel byte for byte outside the numbers, with every number a valid JSON number, is what that
message was: the same keys in the same order, the same joint names, numbers in the same places
(no NaN, no string, no true). Such a message needs parsing only if its values are used; its stamp
is read from the match. Anything that does not match is parsed and checked in full.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

# a JSON number (RFC 8259), possessive: no backtracking on long digit runs
_NUMBER = rb"-?(?:0|[1-9][0-9]*+)(?:\.[0-9]++)?+(?:[eE][+-]?[0-9]++)?+"
_TOKEN = re.compile(rb'("(?:[^"\\]|\\.)*+")|(' + _NUMBER + rb")")
_STAMP_KEY = b'"stamp_ns"'
_STAMP = rb"(0|[1-9][0-9]*+)"  # a non-negative JSON integer, captured
_MAX_REFERENCE = 64 * 1024  # bytes: a larger message is parsed, not templated


@dataclass(frozen=True)
class Template:
    pattern: re.Pattern[bytes]
    has_stamp: bool

    def match(self, buf: bytes, start: int = 0, end: int | None = None) -> tuple[bool, int | None]:
        """Whether ``buf[start:end]`` matches (no copy), and the stamp_ns it carries (or None)."""
        m = self.pattern.fullmatch(buf, start, len(buf) if end is None else end)
        if m is None:
            return False, None
        return True, int(m.group(1)) if self.has_stamp else None


def template_of(reference: bytes, stamp: int | None) -> Template | None:
    """The template of a message that was parsed and checked (``stamp``: its top-level stamp_ns)."""
    if len(reference) > _MAX_REFERENCE:
        return None
    parts: list[bytes] = []
    at = 0
    stamp_next = False
    stamps = 0
    for tok in _TOKEN.finditer(reference):
        parts.append(re.escape(reference[at : tok.start()]))
        text, number = tok.group(1), tok.group(2)
        if text is not None:
            parts.append(re.escape(text))
            stamp_next = text == _STAMP_KEY and reference[tok.end() :].lstrip()[:1] == b":"
            stamps += text == _STAMP_KEY
        else:
            gap = reference[at : tok.start()].strip()
            if stamp_next and gap == b":" and stamp is not None and number == str(stamp).encode():
                parts.append(_STAMP)
            else:
                parts.append(_NUMBER)
            stamp_next = False
        at = tok.end()
    parts.append(re.escape(reference[at:]))
    if stamps != (1 if stamp is not None else 0):
        return None  # a stamp_ns key elsewhere too: parse every message
    pattern = b"".join(parts)
    if stamp is not None and _STAMP not in pattern:
        return None
    try:
        return Template(re.compile(pattern, re.DOTALL), stamp is not None)
    except re.error:
        return None
