"""Ideal sites for ``rths simulate``: the specimen is deformed exactly to the target and the
table reproduces it exactly; the emulated specimen (RC column or linear) and the emulated AMD
(with its limits) still give the forces. Same ``SlaveLoop`` interface as the servo loops
(``step`` fills ``out`` in ``protocol.messages.FEEDBACK_VALUES`` order), no delay, no noise.
Each kind's ideal site is its registry entry's (``rths_slave.kinds``)."""

from __future__ import annotations

from rths_slave.kinds import ideal_loop

__all__ = ["ideal_loop"]
