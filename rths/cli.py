"""The ``rths`` command line.

    rths run CONFIG [--pace afap|realtime] [--out FILE.mcap] [--summary FILE.json] [--set k=v]
        [--insecure]   (default: mutual TLS with certificates made for the run)
    rths simulate CONFIG [--out FILE.mcap] [--summary FILE.json] [--set k=v]
    rths config show CONFIG [--set k=v] | rths config schema
    rths node master|recorder|SITE CONFIG [--run-id ID] [--once] ...   (a node daemon)
    rths master CONFIG [--run-id ID] [--pace ...]   (a test against waiting node daemons)
    rths router --listen tcp/0.0.0.0:7447 --tls-dir DIR | --insecure   (a router between labs)
    (daemons refuse to start without TLS unless --insecure, on loopback too)
    rths status NODE CONFIG [--connect EP]   (a node's state; exit 0 if it answers)
    rths identify CONFIG [--slave SITE] [--json F] | rths delay CONFIG [--json F]
    rths modal CONFIG [--json F]   (periods, mode shapes, damping ratios of the model)
    rths latency --serve --listen EP --name NODE | rths latency --connect EP ... [--rate HZ]
    rths controller-emulator SITE CONFIG --listen udp/HOST:PORT [--drop P ...]   (a lab)
    rths info FILE [--json] | rths recover IN OUT | rths export IN OUT [--format csv|mat|foxglove]
        [--start S --end S --topics T ...]
    rths slice IN OUT [--start S --end S --topics T ...] | rths merge IN ... --out OUT
    rths diff A B [--figure FILE]   (per signal NRMS, peak difference and delay of B against A)
    rths report FILE [--compare OTHER ...] [--format png|pdf|svg] [--out DIR]
    (--units si|lab|disp=mm,force=kN,...: what run, simulate, info, export, report, diff show)
    rths replay FILE (re-run the model, check bit for bit) | rths play FILE (republish on Zenoh)
    rths benchmark vrths [--data DIR] [--perturbed N] [--figures DIR]   (the vRTHS benchmark)

Exit codes: see EXIT_CODES (0 completed, 1 bad input, 2 aborted, 3 check failed, 4 completed
but invalid, 64 usage).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rths.cli_common import _common, _load
from rths_core.config import Config, ConfigError, config_hash, config_schema

EXIT_OK, EXIT_BAD_INPUT, EXIT_ABORTED, EXIT_CHECK_FAILED, EXIT_USAGE = 0, 1, 2, 3, 64
EXIT_CODES = """exit codes:
  0   completed (a run, a check or a command)
  1   bad input: config, --set value, record, or file (the message says which)
  2   aborted: the test stopped early (the summary says why), or interrupted
  3   check failed: replay differs from the recording, latency budget exceeded
  4   completed but invalid: the test ran to its end and an [acceptance] criterion failed
      (the summary's verdict says which; docs/monitors.md)
  64  usage: unknown command or option, missing argument"""


class _Parser(argparse.ArgumentParser):
    """argparse with the usage exit code 64 (EX_USAGE), so 2 can mean "aborted"."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


class UsageError(Exception):
    """Arguments argparse accepts but that make no sense together (exit 64)."""


def _refuse_overwrite(path: Path | None, force: bool) -> None:
    if path is not None and Path(path).exists() and not force:
        raise FileExistsError(f"{path}: exists; refusing to overwrite it (use --force)")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    from protocol import PROTOCOL_VERSION
    try:
        v = version("rths")
    except PackageNotFoundError:
        v = "?"
    return f"rths {v} (protocol {PROTOCOL_VERSION})"


def _print_summary(s: dict, units: str = "lab") -> None:
    from rich.console import Console
    from rich.table import Table

    from rths_core.units import parse_units
    u = parse_units(units)

    c = Console(stderr=True)
    trips = s.get("limit_trips") or []
    status = str(s.get("status"))
    if trips:
        status += " — " + "; ".join(tr["text"] for tr in trips)
    t = Table(title=f"rths {s.get('pace', '')} — {s.get('case', '')}: {status}",
              show_header=True)
    t.add_column("quantity")
    t.add_column("value", justify="right")
    from rths.verdict import verdict_rows
    for row in verdict_rows(s):  # issue 21: the verdict first
        t.add_row(*row)
    t.add_row("steps", f"{s.get('steps', 0)} x {u.fmt(s.get('dt_s', 0), 'time')}")
    if "simulated_s" in s:  # what the steps cover: the lead-in at rest, then the record
        rest = s["simulated_s"] - s["lead_in_s"]
        t.add_row("simulated", f"{s['simulated_s']:.2f} s: lead-in at rest {s['lead_in_s']:g} s"
                  + (f", then {rest:.2f} s of the record" if rest > 0 else " (not finished)"))
    if s.get("abort_reason"):
        t.add_row("abort reason" if s.get("status") == "aborted" else "reason",
                  str(s["abort_reason"]))
    for tr in trips:
        t.add_row("limit tripped", tr["text"])
    if "peak_drift_m" in s:
        story = (f" (story {s['peak_drift_story']})" if len(s.get("per_story") or []) > 1
                 else "")
        t.add_row("peak drift" + story, u.fmt(s["peak_drift_m"], "disp"))
        t.add_row("peak abs. floor accel.", u.fmt(s["peak_abs_floor_accel_mps2"], "accel"))
        t.add_row("peak specimen force", u.fmt(s.get("peak_specimen_force_n", 0), "force"))
        t.add_row("peak AMD stroke", u.fmt(s.get("peak_amd_stroke_m", 0), "disp"))
    for slave, tr in s.get("tracking", {}).items():
        if not any(tr.get(k) for k in ("J1_mm", "J2", "J3", "delay_s")):
            continue  # an ideal site (measured = target): no tracking to show
        t.add_row(f"{slave} J1 / J2 / J3",
                  f"{u.fmt(tr['J1_mm'] * 1e-3, 'disp')} / {tr['J2']:.4f} / {tr['J3']:.5f}")
        t.add_row(f"{slave} delay", u.fmt(tr["delay_s"], "time"))
    lat = s.get("latency", {})
    if lat and s.get("pace") != "simulate":
        t.add_row("RTT p50 / p99 / p99.9 / max",
                  f"{lat['rtt_p50_ms']:.3f} / {lat['rtt_p99_ms']:.3f} / "
                  f"{lat['rtt_p999_ms']:.3f} / {lat['rtt_max_ms']:.3f} ms")
        t.add_row("deadline misses", str(lat["deadline_misses"]))
    late = s.get("late_targets") or {}
    if late:
        t.add_row("late targets held", " / ".join(f"{k} {v}" for k, v in late.items()))
    _link_rows(t, s.get("link") or {})
    for rep in (s.get("link_sizing") or {}).values():  # measured at the handshake
        if rep.get("hint"):
            t.add_row("link sizing (measured)", rep["hint"])
    r = s.get("recording", {})
    if r and "messages" in r:
        una = sum((r.get("unanswered") or {}).values())
        if r.get("messages") is None:  # no receipt, no statistics: nothing known of the file
            counts = "counts unknown (no receipt from the recorder)"
        else:
            gaps = r.get("seq_gaps") or 0
            counts = (f"{r['messages']:,} msgs, {r.get('lost'):,} lost"
                      + (f" ({gaps:,} seq gaps in the file, {r['lost'] - gaps:,} missing of "
                         "what the master sent)" if gaps else "")
                      + (f"; {una} steps no slave answered" if una else "")
                      + (f"; {r['counts_from']}" if r.get("counts_from") else ""))
        t.add_row("recording", counts)
        if r.get("unconfirmed"):
            from rths_master.summary import missing_text
            t.add_row("recording unconfirmed", missing_text(r["unconfirmed"]).replace(
                " missing", " sent, unconfirmed"))
        if r.get("missing"):
            from rths_master.summary import missing_text
            t.add_row("recording incomplete", missing_text(r["missing"]))
        if r.get("error"):
            t.add_row("recording error", str(r["error"]))
    elif r:
        t.add_row("recording", f"on {r.get('host')} (path below)")
    if "wall_s" in s:
        t.add_row("wall time", f"{s['wall_s']:.1f} s ({s.get('realtime_factor', 0):.2f}x "
                               f"real time)")
    c.print(t)
    if r.get("path"):  # under the table, whole (a table cell would cut it)
        c.print(f"recording: {r['path']}", soft_wrap=True, highlight=False)


def _link_rows(t, link: dict) -> None:
    """The printed summary's rows of the delay-tolerant coupling (none in lockstep)."""
    if link.get("coupling") == "lockstep":  # configured, but afap: no clock to run it on
        t.add_row("coupling", f"lockstep ({link.get('why', '')})")
        return
    for site, f in (link.get("sites") or {}).items():
        t.add_row(f"{site} link", f"age p50 / max {f['age_p50_ms']:g} / {f['age_max_ms']:g} ms "
                                  f"(sized for {f['age_assumed_max_ms']:g}); lag p99.9 fwd "
                                  f"{f.get('forward_lag_p999_ms', float('nan')):.1f} / ret "
                                  f"{f['return_lag_p999_ms']:.1f} ms")
    for hint in link.get("sizing") or []:
        t.add_row("link sizing", hint)


def cmd_run(args: argparse.Namespace) -> int:
    from rths.orchestrate import run_distributed

    _refuse_overwrite(args.out, args.force)
    cfg = _load(args)
    if args.out and args.force:
        Path(args.out).unlink(missing_ok=True)  # then claimed exclusively by run_distributed
    from rths.orchestrate import udp_sites
    emus = {site: [] for site in (udp_sites(cfg) if args.controller_emulators else [])}
    code, summary = run_distributed(cfg, pace=args.pace, out=args.out, summary=args.summary,
                                    ports=args.ports, quiet=args.quiet,
                                    controller_emulators=emus, insecure=args.insecure,
                                    console_port=args.console_port if args.console else None)
    _print_summary(summary, args.units)
    if not args.no_report and summary.get("steps", 0) > 10:
        from rths.report import make_report
        try:
            # Fig. 9 (numerical twin) only on `rths report`: it re-runs the whole simulation
            figs = make_report(Path(summary["recording"]["path"]), numerical=False,
                               units=args.units)
            print("figures: " + ", ".join(str(f) for f in figs), file=sys.stderr)
        except Exception as exc:  # a report must never hide the run's result
            print(f"rths: no figures: {exc}", file=sys.stderr)
    print(f"summary: {summary.get('run_dir')}/summary.json" if not args.summary
          else f"summary: {args.summary}", file=sys.stderr)
    return code


def cmd_simulate(args: argparse.Namespace) -> int:
    from rths.orchestrate import new_run_id, plan_paths
    from rths.simulation import simulate

    _refuse_overwrite(args.out, args.force)
    cfg = _load(args)
    if args.out and args.force:
        Path(args.out).unlink(missing_ok=True)  # then created exclusively by simulate
    run_id = new_run_id(cfg.run.name + "-sim")
    paths = plan_paths(cfg, run_id, args.out, args.summary)
    paths.mcap.parent.mkdir(parents=True, exist_ok=True)
    summary, _ = simulate(cfg, paths.mcap, run_id)
    paths.summary.parent.mkdir(parents=True, exist_ok=True)
    paths.summary.write_text(json.dumps(summary, indent=2))
    _print_summary(summary, args.units)
    print(f"summary: {paths.summary}", file=sys.stderr)
    from rths.verdict import exit_code
    return exit_code(summary)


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
    from rths_core.process import die_with_parent

    die_with_parent()  # a child of `rths run` never outlives it

    cfg = _load(args)
    for item in args.endpoint:
        node, _, ep = item.partition("=")
        eps = dict(cfg.network.endpoints)
        eps[node] = ep
        cfg = cfg.model_copy(update={"network": cfg.network.model_copy(update={"endpoints": eps})})
    refusal = nodes.insecure_listen(cfg, args.role)
    if refusal and not args.insecure:
        print(f"rths: refusing to start: {refusal}", file=sys.stderr)
        return 1
    from rths_core.events import EventLog, setup_node_logging
    setup_node_logging(args.role, args.log_format)  # any module's warnings: this node's log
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
                                  once=args.once, events=events, pace=args.pace,
                                  claimed=args.claimed)
    if args.progress == "bar":
        return _master_with_display(cfg, args, events)
    need = tuple(n for n in (*cfg.site_names(), "recorder") if n not in args.without)
    return nodes.run_master(cfg, args.run_id or _new_run_id(cfg),
                            Path(args.summary) if args.summary else None,
                            pace=args.pace, progress=args.progress, need=need, events=events,
                            wait_for_operator=args.wait_for_operator)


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
                                              need=need, progress=prog.update, events=events,
                                              wait_for_operator=args.wait_for_operator)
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

    from rths.report import make_report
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
                      log_format=args.log_format, tls_dir=args.tls_dir,
                      nodes=args.nodes.split(",") if args.nodes else None,
                      lowlatency=not args.no_lowlatency)


