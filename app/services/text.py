"""Checks on text that clients send as ids: no control characters, ever stored."""

from __future__ import annotations

import unicodedata

#: Unicode categories refused in ids: controls (NUL, tab, newline, DEL, C1) and lone
#: surrogates (JSON can spell them; no database can store them).
REFUSED_CATEGORIES = frozenset({"Cc", "Cs"})


def control_character(text: str) -> str | None:
    """The first control character (or lone surrogate) of ``text`` as ``U+XXXX``, or None."""
    for char in text:
        if unicodedata.category(char) in REFUSED_CATEGORIES:
            return f"U+{ord(char):04X}"
    return None


def refuse_control_characters(text: str) -> str:
    """``text`` unchanged, or ValueError naming its first control character (a pydantic check)."""
    found = control_character(text)
    if found is not None:
        raise ValueError(f"must not contain control characters; found {found}")
    return text
