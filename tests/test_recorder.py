"""The recorder node on the in-memory transport: every message logged, gaps and invalid
messages counted, the file readable after the master's receipt query, an abort or a stop; an
``end`` Control alone closes nothing."""

import json
import threading

from protocol import keys
from protocol.codec import encode_control, encode_target
from protocol.transport import MemoryBus, MemoryTransport
from recordings.mcap_reader import read_messages, read_metadata
from recordings.recorder import Recorder

RUN = "r1"


def start(tmp_path, name="rec.mcap"):
    bus = MemoryBus()
    rec = Recorder(MemoryTransport(bus), RUN, tmp_path / name, {"config": {"json": "{}"}}, "h",
                   idle_after_end_s=0.05)
    th = threading.Thread(target=rec.run)
    th.start()
    return bus, rec, th, MemoryTransport(bus)


def confirm(t, sent=None, summary=None, pace=None, unanswered=None):
    """The master's receipt query; returns the recorder's answer (after its close)."""
    req = {"sent": sent or {}, "summary": summary or {"status": "completed"}}
    if pace:
        req["pace"] = pace
    if unanswered is not None:
        req["unanswered"] = unanswered
    (_, payload), = t.query(keys.receipt(RUN), 30.0, payload=json.dumps(req).encode())
    return json.loads(payload)


def test_logs_everything_counts_gaps_and_invalid(tmp_path):
    bus, rec, th, t = start(tmp_path)
    pub = t.publisher(f"rths/{RUN}/actuator/target", block=True)
    state = t.publisher(f"rths/{RUN}/master/state", block=True)
    for seq in (1, 2, 3, 7, 8):  # 4, 5, 6 lost
        pub.put(encode_target(seq, 1000 + seq, 0.001 * seq, 0.0, 0.0, 0.0))
    pub.put(b"\x93garbage")
    state.put(encode_control(8, 2000, "end"))
    confirm(t)
    th.join(10)
    assert not th.is_alive()
    assert rec.stats.lost == 3
    assert rec.stats.invalid == 1
    assert rec.stats.messages == 7
    assert rec.stats.end == "end"
    msgs = list(read_messages(tmp_path / "rec.mcap"))
    assert [m.msg_type for m in msgs].count("Target") == 5
    inv = [m for m in msgs if m.msg_type == "Invalid"]
    assert inv[0].payload == b"\x93garbage"  # logged verbatim: nothing is lost
    tgt = [m for m in msgs if m.msg_type == "Target"]
    assert [m.sequence for m in tgt] == [1, 2, 3, 7, 8]
    assert [m.publish_time_ns for m in tgt] == [1001, 1002, 1003, 1007, 1008]
    assert read_metadata(tmp_path / "rec.mcap")["config"]["json"] == "{}"


def test_stop_leaves_a_readable_file(tmp_path):
    """What SIGTERM does (via the node's signal handler): stop and close the file."""
    bus, rec, th, t = start(tmp_path, "stopped.mcap")
    pub = t.publisher(f"rths/{RUN}/table/target", block=True)
    for seq in range(1, 501):
        pub.put(encode_target(seq, seq, 0.0, 0.0, 0.0, 0.0))
    # wait until the recorder has taken all of them off its channel, then stop it
    for _ in range(1000):
        if rec.stats.messages == 500:
            break
        threading.Event().wait(0.005)
    rec.stop()
    th.join(10)
    assert not th.is_alive()
    msgs = list(read_messages(tmp_path / "stopped.mcap"))
    assert len(msgs) == 500


