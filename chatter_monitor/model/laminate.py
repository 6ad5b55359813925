"""Laminate layup notation, innermost ply first.

Grammar (whitespace ignored, degree signs allowed)::

    layup   := '[' group ']' suffix?
    group   := ply ('/' ply)*
    ply     := sign? angle ('_' count)?          sign: '+', '-', '±' or '+-'
    suffix  := '_' count? 's'? | 's'             e.g. _8, _s, _2s

``±θ`` stands for the pair +θ, −θ; ``θ_6`` for six plies; ``_s`` mirrors the
sequence (``[90/90/0]_s`` = 90/90/0/0/90/90); ``_8`` repeats it eight times.
"""

from __future__ import annotations

import re

from chatter_monitor.core.errors import LayupError

_NUMBER = re.compile(r"\d+(?:\.\d*)?|\.\d+")


class _Cursor:
    def __init__(self, text: str, where: str):
        self.original = text
        self.text = text.replace("°", "").replace("º", "")
        self.pos = 0
        self.where = where

    def fail(self, message: str) -> LayupError:
        return LayupError(f"{self.where}: {message} at position {self.pos + 1} in "
                          f"{self.original!r} (here: {self.text[:self.pos]}>>{self.text[self.pos:]})")

    def skip_ws(self):
        while self.pos < len(self.text) and self.text[self.pos].isspace():
            self.pos += 1

    def peek(self, n: int = 1) -> str:
        self.skip_ws()
        return self.text[self.pos:self.pos + n]

    def take(self, token: str) -> bool:
        if self.peek(len(token)) == token:
            self.pos += len(token)
            return True
        return False

    def number(self, what: str) -> str:
        self.skip_ws()
        m = _NUMBER.match(self.text, self.pos)
        if not m:
            raise self.fail(f"expected {what}")
        self.pos = m.end()
        return m.group()


def _count(cur: _Cursor) -> int:
    digits = cur.number("a ply count")
    if "." in digits or int(digits) < 1:
        raise cur.fail(f"ply count must be a whole number >= 1, got {digits}")
    return int(digits)


def parse_layup(text: str, where: str = "layup", max_plies: int = 1000) -> list[float]:
    """Parse a layup string into ply angles in degrees, innermost first.

    More than ``max_plies`` plies is a :class:`LayupError` (checked before a
    repeat count is expanded, so ``[0]_10000000000`` costs nothing).
    """
    if not isinstance(text, str) or not text.strip():
        raise LayupError(f"{where}: empty layup string")
    if len(text) > 200:
        raise LayupError(f"{where}: layup string longer than 200 characters")
    cur = _Cursor(text, where)

    def repeat(seq: list[float], count: int) -> list[float]:
        if len(seq) * count > max_plies:
            raise cur.fail(f"more than {max_plies} plies")
        return seq * count

    if not cur.take("["):
        raise cur.fail("expected '['")
    plies: list[float] = []
    while True:
        if cur.take("±") or cur.take("+-") or cur.take("+/-"):
            signs = (1.0, -1.0)
        elif cur.take("-"):
            signs = (-1.0,)
        else:
            cur.take("+")
            signs = (1.0,)
        angle = float(cur.number("a ply angle in degrees"))
        if angle > 180.0:
            raise cur.fail(f"ply angle {angle:g} is outside [-180, 180] degrees")
        group = [s * angle for s in signs]
        if cur.peek() == "_":
            cur.pos += 1
            group = repeat(group, _count(cur))
        plies.extend(group)
        if len(plies) > max_plies:
            raise cur.fail(f"more than {max_plies} plies")
        if cur.take("/"):
            continue
        if cur.take("]"):
            break
        raise cur.fail("expected '/' or ']'")
    if cur.take("_"):
        if not (cur.peek().isdigit() or cur.peek() in ("s", "S")):
            raise cur.fail("expected a repeat count or 's' after '_'")
        if cur.peek().isdigit():
            plies = repeat(plies, _count(cur))
        if cur.take("s") or cur.take("S"):
            plies = repeat(plies, 2)[:len(plies)] + plies[::-1]
    elif cur.take("s") or cur.take("S"):
        plies = repeat(plies, 2)[:len(plies)] + plies[::-1]
    cur.skip_ws()
    if cur.pos != len(cur.text):
        raise cur.fail("unexpected text after the layup")
    return plies
