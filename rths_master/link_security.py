"""Whether a node reached the master over TLS, by what the master's own transport knows of the
link (Zenoh's ``session.info.links()``: the locator's protocol and the peer certificate's
identity), never by the node's own word (``Hello.insecure``) alone.

A node is insecure when its link is not TLS/QUIC *or* it says so itself. A node the master has
no direct link to (client mode: every node talks through the router) cannot be checked here:
it is ``unverified``, its own word is taken and the summary says so.
"""

from __future__ import annotations

from typing import Any

SECURE_PROTOCOLS = ("tls", "quic")  # Zenoh locators that are encrypted and authenticated


def hello_replies(t: Any, selector: str, timeout_s: float) -> list[tuple[str, bytes, str]]:
    """(key, payload, replier's Zenoh id) of every answer to ``selector``; the id is "" on a
    transport that cannot tell (the in-process bus)."""
    q = getattr(t, "query_from", None)
    if q is None:
        return [(k, p, "") for k, p in t.query(selector, timeout_s=timeout_s)]
    return [(k, p, zid) for k, p, zid, _ in q(selector, timeout_s)]


def link_security(t: Any, zid: str, claimed_insecure: bool) -> dict[str, Any]:
    """``{"insecure": bool, "verified": bool, "how": str}`` of the node whose session is
    ``zid``, from ``t``'s link to it (``ZenohTransport.link_to``)."""
    link = t.link_to(zid) if zid and hasattr(t, "link_to") else None
    if link is None:
        if getattr(t, "lowlatency", False):
            how = ("no transport check (network.lowlatency: Zenoh cannot list the links of "
                   "its low-latency transport): its own word")
        elif zid and hasattr(t, "link_to"):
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
