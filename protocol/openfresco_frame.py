"""OpenFresco's remote-site byte layout, as OpenSees's ``genericClient`` element speaks it over
TCP (docs/opensees.md, "OpenFresco on the wire"). Learnt from OpenSees's
SRC/element/generic/GenericClient.cpp and SRC/actor/channel/TCP_Socket.cpp; no code of theirs.

The client connects and sends once the set-up: 11 int32 (``SETUP_FIELDS``), the sizes of the
control (trial) and data-acquisition vectors and ``data_size``. Every message after it is
``data_size`` float64 in both directions; the client's message carries its action code in
[0] (``ACTIONS``), the trial response after it (``TRIAL_ORDER``: disp, vel, accel, force, time,
each of its ctrl size). Answers carry no code: a force in [0 : n], a matrix n x n
column-major in [0 : n^2], the DAQ response (disp, vel, accel, force, time by the daq sizes).
Byte order: the client's own (TCP_Socket swaps nothing by default): little-endian on x86 and
ARM; a set-up that only makes sense big-endian is refused with that reason.

Pure: no sockets. ``decode_setup`` and ``Message.decode`` return a reason (``OK`` = "")
instead of raising, so garbage is a counted event.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

OK = ""
SETUP_FIELDS: tuple[tuple[str, str], ...] = (
    ("ctrl_disp", "trial displacements sent with setTrialResponse [m or rad]"),
    ("ctrl_vel", "trial velocities [m/s]"),
    ("ctrl_accel", "trial accelerations [m/s^2]"),
    ("ctrl_force", "trial forces [N] (genericClient: 0)"),
    ("ctrl_time", "trial time [s] (genericClient: 1, the domain's time)"),
    ("daq_disp", "measured displacements in getDaqResponse [m]"),
    ("daq_vel", "measured velocities [m/s]"),
    ("daq_accel", "measured accelerations [m/s^2]"),
    ("daq_force", "measured forces [N] (genericClient: its basic DOFs)"),
    ("daq_time", "measured time [s]"),
    ("data_size", "float64 per message from here on, both ways (>= 1 + 3 n + 1 and >= n^2)"),
)
SETUP = struct.Struct("<" + "i" * len(SETUP_FIELDS))
SETUP_BYTES = SETUP.size  # 44
MAX_DATA_SIZE = 1 << 16  # a larger set-up is garbage, not a model
MAX_DOFS = 64

ACTIONS: dict[int, tuple[str, str]] = {
    1: ("open", "open the site (OpenFresco's RemoteExpSite); no answer"),
    2: ("setup", "set up the site; no answer"),
    3: ("setTrialResponse", "the trial response follows in [1:]; no answer"),
    4: ("execute", "execute the trial (OpenFresco); no answer"),
    5: ("commitState", "the step is final; no answer"),
    6: ("getDaqResponse", "answer: disp, vel, accel, force, time (daq sizes)"),
    7: ("getDisp", "answer: measured displacements"),
    8: ("getVel", "answer: measured velocities"),
    9: ("getAccel", "answer: measured accelerations"),
    10: ("getForce", "answer: measured forces (the element's resisting force)"),
    11: ("getTime", "answer: the time of the measurement"),
    12: ("getInitialStiff", "answer: n x n initial stiffness, column-major"),
    13: ("getTangentStiff", "answer: n x n tangent stiffness, column-major"),
    14: ("getDamp", "answer: n x n damping matrix"),
    15: ("getMass", "answer: n x n mass matrix"),
    99: ("DIE", "the client is done: close; no answer"),
}
CODE = {name: code for code, (name, _) in ACTIONS.items()}
ANSWERED = frozenset(c for c, (_, what) in ACTIONS.items() if what.startswith("answer"))
TRIAL_ORDER = ("disp", "vel", "accel", "force", "time")


@dataclass(frozen=True)
class Setup:
    """The client's set-up: the sizes by name (``SETUP_FIELDS``)."""

    sizes: tuple[int, ...]

    def size(self, name: str) -> int:
        return self.sizes[[f for f, _ in SETUP_FIELDS].index(name)]

    @property
    def data_size(self) -> int:
        return self.sizes[-1]

    @property
    def n(self) -> int:
        """Basic DOFs: the trial displacements (= the measured forces)."""
        return self.size("ctrl_disp")

    def slices(self, part: str = "ctrl") -> dict[str, slice]:
        """Where each vector sits: ``ctrl`` in a setTrialResponse message (after the code),
        ``daq`` in a getDaqResponse answer."""
        out, i = {}, 1 if part == "ctrl" else 0
        for name in TRIAL_ORDER:
            k = self.size(f"{part}_{name}")
            out[name] = slice(i, i + k)
            i += k
        return out


