"""The wire contract: key expressions, versioned messages, codec, handshake, transports.

This package is the only code that imports zenoh (in ``protocol.zenoh_transport``).
"""

PROTOCOL_VERSION = 3
