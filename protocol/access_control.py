"""Zenoh settings for a secure lab: mutual TLS files and access control by certificate name.

Pure functions (no zenoh, no network): they return the values ``protocol.zenoh_transport``
inserts into a node's Zenoh config, so the policy can be read and unit-tested as data.

Who may do what is decided on **ingress**, by every node, from the common name of the peer's
certificate (Zenoh's ``access_control.subjects[].cert_common_names``; TLS proves the name):

=============  ====================================================================
``master``     put ``rths/*/*/target`` (every site's targets and lifecycle controls, and
               ``rths/<run>/slaves/target``) and ``rths/*/master/**`` (state, log, link, status);
               query anything of a run (handshake ``*/hello``)
site ``S``     put ``rths/*/S/feedback`` and ``rths/*/S/status`` only; answer on its own keys
``recorder``   no put at all; answer its own ``hello`` and ``rths/*/recorder/receipt``
               (only the master may query it), hold its liveliness token
``console``    put exactly the operator keys ``rths/*/console/arm``, ``.../start``,
               ``.../stop`` (``rths console``; always in the policy: a lab without a
               ``console`` certificate simply has no console)
=============  ====================================================================

Every node may write only keys under its own name (feedback, status, liveliness token, hello
and other replies under ``rths/*/<node>/``): the receiving code then takes a message's node
from its key (``rths_master.status_watch.StatusWatch``, the master's handshake), never from a field.

Every known node may subscribe to a run's keys (reading is not moving), declare its own
queryable and liveliness token, and query hellos and liveliness. Anything else, and anything
from a certificate whose name is not a node of the config, is denied
(``default_permission = "deny"``). Egress is allowed towards known nodes only, so a peer with
a CA-signed certificate of another name receives nothing either.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

MASTER = "master"
RECORDER = "recorder"
CONSOLE = "console"
OPERATOR_KEYS = tuple(f"rths/*/{CONSOLE}/{a}" for a in ("arm", "start", "stop"))
RUN = "rths/*"  # every run id: the policy does not depend on the run
# Largest message a node accepts (Zenoh's defragmentation limit, transport/link/rx); ours are
# < 2 KiB (a Hello with limits, a step's messages) except the master's Bundles to the
# recorder (< 16 KiB + one step: rths_master.exchange.BUNDLE_MAX_BYTES); anything bigger is
# dropped by Zenoh before it is handed to the application.
MAX_MESSAGE_BYTES = 65_536

_DECLARE = ["declare_subscriber", "declare_queryable", "liveliness_token",
            "liveliness_query", "declare_liveliness_subscriber"]
ALL_MESSAGES = ["put", "delete", "query", "reply", *_DECLARE]


class SecurityError(ValueError):
    """A secure config that cannot be used (missing certificate, unsupported endpoint)."""


def _rule(rid: str, messages: list[str], key_exprs: list[str],
          flows: tuple[str, ...] = ("ingress",)) -> dict:
    return {"id": rid, "messages": messages, "flows": list(flows), "permission": "allow",
            "key_exprs": key_exprs}


def _node_rules(node: str, role: str) -> list[dict]:
    """Allow rules (ingress) for messages coming from a peer whose certificate names ``node``."""
    own = f"{RUN}/{node}"
    common = [
        _rule(f"{node}-read", ["declare_subscriber"], [f"{RUN}/**"]),
        _rule(f"{node}-serve", ["declare_queryable", "reply"], [f"{own}/**"]),
        _rule(f"{node}-alive", ["liveliness_token"], [f"{own}/alive"]),
        _rule(f"{node}-watch", ["liveliness_query", "declare_liveliness_subscriber"],
              [f"{RUN}/*/alive"]),
        _rule(f"{node}-hello", ["query"], [f"{RUN}/*/hello"]),
    ]
    if role == "master":
        return common + [
            _rule(f"{node}-put", ["put"], [f"{RUN}/*/target", f"{RUN}/{MASTER}/**"]),
            _rule(f"{node}-query", ["query"], [f"{RUN}/**"]),
        ]
    if role == "site":
        return common + [_rule(f"{node}-put", ["put"], [f"{own}/feedback", f"{own}/status"])]
    if role == "console":
        return common + [_rule(f"{node}-put", ["put"], list(OPERATOR_KEYS))]
    return common  # recorder: nothing to put


def role_of(node: str) -> str:
    return {MASTER: "master", RECORDER: "recorder", CONSOLE: "console"}.get(node, "site")


def acl_config(nodes: Iterable[str]) -> dict:
    """Zenoh ``access_control`` section for a test whose nodes are ``nodes`` (the keys of
    ``network.endpoints``: master, recorder and any number of sites) and the ``console``."""
    names = sorted(set(nodes) | {CONSOLE})
    if MASTER not in names:
        raise SecurityError("access control needs a 'master' node")
    rules = [_rule("egress-to-nodes", ALL_MESSAGES, ["**"], flows=("egress",))]
    subjects = [{"id": f"cn-{n}", "cert_common_names": [n]} for n in names]
    policies = [{"id": "egress", "rules": ["egress-to-nodes"],
                 "subjects": [s["id"] for s in subjects]}]
    for n in names:
        node_rules = _node_rules(n, role_of(n))
        rules += node_rules
        policies.append({"id": f"from-{n}", "rules": [r["id"] for r in node_rules],
                         "subjects": [f"cn-{n}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def tls_files(tls_dir: str | Path, node: str) -> dict[str, str]:
    """Zenoh ``transport/link/tls`` paths of ``node`` in a folder made by ``rths certs``; the
    node's certificate serves both as listener and as connector (mutual TLS)."""
    d = Path(tls_dir).expanduser().resolve()
    files = {"root_ca_certificate": d / "ca.pem",
             "listen_certificate": d / f"{node}.pem", "listen_private_key": d / f"{node}.key",
             "connect_certificate": d / f"{node}.pem", "connect_private_key": d / f"{node}.key"}
    missing = sorted({str(p) for p in files.values() if not p.is_file()})
    if missing:
        raise SecurityError(f"network.security.tls_dir: missing {', '.join(missing)} "
                            f"(make them with `rths certs init {d}` or `rths certs add {d} "
                            f"{node}`)")
    return {k: str(v) for k, v in files.items()}


def tls_endpoint(endpoint: str) -> str:
    """``tcp/host:port`` -> ``tls/host:port`` (``tls/`` unchanged; other protocols refused)."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or proto not in ("tcp", "tls"):
        raise SecurityError(f"endpoint {endpoint!r}: TLS needs a tcp/ or tls/ endpoint")
    return f"tls/{rest}"


def usrpwd(auth_file: str | Path, node: str) -> dict[str, str]:
    """Zenoh ``transport/auth/usrpwd`` of ``node``: user = node name, its password from the
    ``user:password`` dictionary file (which also checks the peers' credentials)."""
    p = Path(auth_file).expanduser().resolve()
    try:
        lines = p.read_text().splitlines()
    except OSError as exc:
        raise SecurityError(f"network.security.auth_file: cannot read {p}: "
                            f"{exc.strerror}") from None
    for line in lines:
        user, sep, password = line.strip().partition(":")
        if sep and user == node and password:
            return {"user": node, "password": password, "dictionary_file": str(p)}
    raise SecurityError(f"network.security.auth_file {p}: no 'user:password' line for {node!r}")