def decode_setup(data: bytes, n_dofs: int | None = None) -> tuple[Setup | None, str]:
    """The 44-byte set-up, or (None, why not). ``n_dofs``: the basic DOFs the site has."""
    if len(data) != SETUP_BYTES:
        return None, f"set-up of {len(data)} bytes, not {SETUP_BYTES}"
    s, why = _checked(SETUP.unpack(data), n_dofs)
    if s is None and _checked(struct.unpack(">" + "i" * len(SETUP_FIELDS), data), n_dofs)[0]:
        return None, "a big-endian client: this site speaks little-endian only"
    return s, why


def _checked(sizes: tuple[int, ...], n_dofs: int | None) -> tuple[Setup | None, str]:
    if any(v < 0 for v in sizes) or sizes[-1] > MAX_DATA_SIZE:
        return None, f"set-up sizes {list(sizes)} are not sizes"
    s = Setup(tuple(sizes))
    n = s.n
    if not 1 <= n <= MAX_DOFS:
        return None, f"ctrl_disp = {n}: 1 .. {MAX_DOFS} basic DOFs"
    if n_dofs is not None and n != n_dofs:
        return None, f"the client has {n} basic DOF(s), this site {n_dofs}"
    if s.size("daq_force") not in (0, n):
        return None, f"daq_force = {s.size('daq_force')}: 0 or {n}"
    need = max(1 + sum(s.size(f"ctrl_{x}") for x in TRIAL_ORDER), n * n,
               sum(s.size(f"daq_{x}") for x in TRIAL_ORDER))
    if s.data_size < need:
        return None, f"data_size = {s.data_size}: these sizes need at least {need}"
    return s, OK


def encode_setup(sizes: dict[str, int]) -> bytes:
    """The set-up bytes for ``sizes`` by name (missing ones 0): what a client sends."""
    return SETUP.pack(*(int(sizes.get(name, 0)) for name, _ in SETUP_FIELDS))


class Message:
    """One ``data_size`` float64 message, its buffer allocated once."""

    __slots__ = ("setup", "nbytes", "fmt", "values", "buf")

    def __init__(self, setup: Setup) -> None:
        self.setup = setup
        self.nbytes = 8 * setup.data_size
        self.fmt = struct.Struct(f"<{setup.data_size}d")
        self.values = [0.0] * setup.data_size
        self.buf = bytearray(self.nbytes)

    def decode(self, data: bytes) -> tuple[int, str]:
        """(action code, OK) into ``values``, or (-1, why not): unknown code, non-finite value.
        A refused message leaves ``values`` as they were."""
        if len(data) != self.nbytes:
            return -1, f"message of {len(data)} bytes, not {self.nbytes}"
        v = self.fmt.unpack(data)
        code = v[0]
        if not (math.isfinite(code) and code == int(code) and int(code) in ACTIONS):
            return -1, f"unknown action code {code!r}"
        code = int(code)
        if code == CODE["setTrialResponse"] and not all(map(math.isfinite, v)):
            return -1, "setTrialResponse with a non-finite value"
        self.values[:] = v
        return code, OK

    def encode(self, values) -> bytes:
        """``values`` (at most data_size) first, zeros after: the answer's bytes."""
        vals = self.values
        k = len(values)
        vals[:k] = values
        for i in range(k, len(vals)):
            vals[i] = 0.0
        self.fmt.pack_into(self.buf, 0, *vals)
        return bytes(self.buf)


def doc_tables() -> str:
    """The docs' tables (docs/opensees.md), from the field and action lists."""
    rows = ["| offset | field | type | meaning |", "|---|---|---|---|"]
    rows += [f"| {4 * i} | `{name}` | int32 | {what} |"
             for i, (name, what) in enumerate(SETUP_FIELDS)]
    rows += ["", "| code | action | what |", "|---|---|---|"]
    rows += [f"| {c} | `{name}` | {what} |" for c, (name, what) in ACTIONS.items()]
    return "\n".join(rows)
