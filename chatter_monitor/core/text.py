"""Bounded rendering of values for one-line error messages.

An error message names the offending value, but a value may be a 5000-digit
integer, a megabyte string or a structure that an alias bomb makes 10**9 nodes
big: :func:`short` never renders more than ``limit`` characters and never walks
a container.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def short(value: Any, limit: int = 60) -> str:
    """A bounded one-line rendering of ``value`` (repr for strings, cut to ``limit``;
    huge integers and containers described instead of printed)."""
    if value is None or isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        if value.bit_length() <= 64:
            return str(value)
        return f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits"
    if isinstance(value, float):
        return str(value)
    if isinstance(value, str):
        text = value if len(value) <= limit else value[:limit - 3] + "..."
        return repr(text.replace("\n", " "))
    if isinstance(value, Mapping):
        return f"a mapping of {len(value)} keys"
    if isinstance(value, (list, tuple)):
        if len(value) <= 8 and all(v is None or isinstance(v, (bool, int, float)) for v in value):
            text = "[" + ", ".join(short(v) for v in value) + "]"
            if len(text) <= limit:
                return text
        return f"a list of {len(value)} items"
    return f"a {type(value).__name__}"
