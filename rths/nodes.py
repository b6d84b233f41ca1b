"""Entry points of the node processes (the master, one slave per site, the recorder).

Each opens its own Zenoh session (peer mode, listens on its endpoint, connects to the
others, multicast scouting off), runs, closes the session, and exits with 0 on a completed
run, 2 on an aborted one, 1 on an error (the message says what and where).
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Callable
from pathlib import Path

from rths_core.config import Config, config_hash
from rths_core.events import EventLog
from rths_core.process import run_with_signals, signals_noted


def insecure_listen(cfg: Config, node: str) -> str | None:
    """Why ``node`` must not start as configured (``None`` = fine): without
    ``network.security.tls_dir`` anyone who reaches its endpoint (or the router; on loopback:
    any local user) can read the test and send targets or controls."""
    if cfg.network.security.tls_dir:
        return None
    where = (f"connect to {', '.join(cfg.network.connect)}" if cfg.network.mode == "client"
             else f"listen on {cfg.network.endpoints.get(node, '?')}")
    return (f"{node} would {where} without TLS: anyone who can reach it could read the test "
            "and send targets or controls. Set [network.security] tls_dir (see `rths certs "
            "init`; `rths run` makes certificates per run), or pass --insecure on an isolated "
            "network")


class _SlaveSession:
    """One test of a slave daemon: a fresh loop (emulator, or a probed UDP link) and its
    supervisor on a scope of the daemon's session (``rths.daemon.RunSession``)."""

    def __init__(self, node: str, cfg: Config, run_id: str, scope, pace: str | None,
                 events: EventLog, plant_stats: Path | None, once: bool = False) -> None:
        from rths_slave.runtime import SlaveRuntime
        from rths_slave.site_loops import make_loop

        self.scope = scope
        self.events = events
        self.plant_stats = plant_stats
        self.loop = make_loop(cfg, node)
        self.rt = SlaveRuntime(node, run_id, self.loop, scope, config_hash(cfg),
                               site_index=cfg.site_names().index(node), safety=cfg.safety,
                               pace=pace or cfg.run.pace,
                               afap_timeout_s=cfg.timing.afap_timeout_s, log=events.log,
                               nice=cfg.timing.nice, cpus=cfg.timing.cpus, serve_hello=False,
                               link=cfg.link, end_on_master_lost=once)
        from rths.operator import OperatorWatch
        # the operator's STOP (rths console) reaches this supervisor directly
        self.ops = OperatorWatch(scope, run_id, ("stop",), on_stop=self._operator_stop)

    def _operator_stop(self, reason: str) -> None:
        self.events.event("operator_stop", reason)
        self.rt.operator_stop(reason)

    def hello(self) -> bytes:
        return self.rt._hello()

    def state(self) -> str:
        return self.rt.state

    def run(self) -> str:
        return self.rt.serve_forever()

    def stop(self, reason: str) -> None:
        self.rt.stop(reason)

    def close(self) -> None:
        self.rt.publish_status()  # the final state once more before the keys go away
        self.ops.close()
        self.scope.close()
        if self.loop.io is not None:
            st = self.loop.io.stats()
            self.events.event("udp_plant", **st)
            self.loop.io.close()
            if self.plant_stats:
                _write(self.plant_stats, st)


def _probe_plant(cfg: Config, node: str, events: EventLog) -> bool:
    """A lab controller over UDP must answer before the daemon offers itself to a master."""
    site = cfg.sites[node]
    if site.plant.kind != "udp":
        return True
    from protocol.udp_plant import PlantLinkError
    from rths_slave.site_loops import make_loop
    loop = make_loop(cfg, node)
    try:
        loop.io.probe(cfg.timing.handshake_timeout_s)
    except PlantLinkError as exc:
        events.event("plant_error", str(exc))
        return False
    finally:
        loop.io.close()
    events.event("plant_ok", f"lab controller at {loop.io.address} answers")
    return True


