"""A lab certificate authority for Zenoh's mutual TLS (``rths certs init|add``).

``init DIR`` writes ``ca.pem`` / ``ca.key`` and, per node (master, actuator, table, recorder),
``<node>.pem`` / ``<node>.key``: an ECDSA P-256 key and a certificate signed by the CA whose
common name is the node name (Zenoh's access control matches subjects on it) and whose
subject alternative names are ``localhost``, ``127.0.0.1`` and the node's ``--host`` entries
(Zenoh checks the listener's name against the address it connects to). ``add DIR NAME`` signs
one more node with the existing CA. Private keys are written with mode 0600, a new folder
with 0700. ``init`` without DIR writes to ``$XDG_CONFIG_HOME/rths/lab-certs`` (default
``~/.config/rths/lab-certs``); a DIR inside a git work tree is refused unless ``--in-repo``
(a ``ca.key`` must not end up in a repository).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported where used: every node builds the CLI's parser, which names us
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric import ec

# console: the operator console (`rths console`), allowed exactly arm / start / stop
DEFAULT_NODES = ("master", "actuator", "table", "recorder", "console")
CA_DAYS = 3650
NODE_DAYS = 825
_BAD_NAME = set("/\\*$#?@ \t.")


class CertError(ValueError):
    """A certificate folder or name that cannot be used (the message says which and why)."""


def default_dir() -> Path:
    """Where ``rths certs init`` writes without DIR: ``$XDG_CONFIG_HOME/rths/lab-certs``."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "rths" / "lab-certs"


def git_work_tree(path: Path) -> Path | None:
    """The root of the git work tree holding ``path`` (or what it would be), else None."""
    p = Path(path).expanduser().resolve()
    for d in (p, *p.parents):
        if (d / ".git").exists():
            return d
    return None


def _check_name(name: str) -> str:
    if not name or set(name) & _BAD_NAME:
        raise CertError(f"node name {name!r} must be non-empty and free of / * $ # ? @ . "
                        "and spaces (it is a key chunk and the certificate's common name)")
    return name


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    from cryptography.hazmat.primitives import serialization  # noqa: PLC0415
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)  # an existing file keeps its mode on O_CREAT: set it


def _write_cert(path: Path, cert: x509.Certificate) -> None:
    from cryptography.hazmat.primitives import serialization  # noqa: PLC0415
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def _san(hosts: list[str]) -> x509.SubjectAlternativeName:
    from cryptography import x509  # noqa: PLC0415
    names: list[x509.GeneralName] = []
    for h in ["localhost", "127.0.0.1", *hosts]:
        try:
            gn: x509.GeneralName = x509.IPAddress(ipaddress.ip_address(h))
        except ValueError:
            gn = x509.DNSName(h)
        if gn not in names:
            names.append(gn)
    return x509.SubjectAlternativeName(names)


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)  # tolerate small clock skew


