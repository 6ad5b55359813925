"""YAML loading that reads numbers the way engineers write them.

PyYAML implements YAML 1.1, whose float pattern requires a dot *and* a signed
exponent, so ``172.7e9``, ``1e-3`` and ``1.5E+9`` come back as *strings*.  The
loader below adds the YAML 1.2 float pattern to a ``SafeLoader`` subclass (no
arbitrary object construction) so those values load as ``float``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from chatter_monitor.core.errors import ConfigError

_FLOAT_12 = re.compile(
    r"""^(?:
        [-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
      | [-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
      | [-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
      | [-+]?\.(?:inf|Inf|INF)
      | \.(?:nan|NaN|NAN)
    )$""",
    re.X,
)


class EngineeringLoader(yaml.SafeLoader):
    """SafeLoader that also resolves ``172.7e9``-style scalars as floats."""


EngineeringLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789.")
)


def loads(text: str, source: str = "<string>") -> Any:
    """Parse YAML text with :class:`EngineeringLoader`; errors name ``source``."""
    try:
        return yaml.load(text, Loader=EngineeringLoader)  # noqa: S506 - SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{source}:{where}: invalid YAML: {problem}") from None


def load_file(path: str | Path) -> Any:
    """Read and parse a YAML file; a missing or unreadable file is a ConfigError."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, expected a YAML file") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a UTF-8 text file") from None
    return loads(text, source=str(p))


def parse_scalar(text: str) -> Any:
    """Parse one ``--set`` value as YAML (``false`` -> bool, ``1e-3`` -> float)."""
    if text == "":
        return ""
    try:
        return loads(text, source="--set value")
    except ConfigError:
        return text  # not YAML (e.g. a path with odd characters): keep the text