def run_slave(node: str, cfg: Config, run_id: str | None, plant_stats: Path | None = None,
              pace: str | None = None, once: bool = False,
              events: EventLog | None = None) -> int:
    """A slave daemon (``rths.daemon``): serves one test after another until SIGINT/SIGTERM
    (exit 0), or one test with ``once`` (exit 0 on its end, 2 on an abort). ``run_id``: serve
    that run only; None: any master's run."""
    from protocol.zenoh_transport import open_network
    from rths.daemon import Daemon, RunLobby

    events = events or EventLog(node)
    if node not in cfg.sites:
        raise ValueError(f"unknown site {node!r}: the config's sites are "
                         f"{', '.join(cfg.site_names())}")
    from rths_slave.kinds import check_emulated_site
    check_emulated_site(cfg, node)  # a clear error, not later
    if not _probe_plant(cfg, node, events):
        return 1
    with open_network(node, cfg.network) as t:
        lobby = RunLobby(t, node, config_hash(cfg), fixed_run=run_id)
        daemon = Daemon(lobby, lambda run: _SlaveSession(node, cfg, run, t.scope(), pace,
                                                         events, plant_stats, once),
                        once=once, log=events.event)

        def stop(sig: str) -> None:
            events.event("signal", signal=sig)
            daemon.stop(f"stopped by {sig}")

        reason = run_with_signals(daemon.serve, stop)
    if once:
        return 0 if reason == "end" else 2
    return 0


def recording_path(out_dir: Path, run_id: str) -> Path:
    """``<out_dir>/<run_id>.mcap``, or ``<run_id>.<n>.mcap`` for the n-th run of the same id;
    the file is claimed (created empty, exclusively) here, so two recorders never share it."""
    from recordings.recorder import claim_path
    path = Path(out_dir) / f"{run_id}.mcap"
    n = 1
    while True:
        try:
            return claim_path(path)
        except FileExistsError:
            path = Path(out_dir) / f"{run_id}.{n}.mcap"
            n += 1


RECEIPT_AFTER_ERROR_S = 10.0  # a recorder whose file failed waits this long for the receipt


class _RecorderSession:
    """One run of the recorder daemon: a Recorder on a scope of the daemon's session, closing
    its file on the master's receipt query (``keys.receipt``: drained, closed, fsynced, then
    answered), or once the master's liveliness is gone and its queue has been empty for a
    moment. An ``end`` Control alone closes nothing."""

    def __init__(self, cfg: Config, run_id: str, scope, out: Path, stats_path: Path | None,
                 events: EventLog, pace: str | None = None, claimed: bool = False) -> None:
        import threading

        from protocol import keys
        from recordings.meta import run_attachments, run_metadata
        from recordings.recorder import Recorder, host_metadata

        self.scope = scope
        self.out = out
        self.stats_path = stats_path
        self.events = events
        # config, run, versions, host; the ground input and the record file as attachments, so
        # the recording needs nothing else (replay, report, info). The pace is the master's:
        # it sends it with its receipt query (``run`` metadata rewritten at the close)
        meta = run_metadata(cfg, run_id, pace or cfg.run.pace)
        meta["host"] = {**host_metadata(), **meta["host"]}
        # `rths info` shows it; a TLS session cannot talk to a plain one, so the recorder's
        # own session tells for the whole test
        meta["run"]["security"] = "tls" if scope.secure else "insecure"
        key_expr = (f"rths/{run_id}/master/**" if cfg.recording.mode == "bundle" else None)
        rec = Recorder(scope, run_id, out, meta, config_hash(cfg), key_expr=key_expr,
                       attachments=run_attachments(cfg), serve_hello=False, claimed=claimed)
        self.rec = rec
        seen = threading.Event()

        def master_alive(key: str, alive: bool) -> None:
            """A master that is gone without its receipt query (killed, lost): drain what is
            queued, close once the queue has been empty for a moment."""
            if alive:
                seen.set()
            elif seen.is_set():
                events.event("master_gone", "master gone (liveliness lost): draining and "
                             "closing the recording")
                rec.stats.end = rec.stats.end or "master gone"
                rec.master_gone()

        scope.watch_liveliness(keys.alive(run_id, "master"), master_alive)

    def hello(self) -> bytes:
        return self.rec._hello()

    def state(self) -> str:
        return "running" if self.rec.stats.messages else "waiting"

    def run(self) -> str:
        from recordings.recorder import write_stats
        stats = self.rec.run()
        if stats.error and not self.rec._receipt:
            # the master noticed the recorder go (its liveliness is withdrawn) and aborts the
            # test; its receipt query then learns why (bounded: a master that never asks)
            self.rec.withdraw_liveliness()
            self.rec.replied.wait(RECEIPT_AFTER_ERROR_S)
        self.rec.wait_replied()
        if self.stats_path:
            write_stats(stats, self.stats_path)
        self.events.event("recording_closed", path=str(self.out), messages=stats.messages,
                          lost=stats.lost, invalid=stats.invalid, end=stats.end,
                          error=stats.error)
        if stats.error:  # the session (and its liveliness) ends: the master aborts the test
            self.events.event("write_error", f"ERROR: {stats.error}; the recording stops here "
                              f"(rths recover {self.out} OUT salvages what was written)")
            return "write error"
        return stats.end

    def stop(self, reason: str) -> None:
        self.rec.stats.end = self.rec.stats.end or reason
        self.rec.stop()

    def close(self) -> None:
        self.scope.close()