def test_bundle_mode_logs_the_forwarded_messages_on_their_own_topics(tmp_path):
    from protocol.codec import encode_fields
    from protocol.messages import Bundle

    bus = MemoryBus()
    rec = Recorder(MemoryTransport(bus), RUN, tmp_path / "b.mcap", {}, "h",
                   idle_after_end_s=0.05, key_expr=f"rths/{RUN}/master/**")
    th = threading.Thread(target=rec.run)
    th.start()
    t = MemoryTransport(bus)
    log = t.publisher(f"rths/{RUN}/master/log", block=True)
    hot = t.publisher(f"rths/{RUN}/actuator/target", block=True)
    for seq in (1, 2, 4):  # 3 lost
        tgt = encode_target(seq, 100 + seq, 0.0, 0.0, 0.0, 0.0)
        hot.put(tgt)  # the hot stream itself is not subscribed in bundle mode
        log.put(encode_fields(Bundle.TYPE_ID, (seq, 200 + seq, [["actuator/target", 300 + seq,
                                                                 tgt]])))
    log.put(encode_fields(Bundle.TYPE_ID, (5, 205, [["actuator/target", 1, b"\x01junk"]])))
    t.publisher(f"rths/{RUN}/master/state", block=True).put(encode_control(5, 9, "end"))
    confirm(t)
    th.join(10)
    msgs = list(read_messages(tmp_path / "b.mcap"))
    tg = [m for m in msgs if m.msg_type == "Target"]
    assert [m.topic for m in tg] == [f"rths/{RUN}/actuator/target"] * 3
    assert [m.sequence for m in tg] == [1, 2, 4]
    assert [m.log_time_ns for m in tg] == [301, 302, 304]  # the master's send time
    assert rec.stats.lost == 1
    assert rec.stats.invalid == 1  # the junk inside a bundle is kept verbatim too
    assert [m.payload for m in msgs if m.msg_type == "Invalid"] == [b"\x01junk"]


def test_seq_far_outside_the_window_is_not_counted_as_loss(tmp_path):
    """One forged feedback with seq 2**63 - 1 (issue 7) must not make 9.2e18 messages lost."""
    from protocol.codec import encode_fields
    from protocol.messages import Feedback
    from recordings.recorder import SEQ_WINDOW

    bus, rec, th, t = start(tmp_path, "window.mcap")
    pub = t.publisher(f"rths/{RUN}/actuator/feedback", block=True)
    state = t.publisher(f"rths/{RUN}/master/state", block=True)
    n_fields = len(Feedback.model_fields)

    def fb(seq):
        return encode_fields(Feedback.TYPE_ID, [seq, 10, 20] + [0.0] * (n_fields - 3))

    for seq in (1, 2, 3):
        pub.put(fb(seq))
    pub.put(fb(2**63 - 1))           # far ahead
    pub.put(fb(3 + SEQ_WINDOW + 1))  # just beyond the window
    pub.put(fb(-5))                  # negative: never a step
    for seq in (4, 6):               # 5 lost
        pub.put(fb(seq))
    pub.put(fb(3 + SEQ_WINDOW))      # inside the window: a real (if odd) gap
    state.put(encode_control(6, 2000, "end"))
    confirm(t)
    th.join(10)
    assert not th.is_alive()
    assert rec.stats.out_of_window == 3
    assert rec.stats.invalid == 0
    assert rec.stats.lost == 1 + (SEQ_WINDOW + 3 - 6 - 1)
    msgs = list(read_messages(tmp_path / "window.mcap"))
    assert [m.msg_type for m in msgs].count("Invalid") == 3  # still logged, verbatim
    assert rec.stats.messages == len(msgs)


def test_end_alone_closes_nothing_the_receipt_drains_then_answers(tmp_path):
    """A forged ``end`` on the state key does not close the file; the master's receipt query
    makes the recorder write everything the master sent (the end included), store the receipt,
    the summary and the master's pace, close, and only then answer with its written counts."""
    bus, rec, th, t = start(tmp_path, "receipt.mcap")
    pub = t.publisher(f"rths/{RUN}/actuator/target", block=True)
    state = t.publisher(f"rths/{RUN}/master/state", block=True)
    for seq in range(1, 51):
        pub.put(encode_target(seq, seq, 0.0, 0.0, 0.0, 0.0))
    state.put(encode_control(50, 1, "end", "forged"))  # anyone's end: nothing closes
    for seq in range(51, 101):
        pub.put(encode_target(seq, seq, 0.0, 0.0, 0.0, 0.0))
    for _ in range(2000):  # the canary: the forged end was taken and logged, the file is open
        if rec.stats.messages == 101:
            break
        threading.Event().wait(0.005)
    assert rec.stats.messages == 101 and th.is_alive() and not rec._closed
    state.put(encode_control(100, 2, "end"))
    ans = confirm(t, sent={"actuator/target": 100, "master/state": 2},
                  summary={"status": "completed", "steps": 100}, pace="realtime")
    th.join(10)
    assert not th.is_alive()
    assert ans["written"] == {"actuator/target": 100, "master/state": 2}
    assert ans["missing"] == {} and ans["error"] == "" and ans["lost"] == 0
    meta = read_metadata(tmp_path / "receipt.mcap")
    assert json.loads(meta["receipt"]["sent"]) == {"actuator/target": 100, "master/state": 2}
    assert json.loads(meta["summary"]["json"])["steps"] == 100
    assert meta["run"]["pace"] == "realtime"
    from recordings.info import run_info
    d = run_info(tmp_path / "receipt.mcap")
    assert d["status"] == "completed" and d["pace"] == "realtime"


