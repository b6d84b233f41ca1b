"""``rths certs``, the generated access control, the secure config and the daemons' refusal to
listen in the open without TLS (no network: files, pure functions and the CLI)."""

import shutil
import stat
import subprocess

import pytest
from cryptography import x509
from cryptography.x509.oid import NameOID

from protocol.access_control import (
    SecurityError,
    acl_config,
    tls_endpoint,
    tls_files,
    usrpwd,
)
from rths.certs import CertError, common_name
from rths.cli import main
from rths.nodes import insecure_listen
from rths_core.config import ConfigError, load_config

NODES = ("master", "actuator", "table", "recorder", "console")


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    d = tmp_path_factory.mktemp("lab") / "certs"
    assert main(["certs", "init", str(d), "--host", "table=10.0.0.3",
                 "--host", "table=lab-b.example"]) == 0
    assert main(["certs", "add", str(d), "rogue"]) == 0
    return d


def _toml(d):
    return "{" + ", ".join(f"{k} = '{v}'" for k, v in d.items()) + "}"


def _load(p):
    return x509.load_pem_x509_certificate(p.read_bytes())


def test_init_makes_a_ca_and_one_cert_per_node_with_its_name(lab):
    ca = _load(lab / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for n in (*NODES, "rogue"):
        cert = _load(lab / f"{n}.pem")
        assert common_name(lab / f"{n}.pem") == n
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == n
        assert cert.issuer == ca.subject
        cert.verify_directly_issued_by(ca)  # signature, issuer, validity: raises if not
        assert stat.S_IMODE((lab / f"{n}.key").stat().st_mode) == 0o600
    assert stat.S_IMODE((lab / "ca.key").stat().st_mode) == 0o600
    san = _load(lab / "table.pem").extensions.get_extension_for_class(
        x509.SubjectAlternativeName).value
    assert set(san.get_values_for_type(x509.DNSName)) == {"localhost", "lab-b.example"}
    assert {str(a) for a in san.get_values_for_type(x509.IPAddress)} == {"127.0.0.1",
                                                                          "10.0.0.3"}


@pytest.mark.skipif(shutil.which("openssl") is None, reason="no openssl binary")
def test_openssl_verifies_every_node_cert_against_the_lab_ca(lab):
    for n in (*NODES, "rogue"):
        out = subprocess.run(["openssl", "verify", "-CAfile", str(lab / "ca.pem"),
                              str(lab / f"{n}.pem")], capture_output=True, text=True)
        assert out.returncode == 0 and out.stdout.strip().endswith("OK"), out.stderr
    # and a certificate of another CA does not verify
    other = lab.parent / "other"
    assert main(["certs", "init", str(other)]) == 0
    out = subprocess.run(["openssl", "verify", "-CAfile", str(lab / "ca.pem"),
                          str(other / "master.pem")], capture_output=True, text=True)
    assert out.returncode != 0


def test_init_refuses_an_existing_ca_and_add_needs_one(lab, tmp_path, capsys):
    assert main(["certs", "init", str(lab)]) == 1
    assert "a CA exists already" in capsys.readouterr().err
    assert main(["certs", "add", str(tmp_path / "nothing"), "table2"]) == 1
    assert "run `rths certs init" in capsys.readouterr().err
    assert main(["certs", "add", str(lab), "bad/name"]) == 1
    with pytest.raises(CertError):
        from rths.certs import parse_hosts
        parse_hosts(["10.0.0.3"])


def test_acl_is_generated_from_the_node_names():
    acl = acl_config(["master", "actuator", "table", "table2", "recorder"])
    assert acl["enabled"] and acl["default_permission"] == "deny"
    cns = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert sorted(v[0] for v in cns.values()) == sorted(  # the console is always a subject
        ["master", "actuator", "table", "table2", "recorder", "console"])
    rules = {r["id"]: r for r in acl["rules"]}

    def puts(node):
        pol = next(p for p in acl["policies"] if p["subjects"] == [f"cn-{node}"])
        return sorted(k for rid in pol["rules"] for k in rules[rid]["key_exprs"]
                      if "put" in rules[rid]["messages"] and "ingress" in rules[rid]["flows"])

    assert puts("master") == ["rths/*/*/target", "rths/*/master/**"]
    assert puts("actuator") == ["rths/*/actuator/feedback", "rths/*/actuator/status"]
    assert puts("table2") == ["rths/*/table2/feedback", "rths/*/table2/status"]
    assert puts("recorder") == []
    assert puts("console") == ["rths/*/console/arm", "rths/*/console/start",
                               "rths/*/console/stop"]
    # egress only towards the known nodes
    egress = [r for r in acl["rules"] if "egress" in r["flows"]]
    assert len(egress) == 1
    pol = next(p for p in acl["policies"] if p["rules"] == [egress[0]["id"]])
    assert len(pol["subjects"]) == 6
    with pytest.raises(SecurityError):
        acl_config(["actuator", "table"])


def _matches(expr: str, key: str) -> bool:
    """Zenoh key expression ``expr`` (``*`` one chunk, ``**`` any number) matches ``key``."""
    e, k = expr.split("/"), key.split("/")
    if not e:
        return not k
    if e[0] == "**":
        return any(_matches("/".join(e[1:]), "/".join(k[i:])) for i in range(len(k) + 1)) \
            if len(e) > 1 else True
    if not k or k == [""]:
        return False
    return (e[0] == "*" or e[0] == k[0]) and (
        _matches("/".join(e[1:]), "/".join(k[1:])) if len(e) > 1 else len(k) == 1)


def _allowed(acl: dict, node: str, message: str, key: str) -> bool:
    """Does the ACL let a peer whose certificate names ``node`` send ``message`` on ``key``
    (ingress)?"""
    rules = {r["id"]: r for r in acl["rules"]}
    pols = [p for p in acl["policies"] if f"cn-{node}" in p["subjects"]]
    return any(message in rules[rid]["messages"] and "ingress" in rules[rid]["flows"]
               and any(_matches(x, key) for x in rules[rid]["key_exprs"])
               for p in pols for rid in p["rules"])


def test_acl_each_node_writes_only_its_own_keys_and_only_the_master_queries_the_receipt():
    nodes = ["master", "actuator", "table", "recorder"]
    acl = acl_config(nodes)
    assert _matches("rths/*/table/**", "rths/r1/table/hello")
    assert not _matches("rths/*/table/**", "rths/r1/actuator/hello")
    for me in ("actuator", "table"):
        for other in nodes:
            mine = other == me
            assert _allowed(acl, me, "put", f"rths/r1/{other}/status") is mine, (me, other)
            assert _allowed(acl, me, "put", f"rths/r1/{other}/feedback") is mine, (me, other)
            assert _allowed(acl, me, "reply", f"rths/r1/{other}/hello") is mine, (me, other)
            assert _allowed(acl, me, "liveliness_token", f"rths/r1/{other}/alive") is mine
        assert not _allowed(acl, me, "put", "rths/r1/actuator/target")
        assert not _allowed(acl, me, "put", "rths/r1/slaves/target")
    for me in nodes:  # every node holds its own liveliness token, nobody another's
        for other in nodes:
            assert _allowed(acl, me, "liveliness_token", f"rths/r1/{other}/alive") is (
                me == other)
    # rths/<run>/recorder/receipt: only the master may query it, only the recorder reply
    receipt = "rths/r1/recorder/receipt"
    assert [n for n in nodes if _allowed(acl, n, "query", receipt)] == ["master"]
    assert [n for n in nodes if _allowed(acl, n, "reply", receipt)] == ["recorder"]
    assert [n for n in nodes if _allowed(acl, n, "declare_queryable", receipt)] == ["recorder"]
    assert not _allowed(acl, "rogue", "query", receipt)


def test_certs_init_default_folder_and_refusal_inside_a_git_work_tree(tmp_path, monkeypatch,
                                                                      capsys):
    from rths.certs import default_dir
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "cfg"))
    assert default_dir() == tmp_path / "cfg" / "rths" / "lab-certs"
    assert main(["certs", "init"]) == 0
    d = default_dir()
    assert (d / "ca.key").is_file() and stat.S_IMODE(d.stat().st_mode) == 0o700
    assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 for f in d.glob("*.key"))
    repo = tmp_path / "repo"
    (repo / ".git").mkdir(parents=True)
    assert main(["certs", "init", str(repo / "lab-certs")]) == 1
    err = capsys.readouterr().err
    assert "inside the git work tree" in err and "--in-repo" in err
    assert not (repo / "lab-certs").exists()
    assert main(["certs", "init", str(repo / "lab-certs"), "--in-repo"]) == 0
    # --nodes names what to certify (a router for `rths router --tls-dir`); --exist-ok keeps
    # an existing CA (a second `docker compose up`) instead of failing
    lab2 = tmp_path / "lab2"
    assert main(["certs", "init", str(lab2), "--nodes", "master,table,router",
                 "--host", "router=router"]) == 0
    assert sorted(p.stem for p in lab2.glob("*.pem")) == ["ca", "master", "router", "table"]
    ca = (lab2 / "ca.key").read_bytes()
    assert main(["certs", "init", str(lab2)]) == 1
    assert main(["certs", "init", str(lab2), "--exist-ok"]) == 0
    assert (lab2 / "ca.key").read_bytes() == ca
    assert main(["certs", "init", str(tmp_path / "lab3"), "--nodes", "master,bad/name"]) == 1
    # and this repository ignores lab-certs/
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    assert "lab-certs/" in (root / ".gitignore").read_text().split()


