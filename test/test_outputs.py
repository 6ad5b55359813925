"""The one output fan-out (monitor/outputs.py) shared by the node and evaluate-bag."""

from __future__ import annotations

import math

from chatter_monitor.monitor import outputs as O
from chatter_monitor.monitor.evaluator import Evaluator
from synthetic_maps import make_map


def test_resolve_names_like_rcl():
    assert O.resolve("~/warning") == "/chatter_monitor/warning"
    assert O.resolve("spindle_speed") == "/spindle_speed"
    assert O.resolve("spindle_speed", "/cell_a/monitor") == "/cell_a/spindle_speed"
    assert O.resolve("~/warning", "/cell_a/monitor") == "/cell_a/monitor/warning"
    assert O.resolve("/diagnostics", "/cell_a/monitor") == "/diagnostics"


def test_one_evaluation_fans_out_to_status_margin_recommendation_and_warning_on_change():
    ev = Evaluator(make_map())
    out = O.Outputs("bar_1")
    stable = ev.evaluate(1000.0, 0.1e-3, 5)
    step = out.evaluation(stable)
    assert step.changed and step.warning is None          # stale -> stable: OK, no warning
    assert [m.topic for m in step.messages] == [
        "/diagnostics", "/chatter_monitor/stability_margin",
        "/chatter_monitor/recommended_spindle_speed"]
    diag = step.messages[0].message["status"][0]
    assert diag["level"] == stable.level and diag["hardware_id"] == "bar_1"
    assert [kv["key"] for kv in diag["values"]] == list(O.DIAGNOSTIC_KEYS)
    chatter = ev.evaluate(1000.0, 9e-3, 6)
    step = out.evaluation(chatter)
    assert chatter.verdict in ("chatter", "invalid_input") and step.warning == chatter.message
    assert step.messages[-1] == O.Output("/chatter_monitor/warning", O.STRING,
                                         {"data": chatter.message})
    assert out.evaluation(ev.evaluate(1000.0, 9e-3, 7)).warning is None   # same verdict: none
    stale = out.evaluation(ev.stale(8, detail="x"))
    assert stale.changed and stale.warning is None                        # STALE is no warning
    assert math.isnan(stale.messages[1].message["data"])
    # the recommended speed goes out when it changes (NaN = none, once), the margin always
    rec_chatter = chatter.recommended_spindle_speed_rad_s
    assert len(stale.messages) == (2 if rec_chatter is None else 3)
    again = out.evaluation(ev.stale(9, detail="x"))
    assert [m.topic for m in again.messages] == ["/diagnostics", "/chatter_monitor/stability_margin"]
    first = out.evaluation(stable)
    assert first.messages[2].topic == "/chatter_monitor/recommended_spindle_speed"
    assert first.messages[2].message["data"] == stable.recommended_spindle_speed_rad_s
    assert len(out.evaluation(ev.evaluate(1000.0, 0.1e-3, 10)).messages) == 2


def test_the_offline_recorder_records_the_node_qos(tmp_path):
    """The node and evaluate-bag store the same offered QoS (was KEEP_LAST 1000 vs 100)."""
    from chatter_monitor.bags.offline import Recorders

    sink = Recorders(make_map(), mcap_path=tmp_path / "o.mcap")
    ev = Evaluator(make_map())
    sink.evaluation(ev.evaluate(1000.0, 0.1e-3, 1))
    sink.close()
    from mcap.reader import make_reader
    with open(tmp_path / "o.mcap", "rb") as f:
        channels = make_reader(f).get_summary().channels.values()
        qos = {c.topic: c.metadata["offered_qos_profiles"] for c in channels}
    for topic, q in O.Outputs().qos_profiles().items():
        if topic in qos:
            assert f"depth: {q.depth}\n" in qos[topic] and q.durability in qos[topic], topic
    assert O.BY_ROLE["spindle_speed"].qos.depth == 1000
