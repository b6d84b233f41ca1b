"""``rths status NODE CONFIG``: ask a node for its hello (state, run, pid, host) — a health
check for containers and scripts. Exit 0 when it answers, 1 when it does not."""

from __future__ import annotations

import json
import sys

from rths.config import Config


def status_connect(cfg: Config, node: str, connect: list[str]) -> list[str]:
    """Where to ask: the given endpoints, else the config's routers (client mode), else the
    node's own endpoint (0.0.0.0 read as this host's loopback)."""
    if connect:
        return list(connect)
    if cfg.network.mode == "client":
        return list(cfg.network.connect)
    ep = cfg.network.endpoints.get(node)
    if ep is None:
        raise ValueError(f"no endpoint configured for node {node!r}: give --connect")
    return [ep.replace("0.0.0.0", "127.0.0.1")]


def query_status(cfg: Config, node: str, *, run_id: str | None = None,
                 connect: list[str] | None = None, timeout_s: float = 2.0,
                 as_json: bool = False) -> int:
    from protocol import keys
    from protocol.codec import DecodeError, decode, to_model
    from protocol.messages import Hello
    from protocol.zenoh_transport import ZenohTransport
    from rths_master.loop import hello_info

    eps = status_connect(cfg, node, list(connect or []))
    sec = cfg.network.security
    conf = None
    if sec.tls_dir:  # TLS daemons: ask with the node's own certificate (on its machine)
        from protocol.zenoh_transport import secure_config
        conf = secure_config(node, list(cfg.network.endpoints), [], eps, sec.tls_dir,
                             sec.auth_file, mode="client", acl=False)
    with ZenohTransport([], eps, conf, mode="client", secure=conf is not None) as t:
        answers = t.query(f"{keys.ROOT}/{run_id or '*'}/{node}/hello", timeout_s=timeout_s)
    for key, payload in answers:
        try:
            h = to_model(decode(payload, expect=Hello.TYPE_ID))
        except DecodeError:
            continue
        info = hello_info(h.info)
        run = keys.split(key)[0]
        out = {"node": h.node, "state": info.get("state", "?"), "run": info.get("run", run) or "-",
               "pid": h.pid, "host": h.host, "config_hash": h.config_hash,
               "insecure": h.insecure}
        if as_json:
            print(json.dumps(out))
        else:
            print(f"{h.node}: {out['state']} (run {out['run']}, pid {h.pid} on {h.host}, config "
                  f"{h.config_hash}{', INSECURE: no TLS' if h.insecure else ''})")
        return 0
    print(f"rths: {node}: no answer within {timeout_s:g} s via {', '.join(eps)}",
          file=sys.stderr)
    return 1
