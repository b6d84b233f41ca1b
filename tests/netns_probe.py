"""An observer for the link-cut test (tests/test_fault_link_cut.py), run as a process inside the
slaves' network namespace so it sees what they see while their link to the master is down.

    python tests/netns_probe.py LISTEN RUN OUT.json CONNECT...

Its own Zenoh session (``rths.orchestrate.Observer``: listens on LISTEN, connects to every
node, multicast scouting off) records until SIGTERM, then writes OUT.json: every slave Status
with its receive time, the combined targets' (seq, master send time) and each slave's
feedback (seq, slave receive time)."""

from __future__ import annotations

import json
import signal
import sys
import threading
import time

from protocol import keys
from protocol.codec import FEEDBACK_I, TARGETS_I, DecodeError, decode
from protocol.messages import Feedback, Targets
from protocol.transport import WAKE, TransportClosed
from rths.orchestrate import Observer


def main(listen: str, run: str, out: str, connect: list[str]) -> None:
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    targets: dict[int, int] = {}
    feedback: dict[str, dict[int, int]] = {"actuator": {}, "table": {}}
    obs = Observer(connect, run, listen=listen)
    z, watch = obs.z, obs.watch
    try:
        tgt = z.subscribe(keys.targets(run), capacity=100_000)
        fb = z.subscribe(f"rths/{run}/*/feedback", capacity=100_000)

        def drain(ch, take) -> None:
            while True:
                try:
                    rx = ch.recv()
                except TransportClosed:
                    return
                if rx is WAKE:
                    continue
                try:
                    take(rx)
                except DecodeError:
                    pass

        def take_target(rx) -> None:
            m = decode(rx.payload, expect=Targets.TYPE_ID)
            targets[m[TARGETS_I["seq"]]] = m[TARGETS_I["t_ns"]]

        def take_feedback(rx) -> None:
            m = decode(rx.payload, expect=Feedback.TYPE_ID)
            feedback[keys.split(rx.key)[1]][m[FEEDBACK_I["seq"]]] = m[FEEDBACK_I["t_rx_ns"]]

        ths = [threading.Thread(target=drain, args=a, daemon=True)
               for a in ((tgt, take_target), (fb, take_feedback))]
        for th in ths:
            th.start()
        ok = watch.wait_for(lambda st: "actuator" in st and "table" in st, 30)
        # not ready: what it sees, so that a failure says whether the links or the Status failed
        print("probe ready" if ok else
              f"probe sees no slave: {len(z.session.info.peers_zid())} of {len(connect)} peers "
              f"connected, a Status from {sorted(watch.latest)}", flush=True)
        while not stop.wait(0.05):
            pass
        time.sleep(0.1)
        tgt.close()
        fb.close()
    finally:
        obs.close()
    # closed: no Status comes in any more (a copy of the list, as the receiver may append last)
    status = [{"t_rx_ns": t, **s.model_dump()} for t, s in list(watch.history)]
    with open(out, "w") as f:
        json.dump({"status": status, "targets": targets, "feedback": feedback}, f)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:])