def cmd_status(args: argparse.Namespace) -> int:
    from rths.node_status import query_status
    cfg = _load(args)
    return query_status(cfg, args.node, run_id=args.run_id, connect=args.connect,
                        timeout_s=args.timeout, as_json=args.json, identity=args.identity)


def cmd_info(args: argparse.Namespace) -> int:
    from recordings.info import format_run_info, run_info
    d = run_info(Path(args.file))
    print(json.dumps(d, indent=2) if args.json else format_run_info(d, args.units))
    return EXIT_OK


def cmd_recover(args: argparse.Namespace) -> int:
    from recordings.recover import recover
    rep = recover(Path(args.src), Path(args.dst))
    print(f"recovered {rep.messages_recovered} messages ({rep.chunks_ok} chunks ok, "
          f"{rep.chunks_bad} bad, truncated: {rep.truncated}) -> {args.dst}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from recordings.export import export
    from rths.recording_tools import window_of
    fmt, n = export(Path(args.src), Path(args.dst), args.format, force=args.force,
                    window=window_of(args), units=args.units)
    what = "messages" if fmt == "foxglove" else "steps"
    print(f"exported {n} {what} as {fmt} -> {args.dst}")
    return EXIT_OK


def cmd_report(args: argparse.Namespace) -> int:
    from rths.report import make_report
    for f in make_report(Path(args.file), Path(args.out) if args.out else None,
                         compare=[Path(c) for c in args.compare], fmt=args.format,
                         numerical=not args.no_numerical, units=args.units):
        print(f)
    return EXIT_OK


def cmd_replay(args: argparse.Namespace) -> int:
    from recordings.replay import replay
    rep = replay(Path(args.file), args.records)
    if not rep.verified:
        print(f"{args.file}: {rep.note}")
        return EXIT_OK
    ok = rep.mismatches == 0
    print(f"replayed {rep.steps} steps"
          + (f" ({rep.first_step - 1} before the slice from its attached forces)"
             if rep.first_step > 1 else "") + ": "
          + ("states identical to the recording (bit for bit)" if ok else
             f"{rep.mismatches} steps differ, first at step {rep.first_mismatch}, max |dx| "
             f"{rep.max_abs_diff_m:.3e} m") + (f"; {rep.note}" if rep.note else ""))
    return EXIT_OK if ok else EXIT_CHECK_FAILED


def cmd_play(args: argparse.Namespace) -> int:
    from protocol.zenoh_transport import ZenohTransport
    from recordings.play import Player, PlayOptions, schedule
    from rths_core.process import run_with_signals

    if not args.connect and not args.listen:
        raise UsageError("give --connect EP (a router or peer to reach) and/or --listen EP")
    try:
        opts = PlayOptions(rate=args.rate, loop=args.loop, start_s=args.start,
                           topics=tuple(args.topics), wait_s=args.wait_s, run_id=args.run_id)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    items = schedule(Path(args.file), opts)
    if not items:
        print(f"rths: {args.file}: no messages to play (check --topics / --start)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    with ZenohTransport(list(args.listen), list(args.connect)) as t:
        player = Player(t, items, opts)
        print(f"playing {len(items)} messages on {len(player.pubs)} keys at rate {args.rate:g}"
              + (" (looping; Ctrl-C stops)" if args.loop else ""), file=sys.stderr)
        stats = run_with_signals(player.run, lambda sig: player.stop())
    if not stats.subscriber_seen:
        print(f"rths: no subscriber within --wait-s {args.wait_s:g} s; played anyway",
              file=sys.stderr)
    print(f"played {stats.messages} messages in {stats.wall_s:.3f} s ({stats.loops} pass"
          f"{'es' if stats.loops != 1 else ''}, worst lateness {stats.max_late_s * 1e3:.1f} ms)")
    return EXIT_OK


def _log_format(p: argparse.ArgumentParser) -> None:
    p.add_argument("--log-format", choices=("text", "json"), default="text",
                   help="stderr: one line per event, text or JSON (ts, node, event, fields)")


def _top_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="rths", description="Real-time hybrid simulation runtime",
                 epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=_version())
    return ap


def light_parser(cmd: str) -> argparse.ArgumentParser | None:
    """The parser of one of the long-running processes alone (``rths node``, ``rths
    router``; None for another command): their start-up imports none of the other commands'
    modules (recordings' readers, the benchmark, the tools), which the whole ``build_parser``
    does (0.25 to 0.5 s of every such process's start)."""
    add = _LIGHT.get(cmd)
    if add is None:
        return None
    ap = _top_parser()
    add(ap.add_subparsers(dest="cmd", required=True))
    return ap


def _add_router_parser(sub) -> None:
    """``rths router``'s parser (a Zenoh router between labs)."""
    p = sub.add_parser("router", help="a Zenoh router between labs (nodes in client mode)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="e.g. tcp/0.0.0.0:7447 (repeatable)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="another router to link with (repeatable)")
    p.add_argument("--insecure", action="store_true",
                   help="run without TLS (isolated networks only; loopback too)")
    p.add_argument("--tls-dir", default="", help="mutual TLS with DIR/router.pem (rths certs "
                   "add DIR router) and the access control of --nodes on the router")
    p.add_argument("--nodes", default="", help="the nodes the router admits, comma-separated "
                   "(default master,actuator,table,recorder)")
    p.add_argument("--no-lowlatency", action="store_true", help="Zenoh's default transport "
                   "(priority lanes) instead of its low-latency one, the nodes' default "
                   "([network] lowlatency)")
    _log_format(p)
    p.set_defaults(fn=cmd_router)


def _add_node_parser(sub) -> None:
    """``rths node``'s parser (a node daemon: the command ``rths run`` and the daemons start)."""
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
    p.add_argument("--wait-for-operator", action="store_true",
                   help="master: arm and start only on the operator's Arm and Start "
                        "(rths console); default: at once after the handshake")
    p.add_argument("--out", help="recorder: one test into this MCAP (implies --once)")
    p.add_argument("--out-dir", help="recorder daemon: one <run id>.mcap per test here "
                   "(default: run.out_dir)")
    p.add_argument("--stats", help="recorder: statistics JSON path")
    p.add_argument("--claimed", action="store_true", help=argparse.SUPPRESS)  # rths run's
    p.add_argument("--plant-stats", help="slave with plant.kind = udp: link statistics JSON path")
    p.add_argument("--insecure", action="store_true",
                   help="run without TLS (isolated networks only; the node says so in its "
                        "Hello and Status)")
    _log_format(p)
    p.set_defaults(fn=cmd_node)


_LIGHT = {"node": _add_node_parser, "router": _add_router_parser}


def build_parser() -> argparse.ArgumentParser:
    ap = _top_parser()
    from rths.recording_tools import add_recording_tool_parsers, add_units_arg, add_window_args
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("run", help="run a test: recorder, master and each site's slave as "
                                   "processes")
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
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--insecure", action="store_true",
                   help="no TLS between the nodes (default: mutual TLS with certificates made "
                        "for this run and deleted after it)")
    p.add_argument("--console", action="store_true",
                   help="also start `rths console` of this run (with the run's console "
                        "certificate) and print its URL; it lasts as long as the run")
    p.add_argument("--console-port", type=int, default=8080, metavar="P",
                   help="--console: its loopback port (default 8080; 0: a free port)")
    add_units_arg(p)
    p.set_defaults(fn=cmd_run)

    p = sub.add_parser("simulate", help="pure numerical simulation (ideal actuators)")
    _common(p)
    p.add_argument("--out", type=Path)
    p.add_argument("--summary", type=Path)
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    add_units_arg(p)
    p.set_defaults(fn=cmd_simulate)

    p = sub.add_parser("config", help="show the resolved config or the JSON schema")
    p.add_argument("what", choices=("show", "schema"))
    _common(p)
    p.set_defaults(fn=cmd_config)

    _add_node_parser(sub)

    p = sub.add_parser("master", help="run one test against waiting node daemons: progress, "
                                      "summary table and figures as rths run")
    _common(p)
    p.add_argument("--run-id", help="the run's id (default: <run.name>-<time>-<pid>)")
    p.add_argument("--pace", choices=("afap", "realtime"))
    p.add_argument("--summary", help="summary JSON path")
    p.add_argument("--without", action="append", default=[], choices=("recorder",),
                   help="do not wait for this node")
    p.add_argument("--wait-for-operator", action="store_true",
                   help="arm and start only on the operator's Arm and Start "
                        "(rths console); default: at once after the handshake")
    p.add_argument("--no-report", action="store_true", help="skip the figures")
    p.add_argument("--insecure", action="store_true",
                   help="run without TLS (isolated networks only)")
    _log_format(p)
    p.set_defaults(fn=cmd_master)

    _add_router_parser(sub)

    p = sub.add_parser("status", help="a node's state (waiting, armed, running, safe, busy); "
                                      "exit 0 if it answers (container healthchecks)")
    p.add_argument("node", help="a site name, recorder or master")
    _common(p)
    p.add_argument("--run-id", help="ask within this run (default: any)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="where to ask (default: the config's routers, or the node's endpoint)")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for the answer")
    p.add_argument("--json", action="store_true", help="print the answer as JSON")
    p.add_argument("--as", dest="identity", metavar="NODE",
                   help="with network.security.tls_dir: whose certificate to connect with "
                        "(default: the node asked about)")
    p.set_defaults(fn=cmd_status)

    from rths.benchmark import add_benchmark_parser
    from rths.certs import add_certs_parser
    from rths.delay_test import add_delay_parser
    from rths.identify import add_identify_parser
    from rths.latency import add_latency_parser
    from rths.modal_report import add_modal_parser
    add_identify_parser(sub)
    add_delay_parser(sub)
    add_latency_parser(sub)
    add_modal_parser(sub)
    from rths.openfresco_cli import add_openfresco_parser
    add_openfresco_parser(sub)
    from rths.controller_emulator import add_controller_emulator_parser
    add_controller_emulator_parser(sub)
    add_certs_parser(sub)
    add_benchmark_parser(sub)
    from rths.sweep_cli import add_sweep_parser
    add_sweep_parser(sub)
    from rths.console.cli import add_console_parser
    add_console_parser(sub)
    from rths.summary_cli import add_summary_parser
    add_summary_parser(sub)

    p = sub.add_parser("info", help="describe a recording: status, steps, durations, record, "
                                    "sites, channels, versions")
    p.add_argument("file")
    p.add_argument("--json", action="store_true", help="machine-readable output (SI)")
    add_units_arg(p)
    p.set_defaults(fn=cmd_info)
    p = sub.add_parser("recover", help="salvage a truncated or damaged recording")
    p.add_argument("src")
    p.add_argument("dst")
    p.set_defaults(fn=cmd_recover)
    p = sub.add_parser("report", help="figures and index.html of a recording (response, "
                                      "tracking, loops, AMD, latency, Fig. 9 / 10 overlays)")
    p.add_argument("file")
    p.add_argument("--compare", nargs="+", action="extend", default=[], metavar="OTHER",
                   help="recordings to overlay (a simulate one: Fig. 9; the other control "
                        "setting: Fig. 10)")
    p.add_argument("--format", choices=("png", "pdf", "svg"), default="png")
    p.add_argument("--out", help="folder for the figures (default: next to the recording)")
    p.add_argument("--no-numerical", action="store_true",
                   help="without --compare: do not run the numerical simulation for Fig. 9")
    add_units_arg(p)
    p.set_defaults(fn=cmd_report)
    p = sub.add_parser("replay", help="verify: re-run the model on the recorded measurements "
                                      "and check the states bit for bit (no network)")
    p.add_argument("file")
    p.add_argument("--records", metavar="DIR",
                   help="records folder, only for recordings without the ground attachment")
    p.set_defaults(fn=cmd_replay)
    p = sub.add_parser("play", help="republish a recording on Zenoh on its original keys and "
                                    "timing (x --rate), for dashboards and tools")
    p.add_argument("file")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (2 = twice as fast)")
    p.add_argument("--loop", action="store_true", help="start again at the end (Ctrl-C stops)")
    p.add_argument("--start", type=float, default=0.0, metavar="S",
                   help="skip to simulated time S [s]")
    p.add_argument("--topics", nargs="+", action="extend", default=[], metavar="STREAM",
                   help="only these streams (e.g. master/state, '*/feedback') or keys")
    p.add_argument("--wait-s", type=float, default=0.0, metavar="S",
                   help="wait up to S s for a subscriber before the first message")
    p.add_argument("--connect", action="append", default=[], metavar="EP",
                   help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--listen", action="append", default=[], metavar="EP",
                   help="Zenoh endpoint to listen on (repeatable)")
    p.add_argument("--run-id", default="", help="publish under rths/<RUN_ID>/... instead")
    p.set_defaults(fn=cmd_play)
    p = sub.add_parser("export", help="write a recording as CSV, MATLAB .mat or Foxglove MCAP")
    p.add_argument("src")
    p.add_argument("dst")
    p.add_argument("--format", choices=("csv", "mat", "foxglove"),
                   help="default: from the extension of DST (.csv, .mat, .mcap)")
    p.add_argument("--force", action="store_true", help="overwrite an existing DST")
    add_window_args(p)
    add_units_arg(p, "si")
    p.set_defaults(fn=cmd_export)
    add_recording_tool_parsers(sub)
    return ap


