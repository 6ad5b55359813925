"""Reading a recorded signal: WAV (mono or the first channel) or one-column CSV (no ROS).

WAV: PCM 8/16/24/32-bit integer through the standard library's :mod:`wave`;
IEEE float WAV through :func:`scipy.io.wavfile.read`.  The file's own sample
rate is returned (the caller compares it with ``--sample-rate-hz``).
CSV: one number per line; a first line that is not a number is a header;
empty lines are skipped.  Values are in the sensor's unit (only ratios matter).
"""

from __future__ import annotations

import math
import wave
from pathlib import Path

import numpy as np

from chatter_monitor.core.errors import ConfigError


def read_signal(path: str | Path) -> tuple[np.ndarray, float | None]:
    """(samples float64, the file's sample rate in Hz or None for CSV)."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"SIGNAL: {p}: no such file")
    if not p.is_file():
        raise ConfigError(f"SIGNAL: {p}: not a regular file")
    suffix = p.suffix.lower()
    if suffix == ".wav":
        x, rate = _read_wav(p)
    elif suffix in (".csv", ".txt"):
        x, rate = _read_csv(p), None
    else:
        raise ConfigError(f"SIGNAL: {p}: expected a .wav or a one-column .csv file")
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise ConfigError(f"SIGNAL: {p}: sample {bad[0] + 1} is not a finite number ({x[bad[0]]}; "
                          f"{bad.size} such samples)")
    return x, rate


def _read_wav(p: Path) -> tuple[np.ndarray, float]:
    try:
        with wave.open(str(p), "rb") as w:
            ch, width, rate, n = w.getnchannels(), w.getsampwidth(), w.getframerate(), w.getnframes()
            raw = w.readframes(n)
        if width == 1:
            x = np.frombuffer(raw, dtype=np.uint8).astype(float) - 128.0
        elif width == 2:
            x = np.frombuffer(raw, dtype="<i2").astype(float)
        elif width == 3:
            b = np.frombuffer(raw, dtype=np.uint8).reshape(-1, 3).astype(np.int32)
            v = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
            x = np.where(v >= 1 << 23, v - (1 << 24), v).astype(float)
        elif width == 4:
            x = np.frombuffer(raw, dtype="<i4").astype(float)
        else:
            raise ConfigError(f"SIGNAL: {p}: {8 * width}-bit PCM is not read (8, 16, 24 or 32-bit "
                              f"PCM, or IEEE float)")
        x = x.reshape(-1, ch)[:, 0]
    except wave.Error:   # not PCM (e.g. IEEE float): scipy reads it
        try:
            from scipy.io import wavfile
            rate, data = wavfile.read(str(p))
        except Exception as exc:
            raise ConfigError(f"SIGNAL: {p}: not a readable WAV file ({exc})") from None
        data = np.asarray(data)
        x = (data if data.ndim == 1 else data[:, 0]).astype(float)
    except (EOFError, ValueError) as exc:
        raise ConfigError(f"SIGNAL: {p}: not a readable WAV file ({exc})") from None
    if x.size == 0:
        raise ConfigError(f"SIGNAL: {p}: no samples")
    return x, float(rate)


def _read_csv(p: Path) -> np.ndarray:
    values = []
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"SIGNAL: {p}: cannot read ({exc})") from None
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        cells = [c for c in line.replace(";", ",").split(",")]
        if len(cells) != 1:
            raise ConfigError(f"SIGNAL: {p}:{lineno}: expected one column, got {len(cells)}")
        try:
            v = float(cells[0])
        except ValueError:
            if not values and lineno == 1:
                continue                     # header
            raise ConfigError(f"SIGNAL: {p}:{lineno}: not a number: {cells[0]!r}") from None
        if not math.isfinite(v):
            raise ConfigError(f"SIGNAL: {p}:{lineno}: not a finite number: {cells[0]!r}")
        values.append(v)
    if not values:
        raise ConfigError(f"SIGNAL: {p}: no samples")
    return np.asarray(values)


def write_wav(path: str | Path, x: np.ndarray, sample_rate_hz: float) -> Path:
    """16-bit mono PCM WAV of ``x`` scaled to 90 % of full scale (for tests and examples)."""
    p = Path(path)
    x = np.asarray(x, dtype=float)
    peak = float(np.max(np.abs(x))) or 1.0
    pcm = np.round(x / peak * 0.9 * 32767).astype("<i2")
    with wave.open(str(p), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(round(sample_rate_hz)))
        w.writeframes(pcm.tobytes())
    return p


__all__ = ["read_signal", "write_wav"]
