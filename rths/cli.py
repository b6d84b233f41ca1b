"""The ``rths`` command line.

    rths run CONFIG [--pace afap|realtime] [--out FILE.mcap] [--summary FILE.json] [--set k=v]
    rths simulate CONFIG [--out FILE.mcap] [--summary FILE.json] [--set k=v]
    rths config show CONFIG [--set k=v] | rths config schema
    rths node master|recorder|SITE CONFIG [--run-id ID] [--once] ...   (a node daemon)
    rths master CONFIG [--run-id ID] [--pace ...]   (a test against waiting node daemons)
    rths router --listen tcp/0.0.0.0:7447 [--insecure]   (a Zenoh router between labs)
    rths status NODE CONFIG [--connect EP]   (a node's state; exit 0 if it answers)
    rths identify CONFIG [--slave actuator|table] [--json F] | rths delay CONFIG [--json F]
    rths modal CONFIG [--json F]   (periods, mode shapes, damping ratios of the model)
    rths latency --serve --listen EP --name NODE | rths latency --connect EP ... [--rate HZ]
    rths controller-emulator SITE CONFIG --listen udp/HOST:PORT [--drop P ...]   (a lab)
    rths info FILE.mcap | rths recover IN OUT | rths export IN OUT | rths replay FILE.mcap

Exit codes: 0 completed, 2 aborted (the summary says why), 1 error (bad config, bad file).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rths.config import Config, ConfigError, config_hash, config_schema, load_config


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", nargs="?", help="TOML/JSON config (default: built-in defaults)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set ground_motion.scale=0.5")
    p.add_argument("--records", metavar="DIR",
                   help="folder of ground-motion records (or env RTHS_RECORDS)")


def _load(args: argparse.Namespace) -> Config:
    sets = list(args.sets)
    if getattr(args, "records", None):
        sets.append(f"ground_motion.records_dir={json.dumps(args.records)}")
    return load_config(args.config, sets)


def _print_summary(s: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    c = Console(stderr=True)
    t = Table(title=f"rths {s.get('pace', '')} — {s.get('case', '')}: {s.get('status')}",
              show_header=True)
    t.add_column("quantity")
    t.add_column("value", justify="right")
    t.add_row("steps", f"{s.get('steps', 0)} x {s.get('dt_s', 0) * 1e3:g} ms")
    if s.get("abort_reason"):
        t.add_row("abort reason", str(s["abort_reason"]))
    if "peak_drift_m" in s:
        t.add_row("peak drift", f"{s['peak_drift_m'] * 1e3:.2f} mm")
        t.add_row("peak abs. floor accel.", f"{s['peak_abs_floor_accel_mps2']:.3f} m/s²")
        t.add_row("peak specimen force", f"{s.get('peak_specimen_force_n', 0) / 1e3:.1f} kN")
        t.add_row("peak AMD stroke", f"{s.get('peak_amd_stroke_m', 0) * 1e3:.1f} mm")
    for slave, tr in s.get("tracking", {}).items():
        t.add_row(f"{slave} J1 / J2 / J3",
                  f"{tr['J1_mm']:.4f} mm / {tr['J2']:.4f} / {tr['J3']:.5f}")
        t.add_row(f"{slave} delay", f"{tr['delay_s'] * 1e3:.1f} ms")
    lat = s.get("latency", {})
    if lat and s.get("pace") != "simulate":
        t.add_row("RTT p50 / p99 / p99.9 / max",
                  f"{lat['rtt_p50_ms']:.3f} / {lat['rtt_p99_ms']:.3f} / "
                  f"{lat['rtt_p999_ms']:.3f} / {lat['rtt_max_ms']:.3f} ms")
        t.add_row("deadline misses", str(lat["deadline_misses"]))
    r = s.get("recording", {})
    if r and "messages" in r:
        t.add_row("recording", f"{r.get('path')} ({r.get('messages')} msgs, "
                               f"{r.get('lost')} lost)")
    elif r:
        t.add_row("recording", f"{r.get('path')} (on {r.get('host')})")
    if "wall_s" in s:
        t.add_row("wall time", f"{s['wall_s']:.1f} s ({s.get('realtime_factor', 0):.2f}x "
                               f"real time)")
    c.print(t)


def cmd_run(args: argparse.Namespace) -> int:
    from rths.orchestrate import run_distributed

    cfg = _load(args)
    from rths.orchestrate import udp_sites
    emus = {site: [] for site in (udp_sites(cfg) if args.controller_emulators else [])}
    code, summary = run_distributed(cfg, pace=args.pace, out=args.out, summary=args.summary,
                                    ports=args.ports, quiet=args.quiet,
                                    controller_emulators=emus)
    _print_summary(summary)
    if not args.no_report and summary.get("steps", 0) > 10:
        from recordings.report import make_report
        try:
            figs = make_report(Path(summary["recording"]["path"]))
            print("figures: " + ", ".join(str(f) for f in figs), file=sys.stderr)
        except Exception as exc:  # a report must never hide the run's result
            print(f"rths: no figures: {exc}", file=sys.stderr)
    print(f"summary: {summary.get('run_dir')}/summary.json" if not args.summary
          else f"summary: {args.summary}", file=sys.stderr)
    return code


def cmd_simulate(args: argparse.Namespace) -> int:
    from rths.orchestrate import new_run_id, plan_paths
    from rths.simulate import simulate

    cfg = _load(args)
    run_id = new_run_id(cfg.run.name + "-sim")
    paths = plan_paths(cfg, run_id, args.out, args.summary)
    paths.mcap.parent.mkdir(parents=True, exist_ok=True)
    summary, _ = simulate(cfg, paths.mcap, run_id)
    paths.summary.parent.mkdir(parents=True, exist_ok=True)
    paths.summary.write_text(json.dumps(summary, indent=2))
    _print_summary(summary)
    print(f"summary: {paths.summary}", file=sys.stderr)
    return 0 if summary["status"] == "completed" else 2


def cmd_config(args: argparse.Namespace) -> int:
    if args.what == "schema":
        print(json.dumps(config_schema(), indent=2))
        return 0
    cfg = _load(args)
    print(json.dumps(cfg.model_dump(mode="json"), indent=2))
    print(f"# config hash {config_hash(cfg)}", file=sys.stderr)
    return 0


def cmd_node(args: argparse.Namespace) -> int:
    from rths import nodes
    from rths.process import die_with_parent

    die_with_parent()  # a child of `rths run` never outlives it

    cfg = _load(args)
    for item in args.endpoint:
        node, _, ep = item.partition("=")
        eps = dict(cfg.network.endpoints)
        eps[node] = ep
        cfg = cfg.model_copy(update={"network": cfg.network.model_copy(update={"endpoints": eps})})
    from rths.events import EventLog
    events = EventLog(args.role, args.log_format)
    if args.role not in ("master", "recorder"):
        if args.role not in cfg.sites:
            raise ConfigError(f"node {args.role!r}: not a site of this config (sites: "
                              f"{', '.join(cfg.site_names())}; or master, recorder)")
        return nodes.run_slave(args.role, cfg, args.run_id,
                               Path(args.plant_stats) if args.plant_stats else None,
                               pace=args.pace, once=args.once, events=events)
    if args.role == "recorder":
        out = Path(args.out) if args.out else None
        if out is None and args.once and args.run_id:  # today's one-shot layout
            out = Path(cfg.run.out_dir) / args.run_id / "recording.mcap"
        return nodes.run_recorder(cfg, args.run_id, out, Path(args.stats) if args.stats else None,
                                  out_dir=Path(args.out_dir) if args.out_dir else None,
                                  once=args.once, events=events)
    if args.progress == "bar":
        return _master_with_display(cfg, args, events)
    need = tuple(n for n in (*cfg.site_names(), "recorder") if n not in args.without)
    return nodes.run_master(cfg, args.run_id or _new_run_id(cfg),
                            Path(args.summary) if args.summary else None,
                            pace=args.pace, progress=args.progress, need=need, events=events)


def _new_run_id(cfg: Config) -> str:
    from rths.orchestrate import new_run_id
    return new_run_id(cfg.run.name)


def _master_with_display(cfg: Config, args: argparse.Namespace, events) -> int:
    """A master against waiting daemons, shown as ``rths run`` shows a test: progress bar,
    summary table, figures (when the recording is on this machine)."""
    from rths import nodes
    from rths.orchestrate import Progress
    from rths_master.ground import prepare_ground

    run_id = args.run_id or _new_run_id(cfg)
    summary_path = Path(args.summary) if args.summary else None
    need = tuple(n for n in (*cfg.site_names(), "recorder") if n not in args.without)
    prog = Progress(len(prepare_ground(cfg)[0]) - 1)
    try:
        code, summary = nodes.run_master_test(cfg, run_id, summary_path, pace=args.pace,
                                              need=need, progress=prog.update, events=events)
    finally:
        prog.stop()
    _print_summary(summary)
    rec = summary.get("recording") or {}
    if not args.no_report and summary.get("steps", 0) > 10 and rec.get("path"):
        _report_when_closed(Path(rec["path"]), rec.get("host"))
    if summary_path:
        print(f"summary: {summary_path}", file=sys.stderr)
    return code


def _report_when_closed(mcap: Path, host: str | None, wait_s: float = 10.0) -> None:
    """Figures of the recording once the recorder has closed it (its statistics file, or a
    readable summary section, appears); skipped when the recorder is on another machine."""
    import socket
    import time

    from recordings.report import make_report
    if host and host != socket.gethostname() or not mcap.parent.exists():
        print(f"figures: the recording is on {host}: rths report {mcap} there",
              file=sys.stderr)
        return
    t_end = time.monotonic() + wait_s
    while True:
        try:
            figs = make_report(mcap)
            print("figures: " + ", ".join(str(f) for f in figs), file=sys.stderr)
            return
        except Exception as exc:  # still being closed, or unreadable: the run's result stands
            if time.monotonic() > t_end:
                print(f"rths: no figures: {exc}", file=sys.stderr)
                return
            time.sleep(0.3)


def cmd_master(args: argparse.Namespace) -> int:
    args.role = "master"
    args.endpoint = getattr(args, "endpoint", [])
    args.progress = "bar"
    return cmd_node(args)


def cmd_router(args: argparse.Namespace) -> int:
    from rths.router import run_router
    return run_router(args.listen, args.connect, insecure=args.insecure,
                      log_format=args.log_format)


def cmd_status(args: argparse.Namespace) -> int:
    from rths.node_status import query_status
    cfg = _load(args)
    return query_status(cfg, args.node, run_id=args.run_id, connect=args.connect,
                        timeout_s=args.timeout, as_json=args.json)


def cmd_info(args: argparse.Namespace) -> int:
    from recordings.mcap_io import format_info, info
    print(format_info(info(Path(args.file))))
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    from recordings.recover import recover
    rep = recover(Path(args.src), Path(args.dst))
    print(f"recovered {rep.messages_recovered} messages ({rep.chunks_ok} chunks ok, "
          f"{rep.chunks_bad} bad, truncated: {rep.truncated}) -> {args.dst}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from recordings.decode import decode_for_export
    from recordings.export import export_json
    n = export_json(Path(args.src), Path(args.dst), decode_for_export)
    print(f"exported {n} messages as JSON -> {args.dst}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from recordings.report import make_report
    for f in make_report(Path(args.file), Path(args.out) if args.out else None):
        print(f)
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from recordings.replay import replay
    rep = replay(Path(args.file), args.records)
    ok = rep.mismatches == 0
    print(f"replayed {rep.steps} steps: "
          + ("states identical to the recording (bit for bit)" if ok else
             f"{rep.mismatches} steps differ, first at step {rep.first_mismatch}, max |dx| "
             f"{rep.max_abs_diff_m:.3e} m"))
    return 0 if ok else 2


def _log_format(p: argparse.ArgumentParser) -> None:
    p.add_argument("--log-format", choices=("text", "json"), default="text",
                   help="stderr: one line per event, text or JSON (ts, node, event, fields)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="rths", description="Real-time hybrid simulation runtime")
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("run", help="run a test: recorder, master and both slaves as processes")
    _common(p)
    p.add_argument("--pace", choices=("afap", "realtime"))
    p.add_argument("--out", type=Path, help="MCAP recording path")
    p.add_argument("--summary", type=Path, help="summary JSON path")
    p.add_argument("--ports", choices=("auto", "config"), default="auto",
                   help="auto: free loopback ports; config: the endpoints in the config")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--no-report", action="store_true", help="skip the figures")
    p.add_argument("--controller-emulators", action="store_true",
                   help="start an `rths controller-emulator` for every site with plant.kind = "
                        "udp (a rehearsal of the lab link)")
    p.set_defaults(fn=cmd_run)

    p = sub.add_parser("simulate", help="pure numerical simulation (ideal actuators)")
    _common(p)
    p.add_argument("--out", type=Path)
    p.add_argument("--summary", type=Path)
    p.set_defaults(fn=cmd_simulate)

    p = sub.add_parser("config", help="show the resolved config or the JSON schema")
    p.add_argument("what", choices=("show", "schema"))
    _common(p)
    p.set_defaults(fn=cmd_config)

    p = sub.add_parser("node", help="run one node of a test (for separate machines)")
    p.add_argument("role", metavar="NODE",
                   help="master, recorder, or a site name of the config (actuator, table, ...)")
    _common(p)
    p.add_argument("--run-id", help="slaves, recorder: serve this run only (default: any "
                   "master's run); master: the run's id (default: a new one)")
    p.add_argument("--once", action="store_true",
                   help="slaves, recorder: end after one test (default: stay up and serve the "
                        "next master)")
    p.add_argument("--endpoint", action="append", default=[], metavar="NODE=ENDPOINT",
                   help="override one node's endpoint, e.g. actuator=tcp/10.0.0.2:7448")
    p.add_argument("--pace", choices=("afap", "realtime"))
    p.add_argument("--summary", help="master: summary JSON path")
    p.add_argument("--progress", choices=("jsonl", "none", "bar"), default="none",
                   help="master: JSON lines on stdout, none, or the bar + table of rths run")
    p.add_argument("--no-report", action="store_true", help="master with --progress bar: no "
                   "figures")
    p.add_argument("--without", action="append", default=[], choices=("recorder",),
                   help="master: do not wait for this node")
    p.add_argument("--out", help="recorder: one test into this MCAP (implies --once)")
    p.add_argument("--out-dir", help="recorder daemon: one <run id>.mcap per test here "
                   "(default: run.out_dir)")
    p.add_argument("--stats", help="recorder: statistics JSON path")
    p.add_argument("--plant-stats", help="slave with plant.kind = udp: link statistics JSON path")
    _log_format(p)
    p.set_defaults(fn=cmd_node)

    p = sub.add_parser("master", help="run one test against waiting node daemons: progress, "
                                      "summary table and figures as rths run")
    _common(p)
    p.add_argument("--run-id", help="the run's id (default: <run.name>-<time>-<pid>)")
    p.add_argument("--pace", choices=("afap", "realtime"))
    p.add_argument("--summary", help="summary JSON path")
    p.add_argument("--without", action="append", default=[], choices=("recorder",),
                   help="do not wait for this node")
    p.add_argument("--no-report", action="store_true", help="skip the figures")
    _log_format(p)
    p.set_defaults(fn=cmd_master)

    p = sub.add_parser("router", help="a Zenoh router between labs (nodes in client mode)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="e.g. tcp/0.0.0.0:7447 (repeatable)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="another router to link with (repeatable)")
    p.add_argument("--insecure", action="store_true",
                   help="accept listening on a non-loopback address without TLS")
    _log_format(p)
    p.set_defaults(fn=cmd_router)

    p = sub.add_parser("status", help="a node's state (waiting, armed, running, safe, busy); "
                                      "exit 0 if it answers (container healthchecks)")
    p.add_argument("node", help="a site name, recorder or master")
    _common(p)
    p.add_argument("--run-id", help="ask within this run (default: any)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="where to ask (default: the config's routers, or the node's endpoint)")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the answer")
    p.add_argument("--json", action="store_true", help="print the answer as JSON")
    p.set_defaults(fn=cmd_status)

    from rths.delay_test import add_delay_parser
    from rths.identify import add_identify_parser
    from rths.latency import add_latency_parser
    from rths.modal_report import add_modal_parser
    add_identify_parser(sub)
    add_delay_parser(sub)
    add_latency_parser(sub)
    add_modal_parser(sub)
    from rths.controller_emulator import add_controller_emulator_parser
    add_controller_emulator_parser(sub)

    p = sub.add_parser("info", help="describe an MCAP recording")
    p.add_argument("file")
    p.set_defaults(fn=cmd_info)
    p = sub.add_parser("recover", help="salvage a truncated or damaged recording")
    p.add_argument("src")
    p.add_argument("dst")
    p.set_defaults(fn=cmd_recover)
    p = sub.add_parser("report", help="figures of a recording (response, tracking, "
                                      "hysteresis loops, latency)")
    p.add_argument("file")
    p.add_argument("--out", help="folder for the PNGs (default: next to the recording)")
    p.set_defaults(fn=cmd_report)
    p = sub.add_parser("replay", help="re-run the model on a recording's measurements and "
                                      "check the states bit for bit")
    p.add_argument("file")
    p.add_argument("--records", metavar="DIR", help="records folder if not El Centro")
    p.set_defaults(fn=cmd_replay)
    p = sub.add_parser("export", help="rewrite a recording with JSON encoding (Foxglove)")
    p.add_argument("src")
    p.add_argument("dst")
    p.set_defaults(fn=cmd_export)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except ConfigError as exc:
        print(f"rths: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # clear one-line error for users; traceback with RTHS_DEBUG=1
        import os
        if os.environ.get("RTHS_DEBUG"):
            raise
        from recordings.mcap_io import RecordingError
        from rths.ground_motion import RecordError
        if isinstance(exc, RecordError | RecordingError | FileNotFoundError | ConnectionError):
            print(f"rths: {exc}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":
    sys.exit(main())