_HARD_EXIT = False  # set for the commands that hold a Zenoh session: see the end of this module
_SESSION_CMDS = ("node", "latency", "router")


def take_sigint() -> None:
    """SIGINT is the user's stop, always: a shell without job control (a script's ``cmd &``,
    a CI job's background step) starts a command with SIGINT ignored, and Python then
    installs no handler of its own, so ``rths run`` would run its test to the end through
    every Ctrl-C and ``kill -INT``. Called from the main thread of the CLI only."""
    import signal
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv: list[str] | None = None) -> int:
    global _HARD_EXIT
    if argv is None:  # the command line's process (the tests' in-process calls keep theirs)
        take_sigint()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = ((argv and light_parser(argv[0])) or build_parser()).parse_args(argv)
    _HARD_EXIT = args.cmd in _SESSION_CMDS
    try:
        return args.fn(args)
    except ConfigError as exc:
        print(f"rths: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except UsageError as exc:
        print(f"rths {args.cmd}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        # the reader went away (`rths info f | head -1`): stop quietly, as other tools do
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:
        print("rths: interrupted", file=sys.stderr)
        return EXIT_ABORTED
    except Exception as exc:  # clear one-line error for users; traceback with RTHS_DEBUG=1
        import os
        if os.environ.get("RTHS_DEBUG"):
            raise
        from protocol.access_control import SecurityError
        from recordings.export import ExportError
        from recordings.mcap_format import RecordingError
        from rths.recording_tools import BAD_INPUT
        from rths_core.ground.record import RecordError
        if isinstance(exc, (RecordError, RecordingError, ExportError, OSError, SecurityError,
                            ConnectionError, *BAD_INPUT)):
            print(f"rths: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        raise


if __name__ == "__main__":
    rc = main()
    if _HARD_EXIT:
        # a node, a latency responder or a router: its Zenoh session is closed and its files
        # are written and synced by now; skip the interpreter's finalization, where such a
        # process was seen (rarely) to die of SIGABRT from the transport's threads after a clean
        # end ("FATAL: exception not rethrown", exit -6 instead of its code)
        import os
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    sys.exit(rc)