def test_tls_endpoints_files_and_auth(lab, tmp_path):
    assert tls_endpoint("tcp/10.0.0.3:7449") == "tls/10.0.0.3:7449"
    assert tls_endpoint("tls/[::1]:7449") == "tls/[::1]:7449"
    with pytest.raises(SecurityError, match="tcp/ or tls/"):
        tls_endpoint("udp/10.0.0.3:7449")
    f = tls_files(lab, "table")
    assert f["listen_certificate"].endswith("table.pem")
    assert f["connect_private_key"].endswith("table.key")
    with pytest.raises(SecurityError, match="rths certs add"):
        tls_files(lab, "table3")
    pw = tmp_path / "users.txt"
    pw.write_text("master:m-secret\nactuator:a-secret\n")
    assert usrpwd(pw, "actuator") == {"user": "actuator", "password": "a-secret",
                                      "dictionary_file": str(pw.resolve())}
    with pytest.raises(SecurityError, match="no 'user:password' line"):
        usrpwd(pw, "table")
    with pytest.raises(ConfigError, match="auth_file needs tls_dir"):
        load_config(None, [f"network.security.auth_file='{pw}'"])


def test_daemon_refuses_to_start_without_tls_even_on_loopback(capsys, lab):
    code = main(["node", "actuator", "--run-id", "x", "--endpoint",
                 "actuator=tcp/0.0.0.0:17999"])
    err = capsys.readouterr().err
    assert code == 1
    assert "refusing to start" in err and "tcp/0.0.0.0:17999 without TLS" in err
    assert "--insecure" in err and "tls_dir" in err
    assert "Traceback" not in err

    def with_ep(ep, *sets):
        eps = {"master": "tcp/127.0.0.1:7447", "actuator": ep, "table": "tcp/127.0.0.1:7449",
               "recorder": "tcp/127.0.0.1:7450"}
        return load_config(None, [f"network.endpoints={_toml(eps)}", *sets])

    assert insecure_listen(with_ep("tcp/10.0.0.2:7448"), "actuator")
    for ep in ("tcp/0.0.0.0:7448", "tcp/127.0.0.1:7448"):
        assert insecure_listen(with_ep(ep, f"network.security.tls_dir='{lab}'"),
                               "actuator") is None, ep
    # loopback is no exception: any local user (or a container sharing the host's network)
    # reaches it
    for ep in ("tcp/127.0.0.1:7448", "tcp/localhost:7448", "tcp/[::1]:7448"):
        assert "without TLS" in insecure_listen(with_ep(ep), "actuator"), ep
    client = load_config(None, ['network.mode="client"',
                                'network.connect=["tcp/127.0.0.1:7447"]'])
    assert "connect to tcp/127.0.0.1:7447 without TLS" in insecure_listen(client, "table")
    # on loopback too, through the CLI (every daemon: a site, the recorder, the master)
    for role in ("table", "recorder", "master"):
        code = main(["node", role, "--run-id", "x"])
        err = capsys.readouterr().err
        assert code == 1 and "refusing to start" in err and "--insecure" in err, (role, err)
    code = main(["master", "--run-id", "x"])
    assert code == 1 and "refusing to start" in capsys.readouterr().err
    # the router: no TLS, no start, loopback included
    with pytest.raises(ConfigError, match="without TLS"):
        from rths.router import run_router
        run_router(["tcp/127.0.0.1:17998"], [])
    with pytest.raises(CertError):
        from rths.certs import make_node_cert
        make_node_cert(lab, "")


def test_acl_the_console_may_put_exactly_arm_start_stop_and_nobody_else_may():
    nodes = ["master", "actuator", "table", "recorder"]
    acl = acl_config(nodes)
    ops = [f"rths/r1/console/{a}" for a in ("arm", "start", "stop")]
    for k in ops:
        assert _allowed(acl, "console", "put", k)
        for other in (*nodes, "rogue"):
            assert not _allowed(acl, other, "put", k), (other, k)
    for k in ("rths/r1/actuator/target", "rths/r1/slaves/target", "rths/r1/master/state",
              "rths/r1/table/status", "rths/r1/console/abort", "rths/r1/console/end"):
        assert not _allowed(acl, "console", "put", k), k
    assert not _allowed(acl, "console", "query", "rths/r1/recorder/receipt")
    assert _allowed(acl, "console", "query", "rths/r1/table/hello")  # the pre-test view
    assert _allowed(acl, "console", "declare_subscriber", "rths/r1/master/log")
