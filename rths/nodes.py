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


def run_slave(node: str, cfg: Config, run_id: str) -> int:
    from protocol.zenoh_transport import open_node
    from rths.slave_runtime import SlaveRuntime

    if node == "actuator":
        from rths_slave_actuator.loop import ActuatorLoop
        loop = ActuatorLoop(cfg.actuator, cfg.run.dt_s, seed=cfg.run.seed)
    elif node == "table":
        from rths_slave_table.loop import TableLoop
        loop = TableLoop(cfg.table, cfg.run.dt_s, seed=cfg.run.seed + 100)
    else:
        raise ValueError(f"unknown slave {node!r}")
    with open_node(node, cfg.network.endpoints) as t:
        rt = SlaveRuntime(node, run_id, loop, t, config_hash(cfg),
                          watchdog_s=max(5.0, 2 * cfg.timing.afap_timeout_s),
                          nice=cfg.timing.nice, cpus=cfg.timing.cpus)

        def stop(sig: str) -> None:
            _log(node, f"{sig}: stopping")
            rt.chan.close()

        reason = run_with_signals(rt.serve_forever, stop)
    return 0 if reason == "end" else 2


def run_recorder(cfg: Config, run_id: str, out: Path, stats_path: Path | None,
                 pace: str | None = None) -> int:
    from protocol.zenoh_transport import open_node
    from recordings.meta import run_attachments, run_metadata
    from recordings.recorder import Recorder, host_metadata, write_stats

    try:
        os.nice(10)  # the recorder must never take the CPU from the step loop (DESIGN.md 4)
    except OSError:
        pass
    # config, run, versions, host; the ground input and the record file as attachments, so
    # the recording needs nothing else (replay, report, info)
    meta = run_metadata(cfg, run_id, pace or cfg.run.pace)
    meta["host"] = {**host_metadata(), **meta["host"]}
    attachments = run_attachments(cfg)
    with open_node("recorder", cfg.network.endpoints) as t:
        key_expr = (f"rths/{run_id}/master/**" if cfg.recording.mode == "bundle" else None)
        rec = Recorder(t, run_id, out, meta, config_hash(cfg), key_expr=key_expr,
                       attachments=attachments)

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
               progress: str = "jsonl", need: tuple[str, ...] = ("actuator", "table",
                                                                 "recorder")) -> int:
    from protocol.zenoh_transport import open_node
    from rths_master.ground import prepare_ground
    from rths_master.loop import HandshakeError, MasterLoop, dump_progress_jsonl
    from rths_master.model import MasterModel
    from rths_master.summary import build_summary

    pace = pace or cfg.run.pace
    ag, zg = prepare_ground(cfg)
    model = MasterModel(cfg, ag, zg)
    with open_node("master", cfg.network.endpoints) as t:
        loop = MasterLoop(cfg, model, t, run_id, config_hash(cfg), pace=pace,
                          progress=dump_progress_jsonl if progress == "jsonl" else None)
        try:
            hellos = loop.handshake(need)
        except HandshakeError as exc:
            _log("master", f"handshake failed: {exc}")
            summary = build_summary(cfg, pace, "aborted", f"handshake failed: {exc}", 0,
                                    loop.rec, loop.rtt, 0, 0.0)
            _write(summary_path, summary)
            return 2
        _log("master", f"handshake ok with {', '.join(sorted(hellos))}; running {model.n_steps} "
             f"steps at dt = {cfg.run.dt_s * 1e3:g} ms, pace {pace}")
        def stop(sig: str) -> None:
            loop.stop_reason = f"stopped by {sig}"

        res = run_with_signals(loop.run, stop)
        loop.close()
    summary = build_summary(cfg, pace, res.status, res.abort_reason, res.steps, loop.rec,
                            loop.rtt, sum(res.misses), res.wall_s)
    summary["latency"].update(loop.latency_section(res.steps))
    summary["latency"]["os_scheduling"] = res.os_scheduling
    summary["amd_limit_tripped_step"] = res.amd_limit_tripped_step
    summary["latency"]["late_feedback"] = int(sum(res.late))
    summary["latency"]["overruns"] = res.overruns
    summary["rejected_messages"] = res.rejected
    _write(summary_path, summary)
    if res.abort_reason:
        _log("master", f"ABORTED: {res.abort_reason}")
    return 0 if res.status == "completed" else 2


def _write(path: Path | None, summary: dict) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(summary, indent=2))
