"""The node's recording sinks (recording/sinks.py): start-up failures leave no torn file."""

from __future__ import annotations

import pytest

from chatter_monitor.core.errors import ConfigError
from chatter_monitor.monitor.settings import DEFAULTS
from chatter_monitor.recording.mcap_read import read_messages
from chatter_monitor.recording.sinks import Recorders
from synthetic_maps import make_map


@pytest.mark.parametrize("failure", ["config_error", "ctrl_c"])
def test_a_failure_after_the_mcap_was_created_still_finalises_it(tmp_path, monkeypatch, failure):
    """The demo's Ctrl-C race: SIGINT (KeyboardInterrupt) or a start-up error while the
    Rerun sink was being opened left the already created MCAP without a footer."""
    settings = {**DEFAULTS, "stability_map": "m.json", "mcap_dir": str(tmp_path),
                "rerun_mode": "connect", "rerun_url": "http://nowhere:9876"}
    if failure == "ctrl_c":
        import chatter_monitor.recording.rerun_log as rerun_log

        def interrupted(*args, **kwargs):
            raise KeyboardInterrupt
        monkeypatch.setattr(rerun_log, "RerunRecorder", interrupted)
    with pytest.raises(ConfigError if failure == "config_error" else KeyboardInterrupt):
        Recorders(settings, make_map(), qos_profiles={}, chunk_size=4096,
                  say=lambda text, level="info": None)
    (mcap,) = tmp_path.glob("*.mcap")
    stream = read_messages(mcap, decode=False)
    list(stream)
    assert stream.complete, stream.describe()
