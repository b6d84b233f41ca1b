"""``rths openfresco-site``'s parser (heavy imports stay lazy: the parser is built on every
``rths`` call); the node is ``rths.openfresco_site``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def cmd_openfresco_site(args: argparse.Namespace) -> int:
    from rths.openfresco_site import run_openfresco_site
    from rths_core.config import load_config
    cfg = load_config(args.config, args.sets)
    if not args.ideal and not args.run_id:
        raise SystemExit("rths openfresco-site: give --run-id (the slave's and the recorder's), "
                         "or --ideal for a dry run without them")
    return run_openfresco_site(args.site, cfg, args.listen, args.run_id or "openfresco",
                               Path(args.summary) if args.summary else None,
                               max_steps=args.max_steps, accept_timeout_s=args.accept_timeout_s,
                               client_timeout_s=args.client_timeout_s, ideal=args.ideal)


def add_openfresco_parser(sub: Any) -> None:
    p = sub.add_parser("openfresco-site", help="an actuator site as OpenFresco's remote site: "
                       "an OpenSees genericClient element drives the site's slave over Zenoh")
    p.add_argument("site", help="the actuator site (its slave and the recorder must run)")
    p.add_argument("config", help="TOML/JSON config (the slave's and the recorder's)")
    p.add_argument("--listen", default="tcp/127.0.0.1:8090", help="tcp/HOST:PORT the "
                   "genericClient connects to (its -server PORT HOST)")
    p.add_argument("--run-id", help="the run id the slave and the recorder use")
    p.add_argument("--ideal", action="store_true", help="a dry run without slave or "
                   "recorder: the site's ideal loop here (the specimen deformed exactly)")
    p.add_argument("--summary", help="write the run's summary (JSON) here")
    p.add_argument("--max-steps", type=int, default=1_000_000,
                   help="client trials at most (the record's arrays are this long)")
    p.add_argument("--accept-timeout-s", type=float, default=600.0,
                   help="how long to wait for the OpenSees client [s]")
    p.add_argument("--client-timeout-s", type=float, default=60.0,
                   help="a client silent this long has vanished: abort, slave safe [s]")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value")
    p.set_defaults(fn=cmd_openfresco_site)