def test_seqs_no_slave_answered_are_not_lost_by_the_recording(tmp_path):
    """Delay-tolerant: a slave skips due seqs behind a stall; the master's receipt names
    them (``unanswered``) and the recorder does not count those gaps as lost; a gap beyond
    them still is, and info tells the two apart."""
    from protocol.codec import encode_fields
    from protocol.messages import Feedback

    bus, rec, th, t = start(tmp_path, "skips.mcap")
    pub = t.publisher(f"rths/{RUN}/actuator/feedback", block=True)
    n_fields = len(Feedback.model_fields)
    seqs = [s for s in range(1, 21) if s not in (5, 6, 9)]  # 3 gaps
    for seq in seqs:
        pub.put(encode_fields(Feedback.TYPE_ID, [seq, 10, 20] + [0.0] * (n_fields - 3)))
    ans = confirm(t, sent={"actuator/feedback": len(seqs)},
                  unanswered={"actuator/feedback": 2})  # the master never got 2 of them
    th.join(10)
    assert ans["missing"] == {} and ans["unanswered"] == {"actuator/feedback": 2}
    assert ans["lost"] == 1  # the third gap: unexplained, lost
    from recordings.info import format_run_info, run_info
    d = run_info(tmp_path / "skips.mcap")
    ch, = [c for c in d["channels"] if c["stream"] == "actuator/feedback"]
    assert ch["lost"] == 1 and ch["unanswered"] == 2 and d["lost"] == 1
    assert "2 steps no slave answered" in format_run_info(d)


def test_receipt_with_messages_missing_is_incomplete(tmp_path):
    """The master sent more than arrived: the recorder waits for them a moment, then closes and
    says what is missing; info says incomplete and names them."""
    bus, rec, th, t = start(tmp_path, "short.mcap")
    rec.receipt_idle_s = 0.2
    pub = t.publisher(f"rths/{RUN}/actuator/target", block=True)
    for seq in range(1, 11):
        pub.put(encode_target(seq, seq, 0.0, 0.0, 0.0, 0.0))
    ans = confirm(t, sent={"actuator/target": 12, "master/state": 1})
    th.join(10)
    assert ans["missing"] == {"actuator/target": 2, "master/state": 1}
    assert ans["lost"] == 3
    from recordings.info import run_info
    d = run_info(tmp_path / "short.mcap")
    assert d["status"] == "incomplete"
    assert "2 actuator/target, 1 master/state missing" in d["abort_reason"]


def test_master_gone_drains_the_queue_before_closing(tmp_path):
    """No timer closes the file with messages queued: after the master is gone the recorder
    writes what is queued and closes once the queue has been empty for a moment."""
    bus, rec, th, t = start(tmp_path, "gone.mcap")
    pub = t.publisher(f"rths/{RUN}/actuator/target", block=True)
    for seq in range(1, 2001):
        pub.put(encode_target(seq, seq, 0.0, 0.0, 0.0, 0.0))
    rec.master_gone()
    th.join(10)
    assert not th.is_alive()
    assert len(list(read_messages(tmp_path / "gone.mcap"))) == 2000
    from recordings.info import run_info
    assert run_info(tmp_path / "gone.mcap")["status"] == "incomplete"  # never confirmed


def test_the_recording_file_is_created_exclusively(tmp_path):
    import pytest

    from recordings.recorder import claim_path
    (tmp_path / "taken.mcap").write_bytes(b"someone else's")
    with pytest.raises(FileExistsError):
        Recorder(MemoryTransport(MemoryBus()), RUN, tmp_path / "taken.mcap", {}, "h")
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        claim_path(tmp_path / "taken.mcap")
    assert (tmp_path / "taken.mcap").read_bytes() == b"someone else's"
