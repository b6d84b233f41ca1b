"""The pace of a test as the master's ``arm`` tells it to the slaves (``Control.reason``)."""

from __future__ import annotations

ARM_PACE_PREFIX = "pace="  # Control(command="arm", reason="pace=realtime")


def arm_reason(pace: str) -> str:
    """The reason of the master's ``arm`` that tells the slaves the pace of the test."""
    return f"{ARM_PACE_PREFIX}{pace}"
