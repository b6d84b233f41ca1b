"""``rths status NODE CONFIG``: ask a node for its hello (state, run, pid, host) — a health
check for containers and scripts. Exit 0 when it answers, 1 when it does not. With
``network.security.tls_dir`` it connects by mutual TLS like every node, with the certificate of
``--as`` (default: the node asked about; any node of the config may query hellos)."""

from __future__ import annotations

import json
import sys

from rths_core.config import Config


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
                 as_json: bool = False, identity: str | None = None) -> int:
    from protocol import keys
    from protocol.access_control import SecurityError, tls_endpoint
    from protocol.codec import DecodeError, decode, to_model
    from protocol.messages import Hello
    from protocol.zenoh_transport import ZenohTransport, secure_config
    from rths_master.handshake import hello_info

    eps = status_connect(cfg, node, list(connect or []))
    sec = cfg.network.security
    conf = None
    if sec.tls_dir:  # as every node: mutual TLS (a missing certificate is a clear error)
        eps = [tls_endpoint(e) for e in eps]
        conf = secure_config(identity or node, list(cfg.network.endpoints), [], eps,
                             sec.tls_dir, sec.auth_file, mode="client", acl=False)
    try:
        t = ZenohTransport([], eps, conf, mode="client", secure=conf is not None)
    except SecurityError:  # no session: nothing listens there (or TLS refused us)
        print(f"rths: {node}: no answer (down or unreachable at {', '.join(eps)})",
              file=sys.stderr)
        return 1
    with t:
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
    print(f"rths: {node}: no answer within {timeout_s:g} s (down or unreachable at "
          f"{', '.join(eps)})", file=sys.stderr)
    return 1
