"""YAML loading that reads numbers the way engineers write them.

PyYAML implements YAML 1.1, whose float pattern requires a dot *and* a signed
exponent, so ``172.7e9``, ``1e-3`` and ``1.5E+9`` come back as *strings*.  The
loader below adds the YAML 1.2 float pattern to a ``SafeLoader`` subclass (no
arbitrary object construction) so those values load as ``float``.
"""

from __future__ import annotations

import re
import stat
from pathlib import Path
from typing import Any

import yaml

from chatter_monitor.core.errors import ConfigError

_FLOAT_12 = re.compile(
    r"""^(?:
        [-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
      | [-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
      | [-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
      | [-+]?\.(?:inf|Inf|INF)
      | \.(?:nan|NaN|NAN)
    )$""",
    re.X,
)


#: Limits for every document read through this module (configs, ``metadata.yaml``,
#: ``--set`` values): size in characters, nesting depth, alias uses, digits of an integer.
MAX_CHARS = 1 << 20
MAX_DEPTH = 64
MAX_ALIASES = 1000
MAX_INT_DIGITS = 100
#: Most nodes the document may have with every alias expanded (what ``str()`` of it,
#: a deep copy or a JSON dump would visit): a 470-byte alias bomb expands to 10**9.
MAX_EXPANDED_NODES = 100_000


class EngineeringLoader(yaml.SafeLoader):
    """SafeLoader that also resolves ``172.7e9``-style scalars as floats, and bounds
    the work: nesting depth, alias uses (an alias bomb is refused, not expanded),
    integer length; a key given twice in one mapping is an error."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise yaml.composer.ComposerError(
                    None, None, f"more than {MAX_ALIASES} aliases (*name) in one document",
                    self.peek_event().start_mark)
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f"nested deeper than {MAX_DEPTH} levels", self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_document(self):
        node = super().compose_document()
        sizes: dict[int, int] = {}

        def expanded(n) -> int:          # depth is bounded by MAX_DEPTH
            if sizes.get(id(n)) == 0:
                raise yaml.composer.ComposerError(None, None, "an alias refers to its own anchor "
                                                  "(recursive structure)", n.start_mark)
            if id(n) not in sizes:
                sizes[id(n)] = 0         # in progress
                if isinstance(n, yaml.SequenceNode):
                    sizes[id(n)] = 1 + sum(expanded(c) for c in n.value)
                elif isinstance(n, yaml.MappingNode):
                    sizes[id(n)] = 1 + sum(expanded(k) + expanded(v) for k, v in n.value)
                else:
                    sizes[id(n)] = 1
            return sizes[id(n)]

        if node is not None and expanded(node) > MAX_EXPANDED_NODES:
            raise yaml.composer.ComposerError(
                None, None, f"aliases expand the document to more than {MAX_EXPANDED_NODES} nodes",
                node.start_mark)
        return node

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=deep)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:       # unhashable: reported by the base class
                    continue
                if duplicate:
                    text = key if isinstance(key, str) and len(key) <= 60 else "a key"
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {text!r} in one mapping", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node):
        self._not_base_60(node)
        # (hex and octal digits too: 0xfff... of 300 digits overflowed a float later)
        digits = sum(c.isalnum() for c in str(node.value))
        if digits > MAX_INT_DIGITS:
            raise yaml.constructor.ConstructorError(
                None, None, f"integer with {digits} digits (at most {MAX_INT_DIGITS})", node.start_mark)
        return super().construct_yaml_int(node)

    def construct_yaml_float(self, node):
        self._not_base_60(node)
        return super().construct_yaml_float(node)

    @staticmethod
    def _not_base_60(node) -> None:
        """YAML 1.1 reads ``1:30`` as the base-60 number 90 (and ``1:30.5`` as 90.5): an
        angle or a time written that way would load as another number, silently."""
        value = str(node.value)
        if ":" in value:
            raise yaml.constructor.ConstructorError(
                None, None, f"{value[:40]!r} is a base-60 number in YAML 1.1 (it would load as "
                            f"{_base_60(value):g}): write the number itself, or quote it",
                node.start_mark)


def _base_60(text: str) -> float:
    sign = -1.0 if text.startswith("-") else 1.0
    total = 0.0
    for part in text.lstrip("+-").replace("_", "").split(":"):
        total = total * 60.0 + float(part or 0)
    return sign * total


EngineeringLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789.")
)
EngineeringLoader.add_constructor("tag:yaml.org,2002:int", EngineeringLoader.construct_yaml_int)
EngineeringLoader.add_constructor("tag:yaml.org,2002:float", EngineeringLoader.construct_yaml_float)


def loads(text: str, source: str = "<string>", error: type[Exception] = ConfigError) -> Any:
    """Parse YAML text with :class:`EngineeringLoader`; errors (``error``, one line)
    name ``source`` and the line, never the offending value."""
    if len(text) > MAX_CHARS:
        raise error(f"{source}: larger than {MAX_CHARS // 1024} KiB, not a configuration file")
    try:
        return yaml.load(text, Loader=EngineeringLoader)  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{source}:{where}: invalid YAML: {str(problem)[:200]}") from None
    except (RecursionError, MemoryError, ValueError, OverflowError) as exc:
        raise error(f"{source}: invalid YAML: {type(exc).__name__}") from None


def read_bytes(path: str | Path, *, what: str, limit: int, error: type[Exception] = ConfigError,
               missing: str = "no such file") -> bytes:
    """The bytes of a bounded regular file (not a FIFO or ``/dev/zero``, at most ``limit``
    bytes); every failure is one ``error`` line naming the file."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise error(f"{p}: {missing}") from None
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{p}: is a directory, expected {what}") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{p}: not a regular file (a device, FIFO or socket), expected {what}")
    size = f"{limit >> 20} MiB" if limit >= 1 << 20 else f"{limit // 1024} KiB"
    if st.st_size > limit:
        raise error(f"{p}: {st.st_size} bytes, larger than the {size} allowed for {what}")
    try:
        with open(p, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror}") from None
    if len(data) > limit:
        raise error(f"{p}: larger than the {size} allowed for {what}")
    return data


def read_text(path: str | Path, *, what: str = "a YAML file", limit: int = MAX_CHARS,
              error: type[Exception] = ConfigError) -> str:
    """Read a small UTF-8 text file (:func:`read_bytes`)."""
    try:
        return read_bytes(path, what=what, limit=limit, error=error).decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{Path(path)}: not a UTF-8 text file") from None


def load_file(path: str | Path, error: type[Exception] = ConfigError) -> Any:
    """Read and parse a YAML file; a missing, unreadable, special or oversized file is an
    ``error`` (ConfigError by default)."""
    p = Path(path)
    return loads(read_text(p, error=error), source=str(p), error=error)


def parse_scalar(text: str) -> Any:
    """Parse one ``--set`` value as YAML (``false`` -> bool, ``1e-3`` -> float)."""
    if text == "":
        return ""
    try:
        return loads(text, source="--set value")
    except ConfigError:
        return text  # not YAML (e.g. a path with odd characters): keep the text
