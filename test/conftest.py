"""Shared test fixtures."""

import os
import signal
import sys
from pathlib import Path

import pytest

# A suite started from a background job (``cmd &`` in a non-interactive shell) inherits
# SIGINT ignored, and so would every node and replay it starts: the Ctrl-C tests could not
# stop them, and a looping replay left behind floods the domain for the tests after it
# (found by running the README's test command in the background).  Python's own handler
# here gives the children SIGINT's default, as in a terminal.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture
def config_dir() -> Path:
    return ROOT / "config"


#: ROS_DOMAIN_ID exported by whoever started pytest (read before any test sets its own)
EXPORTED_DOMAIN_ID = os.environ.get("ROS_DOMAIN_ID", "").strip()


def isolated_domain_id(offset: int = 0) -> int:
    """The ROS_DOMAIN_ID for a ROS test.

    An exported ``ROS_DOMAIN_ID`` (0..232) is honoured: every ROS test uses it
    (the tests run one after another, so one domain is enough).  Without one,
    a domain unlikely to collide with other test runs on this machine (1..100,
    from the process id and ``offset``).
    """
    if EXPORTED_DOMAIN_ID:
        value = int(EXPORTED_DOMAIN_ID)
        if not 0 <= value <= 232:
            raise ValueError(f"ROS_DOMAIN_ID={EXPORTED_DOMAIN_ID}: must be 0..232")
        return value
    return 1 + (os.getpid() * 7 + offset) % 100


def stop_and_collect(proc, sig=None, timeout: float = 15.0):
    """Signal a child (SIGINT by default) if still running and collect its output;
    kill it if it does not exit within ``timeout`` s.  Returns (stdout, stderr)."""
    import signal
    import subprocess
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT if sig is None else sig)
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()
