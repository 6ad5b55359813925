"""A command never writes over what it reads."""

from __future__ import annotations

from pathlib import Path

from chatter_monitor.core.errors import ConfigError


def refuse_overwrite(output, inputs, flag: str) -> None:
    """ConfigError when the file ``output`` (given with ``flag``) is one of ``inputs``
    (files, or directories the output would land in): a command never writes over what it
    reads (``lobes CONFIG -o CONFIG`` turned the configuration into a map)."""
    out = Path(output).resolve()
    for given in inputs:
        if given is None:
            continue
        p = Path(given).resolve()
        if out == p:
            raise ConfigError(f"{flag} {output}: would write over the input {given}")
        if p.is_dir() and out.parent == p:
            raise ConfigError(f"{flag} {output}: would write into the input directory {given} "
                              f"(a bag: write the recording elsewhere)")
