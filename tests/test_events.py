"""The node log (rths_core.events) through ``logging``: the text and JSON lines of an event are
today's format, a module's warning reaches the node's log under its name, and two formats of
one node do not print a line twice."""

from __future__ import annotations

import io
import json
import logging

import pytest

from rths_core.events import EventLog, _StderrHandler, node_logger, setup_node_logging


@pytest.fixture
def root_clean():
    yield
    root = logging.getLogger()
    for h in list(root.handlers):
        if isinstance(h, _StderrHandler):
            root.removeHandler(h)


def test_text_lines_keep_the_format() -> None:
    out = io.StringIO()
    ev = EventLog("table", "text", out)
    ev.event("handshake", steps=3, pace="afap")
    ev.log("waiting -> armed: armed by the master (afap)")
    ev.event("completed", "done: 5 steps", status="completed")
    assert out.getvalue().splitlines() == [
        "[table] handshake steps=3 pace=afap",
        "[table] waiting -> armed: armed by the master (afap)",
        "[table] done: 5 steps status=completed"]


def test_json_lines_keep_the_format() -> None:
    out = io.StringIO()
    ev = EventLog("master", "json", out)
    ev.event("completed", "", steps=20590, status="completed")
    ev.log("50 % ")
    a, b = (json.loads(line) for line in out.getvalue().splitlines())
    assert set(a) == {"ts", "t_ns", "node", "event", "steps", "status"}
    assert (a["node"], a["event"], a["steps"]) == ("master", "completed", 20590)
    assert a["ts"].endswith("+00:00") and isinstance(a["t_ns"], int)
    assert (b["event"], b["msg"]) == ("message", "50 % ")


def test_a_modules_warning_reaches_the_node_log(root_clean, capsys) -> None:
    setup_node_logging("actuator", "json")
    logging.getLogger("protocol.zenoh_transport").info("not shown: below WARNING")
    try:
        raise ZeroDivisionError("boom")
    except ZeroDivisionError:
        logging.getLogger("protocol.zenoh_transport").exception("queryable x failed")
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    rec = json.loads(lines[0])
    assert (rec["node"], rec["event"], rec["logger"]) == ("actuator", "error",
                                                          "protocol.zenoh_transport")
    assert rec["msg"] == "queryable x failed" and "ZeroDivisionError: boom" in rec["traceback"]


def test_one_handler_per_node_logger(capsys) -> None:
    node_logger("rec-test", "text").info("one")
    node_logger("rec-test").info("two")  # no format: the one it has
    EventLog("rec-test", "text").log("three")
    assert capsys.readouterr().err.splitlines() == ["[rec-test] one", "[rec-test] two",
                                                    "[rec-test] three"]