def run_recorder(cfg: Config, run_id: str | None, out: Path | None, stats_path: Path | None,
                 out_dir: Path | None = None, once: bool = False,
                 events: EventLog | None = None, pace: str | None = None,
                 claimed: bool = False) -> int:
    """The recorder: one MCAP per run. With ``out`` one run into that file (``once``; it must
    not exist, or be the empty file ``rths run`` claimed for it: ``claimed``); else a daemon
    writing ``<out_dir>/<run id>.mcap`` (``recording_path``) for every run."""
    from protocol.zenoh_transport import open_network
    from rths.daemon import Daemon, RunLobby
    from rths.preflight import check_writable

    events = events or EventLog("recorder")
    if out is not None:
        once = True
        check_writable(out, *([stats_path] if stats_path else []))  # before the handshake
        if not claimed and out.exists():
            from rths.preflight import PreflightError
            raise PreflightError(f"{out}: exists; refusing to overwrite it (choose another "
                                 "--out or remove it)")
    else:
        out_dir = Path(out_dir or cfg.run.out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        check_writable(out_dir / ".rths-write-test")
    try:
        os.nice(10)  # the recorder must never take the CPU from the step loop
    except OSError:
        pass

    def start(run: str) -> _RecorderSession:
        path = out if out is not None else recording_path(out_dir, run)
        stats = stats_path if out is not None else path.with_suffix(".stats.json")
        return _RecorderSession(cfg, run, t.scope(), path, stats, events, pace,
                                claimed=claimed or out is None)

    with open_network("recorder", cfg.network) as t:
        lobby = RunLobby(t, "recorder", config_hash(cfg), fixed_run=run_id)
        daemon = Daemon(lobby, start, once=once, log=events.event)

        def stop(sig: str) -> None:
            events.event("signal", signal=sig)
            daemon.stop(f"signal {sig}")

        reason = run_with_signals(daemon.serve, stop)
    return 1 if once and reason == "write error" else 0


def run_master(cfg: Config, run_id: str, summary_path: Path | None, pace: str | None = None,
               progress: str = "jsonl", need: tuple[str, ...] | None = None,
               events: EventLog | None = None, wait_for_operator: bool = False) -> int:
    """``rths node master``: one test; progress as JSON lines on stdout (``rths run`` reads
    them) or none."""
    code, _ = run_master_test(cfg, run_id, summary_path, pace=pace, need=need,
                              progress=dump_progress_jsonl if progress == "jsonl" else None,
                              events=events, wait_for_operator=wait_for_operator)
    return code


def dump_progress_jsonl(d: dict) -> None:
    """One progress dict as a JSON line on stdout (``rths run`` reads them)."""
    print(json.dumps(d), flush=True)


def run_master_test(cfg: Config, run_id: str, summary_path: Path | None, *,
                    pace: str | None = None, need: tuple[str, ...] | None = None,
                    progress: Callable[[dict], None] | None = None,
                    events: EventLog | None = None,
                    wait_for_operator: bool = False) -> tuple[int, dict]:
    """A master against waiting nodes: says at once which nodes it waits for and when each
    answers, runs the test, returns (exit code, summary). The recorder's hello names its file
    (``summary["recording"]["path"]``, on ``["host"]``). ``wait_for_operator``: after the
    handshake the arm waits for the operator's Arm and the first step for their Start
    (``rths console``); an operator's STOP aborts the test at any time (also without it)."""
    from protocol.zenoh_transport import open_network
    from rths.preflight import check_writable
    from rths_master.core import StepCore
    from rths_master.ground import prepare_ground
    from rths_master.handshake import HandshakeError
    from rths_master.loop import MasterLoop
    from rths_master.summary import build_summary, with_sections

    events = events or EventLog("master")
    if summary_path:
        check_writable(Path(summary_path))  # at once, not after the whole test
    pace = pace or cfg.run.pace
    ag, zg = prepare_ground(cfg)
    core = StepCore(cfg, ag, zg)
    need = tuple(need) if need is not None else (*cfg.site_names(), "recorder")
    def refused(other: dict) -> tuple[int, dict]:
        why = (f"refused: another master of run {run_id!r} is running (pid {other['pid']} "
               f"on {other['host']}); a second test under the same run id would take over "
               "its slaves. Give this test its own --run-id")
        events.event("refused", why, pid=other["pid"], host=other["host"])
        summary = build_summary(cfg, core.rec, pace=pace, status="aborted",
                                abort_reason=why, steps=0, stories=core.stories,
                                run={"run_id": run_id})
        summary["refused"] = {"other_master": other}
        _write(summary_path, summary)
        return 2, summary

    with open_network("master", cfg.network) as t:
        other = other_master(t, run_id)
        if other is not None:  # before our own hello and liveliness token exist
            return refused(other)
        loop = MasterLoop(cfg, core, t, run_id, config_hash(cfg), pace=pace, progress=progress)
        if cfg.link.coupling == "delay_tolerant" and pace != "realtime":
            events.event("coupling", "link.coupling = delay_tolerant needs a clock: this "
                         f"{pace} run is lockstep (every step waits for every feedback)",
                         coupling="lockstep", configured="delay_tolerant")
        events.event("waiting_for", f"run {run_id}: waiting for {', '.join(need)}",
                     run=run_id, nodes=list(need))
        t0 = time.monotonic()

        def on_hello(what: str, node: str, h: dict) -> None:
            if what == "answered":
                events.event("answered", f"{node} answered (pid {h['pid']} on {h['host']}) "
                             f"after {time.monotonic() - t0:.2f} s", node=node, pid=h["pid"],
                             host=h["host"])
            else:
                events.event("busy", f"{node} is busy with another test; waiting", node=node,
                             info=h["info"])

        interrupted: list[str] = []  # a signal during the handshake, or before the run

        def stop_handshake(sig: str) -> None:
            interrupted.append(_signal_reason(sig))

        # from the handshake to the run's end no signal is unheard: between the phases that
        # run_with_signals covers (after the handshake: a Ctrl-C there once ended the master
        # without a summary) it is noted, and the run stops before its first step
        with signals_noted(stop_handshake):
            try:
                # the handshake, too, answers Ctrl-C with a summary, not a traceback
                hellos = run_with_signals(
                    lambda: loop.handshake(
                        need, on_event=on_hello,
                        cancelled=lambda: interrupted[0] if interrupted else None),
                    stop_handshake)
            except HandshakeError as exc:
                from rths_master.handshake import HandshakeCancelled
                why = (str(exc) if isinstance(exc, HandshakeCancelled)
                       else f"handshake failed: {exc}")
                events.event("handshake_failed", why)
                summary = build_summary(cfg, core.rec, pace=pace, status="aborted",
                                        abort_reason=why, steps=0, rtt_ns=loop.rtt,
                                        stories=core.stories, run={"run_id": run_id})
                _write(summary_path, summary)
                loop.close()
                return 2, summary
            # asked again before the arm: a session still opening its links (a loaded machine)
            # can miss the other master's hello above; now that the nodes answered, its links
            # are up (once: this query's own answer comes at once, no retry's 0.2 s per start)
            other = other_master(t, run_id, tries=1)
            if other is not None:
                loop.close()
                return refused(other)
            events.event("handshake_ok", f"handshake ok with {', '.join(sorted(hellos))}; running "
                         f"{core.n_steps} steps at dt = {cfg.run.dt_s * 1e3:g} ms, pace {pace}",
                         steps=core.n_steps, pace=pace)
            link_sizing = None
            if cfg.link.coupling == "delay_tolerant" and pace == "realtime":
                # the link measured before the arm: a sizing shorter than it is said at once
                from rths_master.link_probe import measure_rtt, sizing_report
                link_sizing = sizing_report(cfg, measure_rtt(t, run_id, cfg.site_names()))
                for site, rep in link_sizing.items():
                    events.event("link_sizing", rep.get("hint") or (
                        f"{site}: the measured link (round trip {rep['rtt_min_ms']:.1f}–"
                        f"{rep['rtt_max_ms']:.1f} ms) is within its sizing"), site=site,
                        proposed=rep["proposed"], undersized="hint" in rep)

            def stop(sig: str) -> None:
                loop.request_stop(_signal_reason(sig))

            from rths.operator import OperatorWatch

            def operator_stop(reason: str) -> None:
                events.event("operator_stop", reason)
                loop.request_stop(reason)

            ops = OperatorWatch(t, run_id, ("arm", "start", "stop") if wait_for_operator
                                else ("stop",), on_stop=operator_stop)

            def operator(action: str, what: str) -> None:
                events.event("waiting_for_operator", f"waiting for the operator's {what} "
                             f"(rths console)", action=action)
                d = ops.wait_for(action, cancelled=lambda: loop.stop_reason is not None)
                if d is not None:
                    events.event(f"operator_{action}", f"{action} by {d['who']} at {d['where']}",
                                 who=d["who"], where=d["where"])

            def run() -> object:
                if interrupted:  # a signal between the handshake and here: stop at once
                    loop.request_stop(interrupted[0])
                if wait_for_operator:
                    operator("arm", "Arm")
                    loop.before_start = lambda: operator("start", "Start")
                return loop.run()

            try:
                res = run_with_signals(run, stop)
            finally:
                ops.close()
        summary = build_summary(cfg, core.rec, pace=pace, status=res.status,
                                abort_reason=res.abort_reason, steps=res.steps,
                                rtt_ns=loop.rtt, misses=sum(res.misses), wall_s=res.wall_s,
                                stories=core.stories,
                                amd_limit_tripped_step=res.amd_limit_tripped_step,
                                **loop.summary_sections(res, run_id))
        if core.monitors is not None:  # issue 21: the verdict (rths_master.quality)
            link_sites = (summary.get("link") or {}).get("sites") or {}
            if link_sites:  # the delay-tolerant coupling: its feedback age, skipped steps
                t = core.monitors.timing
                t.age_max_ns = int(max(f.get("age_max_ms", 0) for f in link_sites.values())
                                   * 1e6)
                core.monitors.set_skipped({n: int(f.get("skipped", 0) or 0)
                                           for n, f in link_sites.items()})
            with_sections(summary, verdict=core.monitors.section(res.status))
        if link_sizing is not None:
            summary["link_sizing"] = link_sizing
        rec_hello = hellos.get("recorder")
        if rec_hello:  # within the session: the receipt query needs it
            from rths_master.handshake import hello_info
            from rths_master.summary import apply_recording, missing_text
            summary["recording"] = {"path": hello_info(rec_hello["info"]).get("path"),
                                    "host": rec_hello["host"]}
            timeout_s = cfg.recording.confirm_timeout_s
            if "recorder" in loop.dead:  # it failed mid-test: it can only say why
                timeout_s = min(timeout_s, DEAD_RECORDER_RECEIPT_S)
            events.event("waiting_for_recorder", f"waiting for the recorder to confirm the "
                         f"recording (up to {timeout_s:g} s)", timeout_s=timeout_s)
            if progress is not None:
                progress({"waiting": "recorder", "timeout_s": timeout_s, "step": res.steps,
                          "steps": core.n_steps})
            rec = loop.confirm_recording(res.sent, summary, timeout_s)
            apply_recording(summary, rec, cfg.recording.required)
            if rec["confirmed"]:
                events.event("recording_confirmed", f"recording confirmed after "
                             f"{rec['confirm_wait_s']:.2f} s: {rec['messages']} messages, "
                             "none missing", messages=rec["messages"])
            else:
                events.event("recording_incomplete", "recording not confirmed: " + "; ".join(
                    x for x in (rec.get("error"),
                                rec["missing"] and missing_text(rec["missing"])) if x),
                             missing=rec["missing"], error=rec.get("error", ""))
        loop.close()
    _write(summary_path, summary)
    trips = "; ".join(t["text"] for t in summary.get("limit_trips") or [])
    events.event("test_end", f"{summary['status']}" + (
        f": {summary['abort_reason']}" if summary.get("abort_reason") else "")
                 + (f" — {trips}" if trips else "")
                 + (f"; verdict {verdict['verdict']}" + (f" ({verdict['reason']})" if verdict[
                     "worst"] else "") if (verdict := summary.get("verdict")) else ""),
                 status=summary["status"], steps=res.steps,
                 verdict=(summary.get("verdict") or {}).get("verdict"))
    from rths.verdict import exit_code
    return exit_code(summary), summary


def other_master(t, run_id: str, timeout_s: float = 1.0, tries: int = 2) -> dict | None:
    """The hello (pid, host, ...) of a master of ``run_id`` already answering on ``t``, or
    None; this process's own hello (served once its loop exists) is not another master's.
    Asked ``tries`` times (the session's links to its peers may still be opening)."""
    from protocol import keys
    from protocol.codec import DecodeError, decode, to_model
    from protocol.messages import Hello
    me = (os.getpid(), socket.gethostname())
    for i in range(tries):
        # every answer, unconsolidated: two masters answer on the same key, and a query's
        # default consolidation may keep this one's only
        for _key, payload, _zid, _dt in t.query_from(keys.hello(run_id, "master"), timeout_s):
            try:
                h = to_model(decode(payload, expect=Hello.TYPE_ID))
            except DecodeError:
                continue
            if h.node == "master" and (h.pid, h.host) != me:
                return h.model_dump()
        if i + 1 < tries:
            time.sleep(0.2)
    return None


def _signal_reason(sig: str) -> str:
    """The abort reason of a master stopped by signal ``sig``."""
    return "interrupted by the user (Ctrl-C, SIGINT)" if sig == "SIGINT" else f"stopped by {sig}"


DEAD_RECORDER_RECEIPT_S = 3.0  # master: how long to ask a recorder that went for its reason


def _write(path: Path | None, summary: dict) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(summary, indent=2))
