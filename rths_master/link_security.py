"""Whether a node reached the master over TLS, by what the master's own transport knows of the
link (Zenoh's ``session.info.links()``: the locator's protocol and the peer certificate's
identity), never by the node's own word (``Hello.insecure``) alone.

A node is insecure when its link is not TLS/QUIC *or* it says so itself. A node the master has
no direct link to (client mode: every node talks through the router) cannot be checked here:
it is ``unverified``, its own word is taken and the summary says so.
"""

from __future__ import annotations

from typing import Any

from protocol.transport import Transport

SECURE_PROTOCOLS = ("tls", "quic")  # Zenoh locators that are encrypted and authenticated


def hello_replies(t: Transport, selector: str, timeout_s: float) -> list[tuple[str, bytes, str]]:
    """(key, payload, replier's Zenoh id) of every answer to ``selector``; the id is "" on a
    transport that cannot tell (the in-process bus)."""
    return [(k, p, zid) for k, p, zid, _ in t.query_from(selector, timeout_s)]


def link_security(t: Transport, zid: str, claimed_insecure: bool) -> dict[str, Any]:
    """``{"insecure": bool, "verified": bool, "how": str}`` of the node whose session is
    ``zid``, from ``t``'s link to it (``Transport.link_to``)."""
    link = t.link_to(zid) if zid else None
    if link is None:
        if t.lowlatency:
            how = ("no transport check (network.lowlatency: Zenoh cannot list the links of "
                   "its low-latency transport): its own word")
        elif zid:
            how = "no direct link (through a router): its own word"
        else:
            how = "no transport check: its own word"
        return {"insecure": bool(claimed_insecure), "verified": False, "how": how}
    tls = link["protocol"] in SECURE_PROTOCOLS
    how = f"{link['protocol']} link {link['locator']}" + (
        f", certificate {link['auth']}" if link["auth"] else "")
    if claimed_insecure and tls:
        how += " (the node says insecure)"
    elif not claimed_insecure and not tls:
        how += " (the node says secure: not so)"
    return {"insecure": bool(claimed_insecure) or not tls, "verified": True, "how": how}
