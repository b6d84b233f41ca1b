"""How the nodes reach each other (``[network]``): Zenoh peer or client mode, each node's
endpoint, mutual TLS and access control (``[network.security]``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from rths_core.config.base import _Frozen


def default_endpoints(nodes: list[str]) -> dict[str, str]:
    """Loopback endpoints on consecutive ports from 7447, in node order."""
    return {n: f"tcp/127.0.0.1:{7447 + i}" for i, n in enumerate(nodes)}


class SecurityConfig(_Frozen):
    """Zenoh's own mechanisms: mutual TLS and access control by certificate common name."""

    tls_dir: str = Field(
        "", description="folder made by `rths certs init` (ca.pem, <node>.pem, <node>.key); "
        "set: every endpoint becomes tls/host:port, mutual TLS, only the master may move a "
        "slave, each slave may only publish its own feedback and status. Relative to the "
        "working directory")
    auth_file: str = Field(
        "", description="optional Zenoh user/password dictionary (lines user:password) on top "
        "of TLS; each node authenticates as its node name")

    @model_validator(mode="after")
    def _auth_needs_tls(self) -> SecurityConfig:
        if self.auth_file and not self.tls_dir:
            raise ValueError("auth_file needs tls_dir: a password over plain TCP is readable")
        return self


class NetworkConfig(_Frozen):
    """Zenoh, multicast scouting off: peer mode over explicit endpoints (one LAN), or client
    mode through routers (``rths router``; labs on different networks, NAT)."""

    mode: Literal["peer", "client"] = Field(
        "peer", description="peer: each node listens on its endpoint and connects to the others; "
        "client: each node connects to the routers in `connect` and listens on nothing")
    connect: list[str] = Field(
        default_factory=list, description="client mode: router endpoints, e.g. "
        "[\"tcp/router.lab:7447\"] (the first that answers is used)")

    endpoints: dict[str, str] = Field(
        default_factory=lambda: default_endpoints(["master", "actuator", "table", "recorder"]),
        description="listen endpoint per node (master, every site, recorder); each node "
        "connects to all the others. Default: loopback ports from 7447 in the order master, "
        "sites, recorder")
    security: SecurityConfig = SecurityConfig()
    lowlatency: bool = Field(
        True, description="Zenoh's low-latency unicast transport between the nodes (QoS off; "
        "default): a put is written to the link from the publishing thread, no transmit queue "
        "and no transmit thread. Measured here against false: afap +12-30 %, 500 Hz round "
        "trip p50 -0.01 to -0.09 ms, the nodes' CPU per step about -30 %. Its costs: no "
        "priority lanes (the per-step Bundle and logs share the link with the targets, put "
        "after the exchange), and the master cannot list its links (Zenoh 1.10 panics), so a "
        "node's TLS is its own word (`link_security` says so; the secure session accepts TLS "
        "links only, with the run's certificates). false: Zenoh's default transport, its "
        "priority lanes and the master's own check of every link. Every node of a run should "
        "set it alike: a link to a session without it (a router, a console) falls back to the "
        "default transport")

    @field_validator("endpoints")
    @classmethod
    def _form(cls, v: dict[str, str]) -> dict[str, str]:
        for node, ep in v.items():
            if "/" not in ep:
                raise ValueError(f"{node}: endpoint {ep!r} is not of the form proto/host:port")
        return v

    @model_validator(mode="after")
    def _client_needs_router(self) -> NetworkConfig:
        if self.mode == "client" and not self.connect:
            raise ValueError("mode = \"client\" needs the router endpoints in network.connect")
        for ep in self.connect:
            if "/" not in ep:
                raise ValueError(f"connect: endpoint {ep!r} is not of the form proto/host:port")
        return self
