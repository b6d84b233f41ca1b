"""``rths console`` and ``rths foxglove-bridge`` on the command line."""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
from pathlib import Path


def _source_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help="the test's config (a live test) or a recording .mcap (watch "
                                  "its playback by `rths play`)")
    p.add_argument("--run-id", help="the run to attach to (default: a recording's own id; a "
                                    "config: the first master that answers)")
    p.add_argument("--connect", action="append", default=[], metavar="EP",
                   help="Zenoh endpoint(s) to connect to (default: every node of the config)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value (as for the nodes: the hash must match)")
    p.add_argument("--records", metavar="DIR", help="folder of ground-motion records")
    p.add_argument("--insecure", action="store_true",
                   help="plain TCP even if the config has network.security.tls_dir")
    p.add_argument("--wait-s", type=float, default=60.0, metavar="S",
                   help="a config without --run-id: wait this long for a master [s]")


def _open(args: argparse.Namespace):
    from rths.console.app import discover_run, load_source, open_session

    sets = list(args.sets)
    if args.records:
        sets.append(f"ground_motion.records_dir={json.dumps(args.records)}")
    src = load_source(Path(args.source), args.run_id, sets)
    # a recording's tls_dir was the run's (`rths play` publishes over plain TCP anyway)
    t = open_session(src.cfg, args.connect,
                     insecure=args.insecure or src.recording is not None)
    run_id = src.run_id
    if not run_id:
        print("rths console: waiting for a master to answer ...", file=sys.stderr)
        run_id = discover_run(t, args.wait_s)
        if run_id is None:
            t.close()
            print(f"rths console: no master answered within {args.wait_s:g} s (give --run-id)",
                  file=sys.stderr)
            return None
    return src, t, run_id


def cmd_console(args: argparse.Namespace) -> int:
    from rths.console.app import Console, tls_context
    from rths.console.server import ConsoleSecurityError
    from rths_core.process import die_with_parent

    die_with_parent()  # started by `rths run --console`: it never outlives the run

    host, _, port = args.bind.rpartition(":")
    try:
        port_i = int(port)
    except ValueError:
        print(f"rths console: --bind {args.bind!r}: expected HOST:PORT", file=sys.stderr)
        return 64
    token = args.token or os.environ.get("RTHS_CONSOLE_TOKEN", "")
    tls = None
    if args.tls_cert or args.tls_key:
        if not (args.tls_cert and args.tls_key and args.tls_ca):
            print("rths console: TLS needs --tls-cert, --tls-key and --tls-ca (client "
                  "certificates of that CA are required)", file=sys.stderr)
            return 64
        tls = tls_context(args.tls_cert, args.tls_key, args.tls_ca)
    preflight = None
    if args.preflight:
        preflight = json.loads(Path(args.preflight).read_text())
    opened = _open(args)
    if opened is None:
        return 1
    src, t, run_id = opened
    try:
        c = Console(src, t, run_id, host=host.strip("[]") or "127.0.0.1", port=port_i,
                    token=token, tls=tls, chart_hz=args.chart_hz, preflight=preflight)
    except ConsoleSecurityError as exc:
        t.close()
        print(f"rths console: {exc}", file=sys.stderr)
        return 1
    c.start()
    print(f"rths console: run {run_id} at {c.url}"
          + (" (token required: open it once as ?token=...)" if token else ""), flush=True)
    return _serve(c, t)


def _serve(*closing) -> int:
    """Until SIGINT/SIGTERM; then close ``closing`` in order."""
    from rths_core.process import run_with_signals

    done = threading.Event()
    try:
        run_with_signals(done.wait, lambda sig: done.set())
    finally:
        for c in closing:
            c.close()
    return 0


def cmd_bridge(args: argparse.Namespace) -> int:
    from rths.console.foxglove_bridge import FoxgloveBridge

    opened = _open(args)
    if opened is None:
        return 1
    src, t, run_id = opened
    if args.layout:
        from rths.console.foxglove_layout import write_layout
        kinds = {n: s.kind for n, s in src.cfg.sites.items()}
        print(f"layout: {write_layout(args.layout, run_id, kinds, src.cfg.n_dof)}")
    host, _, port = args.bind.rpartition(":")
    try:
        b = FoxgloveBridge(t, run_id, src.cfg.run.dt_s, host=host or "127.0.0.1",
                           port=int(port), hot_streams=src.recording is not None,
                           sites=tuple(src.cfg.site_names())).start()
    except RuntimeError as e:  # foxglove-sdk missing: the extra to install
        print(f"rths foxglove-bridge: {e}", file=sys.stderr)
        t.close()
        return 1
    print(f"rths foxglove-bridge: run {run_id} at ws://{host}:{b.port}", flush=True)
    return _serve(b, t)


def add_console_parser(sub) -> None:
    p = sub.add_parser("console", help="the operator's web console of a run (live or played "
                                       "back): nodes, charts, arm / start / STOP")
    _source_args(p)
    p.add_argument("--bind", default="127.0.0.1:8080", metavar="HOST:PORT",
                   help="web page address (default loopback; elsewhere needs --token or TLS)")
    p.add_argument("--token", default="", help="a secret of >= 16 characters every browser "
                                                "must present (or $RTHS_CONSOLE_TOKEN)")
    p.add_argument("--tls-cert", default="", help="HTTPS certificate of the page")
    p.add_argument("--tls-key", default="", help="its key")
    p.add_argument("--tls-ca", default="", help="CA whose client certificates are required")
    p.add_argument("--preflight", metavar="FILE",
                   help="`rths latency ... --json` output to show against the deadline")
    p.add_argument("--chart-hz", type=float, default=50.0,
                   help="rate of the chart points sent to the browser [Hz]")
    p.set_defaults(fn=cmd_console)
    p = sub.add_parser("foxglove-bridge", help="a Foxglove WebSocket server of a run's streams "
                                               "(live or played back)")
    _source_args(p)
    p.add_argument("--bind", default="127.0.0.1:8765", metavar="HOST:PORT")
    p.add_argument("--layout", metavar="F.json", help="also write a Foxglove layout of this run "
                                                       "(its run id and sites) to F.json")
    p.set_defaults(fn=cmd_bridge)
