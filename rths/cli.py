"""The ``rths`` command line.

    rths run CONFIG [--pace afap|realtime] [--out FILE.mcap] [--summary FILE.json] [--set k=v]
    rths simulate CONFIG [--out FILE.mcap] [--summary FILE.json] [--set k=v]
    rths config show CONFIG [--set k=v] | rths config schema
    rths node master|actuator|table|recorder CONFIG --run-id ID ...   (one node, one machine)
    rths identify CONFIG [--slave actuator|table] [--json F] | rths delay CONFIG [--json F]
    rths latency --serve --listen EP --name NODE | rths latency --connect EP ... [--rate HZ]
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
    if r:
        t.add_row("recording", f"{r.get('path')} ({r.get('messages')} msgs, "
                               f"{r.get('lost')} lost)")
    if "wall_s" in s:
        t.add_row("wall time", f"{s['wall_s']:.1f} s ({s.get('realtime_factor', 0):.2f}x "
                               f"real time)")
    c.print(t)


def cmd_run(args: argparse.Namespace) -> int:
    from rths.orchestrate import run_distributed

    cfg = _load(args)
    code, summary = run_distributed(cfg, pace=args.pace, out=args.out, summary=args.summary,
                                    ports=args.ports, quiet=args.quiet)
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

    cfg = _load(args)
    for item in args.endpoint:
        node, _, ep = item.partition("=")
        eps = dict(cfg.network.endpoints)
        eps[node] = ep
        cfg = cfg.model_copy(update={"network": cfg.network.model_copy(update={"endpoints": eps})})
    if args.role in ("actuator", "table"):
        return nodes.run_slave(args.role, cfg, args.run_id)
    if args.role == "recorder":
        out = Path(args.out or Path(cfg.run.out_dir) / args.run_id / "recording.mcap")
        return nodes.run_recorder(cfg, args.run_id, out, Path(args.stats) if args.stats else None,
                                  pace=args.pace)
    need = tuple(n for n in ("actuator", "table", "recorder") if n not in args.without)
    return nodes.run_master(cfg, args.run_id, Path(args.summary) if args.summary else None,
                            pace=args.pace, progress=args.progress, need=need)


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
    p.add_argument("role", choices=("master", "actuator", "table", "recorder"))
    _common(p)
    p.add_argument("--run-id", required=True, help="same on every node of the test")
    p.add_argument("--endpoint", action="append", default=[], metavar="NODE=ENDPOINT",
                   help="override one node's endpoint, e.g. actuator=tcp/10.0.0.2:7448")
    p.add_argument("--pace", choices=("afap", "realtime"))
    p.add_argument("--summary", help="master: summary JSON path")
    p.add_argument("--progress", choices=("jsonl", "none"), default="none")
    p.add_argument("--without", action="append", default=[], choices=("recorder",),
                   help="master: do not wait for this node")
    p.add_argument("--out", help="recorder: MCAP path")
    p.add_argument("--stats", help="recorder: statistics JSON path")
    p.set_defaults(fn=cmd_node)

    from rths.delay_test import add_delay_parser
    from rths.identify import add_identify_parser
    from rths.latency import add_latency_parser
    add_identify_parser(sub)
    add_delay_parser(sub)
    add_latency_parser(sub)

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
        if isinstance(exc, RecordError | RecordingError | FileNotFoundError):
            print(f"rths: {exc}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":
    sys.exit(main())