def make_ca(directory: Path, name: str = "rths lab CA") -> None:
    from cryptography import x509  # noqa: PLC0415
    from cryptography.hazmat.primitives import hashes  # noqa: PLC0415
    from cryptography.hazmat.primitives.asymmetric import ec  # noqa: PLC0415
    from cryptography.x509.oid import NameOID  # noqa: PLC0415
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(_now()).not_valid_after(_now() + dt.timedelta(days=CA_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True,
                                         crl_sign=True, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    _write_key(directory / "ca.key", key)
    _write_cert(directory / "ca.pem", cert)


def _load_ca(directory: Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    from cryptography import x509  # noqa: PLC0415
    from cryptography.hazmat.primitives import serialization  # noqa: PLC0415
    from cryptography.hazmat.primitives.asymmetric import ec  # noqa: PLC0415
    try:
        cert = x509.load_pem_x509_certificate((directory / "ca.pem").read_bytes())
        key = serialization.load_pem_private_key((directory / "ca.key").read_bytes(), None)
    except OSError as exc:
        raise CertError(f"{directory}: no lab CA ({exc.strerror}: {exc.filename}); "
                        f"run `rths certs init {directory}` first") from None
    except ValueError as exc:
        raise CertError(f"{directory}: ca.pem/ca.key unreadable: {exc}") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise CertError(f"{directory}/ca.key: not an EC key")
    return cert, key


def make_node_cert(directory: Path, name: str, hosts: list[str] | None = None) -> Path:
    """Sign ``<name>.pem`` / ``<name>.key`` with the CA in ``directory``; returns the cert path."""
    from cryptography import x509  # noqa: PLC0415
    from cryptography.hazmat.primitives import hashes  # noqa: PLC0415
    from cryptography.hazmat.primitives.asymmetric import ec  # noqa: PLC0415
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID  # noqa: PLC0415
    _check_name(name)
    ca_cert, ca_key = _load_ca(directory)
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
            .issuer_name(ca_cert.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(_now()).not_valid_after(_now() + dt.timedelta(days=NODE_DAYS))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(_san(list(hosts or [])), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
    _write_key(directory / f"{name}.key", key)
    path = directory / f"{name}.pem"
    _write_cert(path, cert)
    return path


def parse_hosts(items: list[str]) -> dict[str, list[str]]:
    """``["table=10.0.0.3", "table=lab-b.example"]`` -> ``{"table": [...]}``."""
    out: dict[str, list[str]] = {}
    for it in items:
        node, sep, host = it.partition("=")
        if not sep or not node or not host:
            raise CertError(f"--host {it!r}: expected NODE=HOST (an IP address or DNS name)")
        out.setdefault(_check_name(node), []).append(host)
    return out


def init_lab(directory: Path, hosts: dict[str, list[str]] | None = None,
             nodes: tuple[str, ...] = DEFAULT_NODES) -> list[Path]:
    """A new CA and one certificate per node; refuses to overwrite an existing CA."""
    directory = Path(directory)
    if (directory / "ca.key").exists():
        raise CertError(f"{directory}: a CA exists already (ca.key); use `rths certs add` "
                        "for more nodes, or choose an empty folder")
    hosts = hosts or {}
    unknown = set(hosts) - set(nodes)
    if unknown:
        raise CertError(f"--host for unknown node(s) {sorted(unknown)}; init makes "
                        f"{', '.join(nodes)} (use `rths certs add DIR NAME` for others)")
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    make_ca(directory)
    return [directory / "ca.pem"] + [make_node_cert(directory, n, hosts.get(n)) for n in nodes]


def common_name(cert_path: Path) -> str:
    from cryptography import x509  # noqa: PLC0415
    from cryptography.x509.oid import NameOID  # noqa: PLC0415
    cert = x509.load_pem_x509_certificate(Path(cert_path).read_bytes())
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def add_certs_parser(sub) -> None:
    p = sub.add_parser("certs", help="lab CA and per-node certificates for mutual TLS")
    csub = p.add_subparsers(dest="what", required=True)
    q = csub.add_parser("init", help="new CA (ca.pem, ca.key) + master, actuator, table, "
                                     "recorder certificates")
    q.add_argument("dir", type=Path, nargs="?", default=None,
                   help="folder (default: $XDG_CONFIG_HOME/rths/lab-certs, i.e. "
                        "~/.config/rths/lab-certs)")
    q.add_argument("--in-repo", action="store_true",
                   help="allow DIR inside a git work tree (the CA key would sit in it)")
    q.add_argument("--nodes", default=",".join(DEFAULT_NODES),
                   help="comma-separated node names to certify (default "
                        f"{','.join(DEFAULT_NODES)}; add router for `rths router --tls-dir`)")
    q.add_argument("--exist-ok", action="store_true",
                   help="a CA in DIR already: keep it and its certificates, exit 0")
    q.add_argument("--host", action="append", default=[], metavar="NODE=HOST",
                   help="extra address of a node's certificate, e.g. table=10.0.0.3")
    q.set_defaults(fn=_cmd_certs)
    q = csub.add_parser("add", help="one more node certificate signed by the CA in DIR")
    q.add_argument("dir", type=Path)
    q.add_argument("name")
    q.add_argument("--host", action="append", default=[], metavar="HOST",
                   help="extra address of this node (IP or DNS name)")
    q.set_defaults(fn=_cmd_certs)


def _cmd_certs(args) -> int:
    try:
        if args.what == "init":
            d = args.dir if args.dir is not None else default_dir()
            repo = git_work_tree(d)
            if repo is not None and not args.in_repo:
                raise CertError(f"{d} is inside the git work tree {repo}: the CA key must not "
                                "end up in a repository. Choose a folder outside it (default "
                                f"{default_dir()}), or pass --in-repo (and git-ignore it)")
            if args.exist_ok and (Path(d) / "ca.key").exists():
                print(f"{d}: a lab CA exists already; kept", file=sys.stderr)
                return 0
            nodes = tuple(n.strip() for n in args.nodes.split(",") if n.strip())
            files = init_lab(d, parse_hosts(args.host), nodes=tuple(map(_check_name, nodes)))
        else:
            files = [make_node_cert(args.dir, args.name, args.host)]
    except CertError as exc:
        print(f"rths: {exc}", file=sys.stderr)
        return 1
    for f in files:
        key = f.with_suffix(".key")
        print(f"{f}  {key}  CN={common_name(f)}")
    return 0
