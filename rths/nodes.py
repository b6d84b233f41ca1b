"""Entry points of the four node processes (master, actuator, table, recorder).

Each opens its own Zenoh session (peer mode, listens on its endpoint, connects to the
others, multicast scouting off), runs, closes the session, and exits with 0 on a completed
run, 2 on an aborted one, 1 on an error (the message says what and where).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from rths.config import Config, config_hash
from rths.process import run_with_signals


def _log(node: str, msg: str) -> None:
    print(f"[{node}] {msg}", file=sys.stderr, flush=True)


LOOPBACK_HOSTS = ("localhost", "::1", "[::1]")


def insecure_listen(cfg: Config, node: str) -> str | None:
    """Why ``node`` must not listen as configured (``None`` = fine): a non-loopback endpoint
    without ``network.security.tls_dir`` lets anyone who reaches the port move the slaves."""
    if cfg.network.security.tls_dir:
        return None
    ep = cfg.network.endpoints.get(node, "")
    proto, _, rest = ep.partition("/")
    host = rest.split("#")[0].rsplit(":", 1)[0]
    if proto.startswith("unix") or host.startswith("127.") or host in LOOPBACK_HOSTS:
        return None
    return (f"{node} would listen on {ep} without TLS: anyone who can reach that port could "
            "read the test and send targets or controls. Set [network.security] tls_dir "
            "(see `rths certs init`), listen on 127.0.0.1, or pass --insecure on an isolated "
            "network")


def run_slave(node: str, cfg: Config, run_id: str, plant_stats: Path | None = None,
              pace: str | None = None) -> int:
    from protocol.zenoh_transport import open_node
    from rths.site_loops import make_loop
    from rths.slave_runtime import SlaveRuntime

    if node not in cfg.sites:
        raise ValueError(f"unknown site {node!r}: the config's sites are "
                         f"{', '.join(cfg.site_names())}")
    loop = make_loop(cfg, node)
    if loop.io is not None:  # a lab controller over UDP: it must answer before the test
        from rths.udp_plant import PlantLinkError
        try:
            loop.io.probe(cfg.timing.handshake_timeout_s)
        except PlantLinkError as exc:
            _log(node, str(exc))
            return 1
        _log(node, f"lab controller at {loop.io.address} answers")
    with open_node(node, cfg.network.endpoints, cfg.network.security) as t:
        rt = SlaveRuntime(node, run_id, loop, t, config_hash(cfg),
                          site_index=cfg.site_names().index(node), safety=cfg.safety,
                          pace=pace or cfg.run.pace, afap_timeout_s=cfg.timing.afap_timeout_s,
                          nice=cfg.timing.nice, cpus=cfg.timing.cpus)

        def stop(sig: str) -> None:
            _log(node, f"{sig}: stopping")
            rt.stop(f"stopped by {sig}")

        reason = run_with_signals(rt.serve_forever, stop)
    if loop.io is not None:
        st = loop.io.stats()
        _log(node, f"udp plant {json.dumps(st)}")
        loop.io.close()
        if plant_stats:
            _write(plant_stats, st)
    return 0 if reason == "end" else 2


MASTER_GONE_GRACE_S = 0.5  # recorder: drain this long after the master's liveliness is lost


def run_recorder(cfg: Config, run_id: str, out: Path, stats_path: Path | None,
                 pace: str | None = None) -> int:
    import threading

    from protocol import keys
    from protocol.zenoh_transport import open_node
    from recordings.meta import run_attachments, run_metadata
    from recordings.recorder import Recorder, host_metadata, write_stats
    from rths.preflight import check_writable

    check_writable(out, *([stats_path] if stats_path else []))  # before the handshake, not after
    try:
        os.nice(10)  # the recorder must never take the CPU from the step loop (DESIGN.md 4)
    except OSError:
        pass
    # config, run, versions, host; the ground input and the record file as attachments, so
    # the recording needs nothing else (replay, report, info)
    meta = run_metadata(cfg, run_id, pace or cfg.run.pace)
    meta["host"] = {**host_metadata(), **meta["host"]}
    attachments = run_attachments(cfg)
    with open_node("recorder", cfg.network.endpoints, cfg.network.security) as t:
        key_expr = (f"rths/{run_id}/master/**" if cfg.recording.mode == "bundle" else None)
        rec = Recorder(t, run_id, out, meta, config_hash(cfg), key_expr=key_expr,
                       attachments=attachments)
        seen = threading.Event()

        def master_alive(key: str, alive: bool) -> None:
            """A master that is gone without its end/abort (killed, lost): close the file after
            a moment for what is still in flight."""
            if alive:
                seen.set()
            elif seen.is_set() and not rec.stats.end:
                def gone() -> None:
                    if not rec.stats.end:
                        _log("recorder", "master gone (liveliness lost): closing the recording")
                        rec.stats.end = "master gone"
                        rec.stop()
                threading.Timer(MASTER_GONE_GRACE_S, gone).start()

        t.watch_liveliness(keys.alive(run_id, "master"), master_alive)

        def stop(sig: str) -> None:
            rec.stats.end = f"signal {sig}"
            rec.stop()

        stats = run_with_signals(rec.run, stop)
    if stats_path:
        write_stats(stats, stats_path)
    _log("recorder", f"{stats.messages} messages, {stats.lost} lost, {stats.invalid} invalid "
         f"-> {out} ({stats.end})")
    return 0


def run_master(cfg: Config, run_id: str, summary_path: Path | None, pace: str | None = None,
               progress: str = "jsonl", need: tuple[str, ...] | None = None) -> int:
    from protocol.zenoh_transport import open_node
    from rths.preflight import check_writable
    from rths_master.core import StepCore
    from rths_master.ground import prepare_ground
    from rths_master.loop import HandshakeError, MasterLoop, dump_progress_jsonl
    from rths_master.summary import build_summary

    if summary_path:
        check_writable(Path(summary_path))  # at once, not after the whole test
    pace = pace or cfg.run.pace
    ag, zg = prepare_ground(cfg)
    core = StepCore(cfg, ag, zg)
    with open_node("master", cfg.network.endpoints, cfg.network.security) as t:
        loop = MasterLoop(cfg, core, t, run_id, config_hash(cfg), pace=pace,
                          progress=dump_progress_jsonl if progress == "jsonl" else None)
        try:
            hellos = loop.handshake(need)
        except HandshakeError as exc:
            _log("master", f"handshake failed: {exc}")
            summary = build_summary(cfg, pace, "aborted", f"handshake failed: {exc}", 0,
                                    core.rec, loop.rtt, 0, 0.0, core.stories)
            _write(summary_path, summary)
            return 2
        _log("master", f"handshake ok with {', '.join(sorted(hellos))}; running {core.n_steps} "
             f"steps at dt = {cfg.run.dt_s * 1e3:g} ms, pace {pace}")

        def stop(sig: str) -> None:
            loop.stop_reason = f"stopped by {sig}"

        res = run_with_signals(loop.run, stop)
        loop.close()
    summary = build_summary(cfg, pace, res.status, res.abort_reason, res.steps, core.rec,
                            loop.rtt, sum(res.misses), res.wall_s, core.stories)
    summary["latency"].update(loop.latency_section(res.steps))
    summary["latency"]["os_scheduling"] = res.os_scheduling
    summary["amd_limit_tripped_step"] = res.amd_limit_tripped_step
    summary["latency"]["late_feedback"] = int(sum(res.late))
    summary["latency"]["overruns"] = res.overruns
    summary["rejected_messages"] = res.rejected
    summary["abort_acks"] = loop.abort_acks
    summary["dead_nodes"] = sorted(loop.dead)
    _write(summary_path, summary)
    if res.abort_reason:
        _log("master", f"ABORTED: {res.abort_reason}")
    return 0 if res.status == "completed" else 2


def _write(path: Path | None, summary: dict) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(summary, indent=2))
