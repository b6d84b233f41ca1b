"""The units a person reads: quantity -> display unit, for summaries, ``rths info``, reports,
exports and figures. SI stays on the wire and in the recording; only what is shown changes.

A *quantity* is one of ``disp``, ``vel``, ``accel``, ``force``, ``time`` (durations, latencies,
delays, Δt) and ``t`` (the simulated time axis). Every field's SI unit names its quantity
(``m`` disp, ``m/s`` vel, ``m/s^2`` accel, ``N`` force, ``s``/``ns`` time; the fields' name
suffixes ``_m``, ``_mps``, ``_mps2``, ``_n``, ``_s``, ``_ns``, see :mod:`recordings.streams`).

    shown = si_value · factor(si_unit) / factor(display unit)     (factor: to SI)

Systems (``--units``): ``si`` (m, m/s, m/s², N, s; the default), ``lab`` (mm, mm/s, m/s², kN,
ms; the time axis stays in s), or a per-quantity map ``disp=mm,force=kN`` (on top of SI, or
``lab,disp=cm`` on top of lab).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

__all__ = ["LAB", "QUANTITIES", "SI", "UnitError", "Units", "parse_units", "quantity_of"]

# quantity -> {unit: factor to SI}; the first unit is the SI one
_TO_SI: dict[str, dict[str, float]] = {
    "disp": {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "um": 1e-6, "in": 0.0254},
    "vel": {"m/s": 1.0, "mm/s": 1e-3, "cm/s": 1e-2, "in/s": 0.0254},
    "accel": {"m/s^2": 1.0, "mm/s^2": 1e-3, "cm/s^2": 1e-2, "g": 9.80665},
    "force": {"N": 1.0, "kN": 1e3, "MN": 1e6, "kip": 4448.2216152605},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9},
    "t": {"s": 1.0, "ms": 1e-3},
}
QUANTITIES = tuple(_TO_SI)
_DESCRIBE = {"disp": "displacement, drift, stroke", "vel": "velocity",
             "accel": "acceleration", "force": "force", "time": "durations and latencies",
             "t": "the simulated time axis"}
# an SI unit as the fields name it -> its quantity
_SI_UNIT_QUANTITY = {"m": "disp", "m/s": "vel", "m/s^2": "accel", "N": "force", "s": "time",
                     "ns": "time"}
# how a unit is printed (unicode superscripts in text; mathtext in figures)
_PRETTY = {"m/s^2": "m/s²", "mm/s^2": "mm/s²", "cm/s^2": "cm/s²", "um": "µm", "us": "µs"}
_MATH = {"m/s^2": r"m/s$^2$", "mm/s^2": r"mm/s$^2$", "cm/s^2": r"cm/s$^2$", "um": r"$\mu$m",
         "us": r"$\mu$s"}


class UnitError(ValueError):
    """A units option that names an unknown system, quantity or unit."""


def quantity_of(si_unit: str) -> str | None:
    """The quantity of an SI unit as the fields carry it (``"m"`` -> ``"disp"``), or None."""
    return _SI_UNIT_QUANTITY.get(si_unit)


@dataclass(frozen=True)
class Units:
    """Display unit per quantity (``units["disp"] == "mm"``); SI where not given."""

    chosen: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    name: str = "si"

    def unit(self, quantity: str) -> str:
        """The display unit of ``quantity``."""
        if quantity not in _TO_SI:
            raise UnitError(f"unknown quantity {quantity!r}; one of {', '.join(QUANTITIES)}")
        return self.chosen.get(quantity, next(iter(_TO_SI[quantity])))

    def factor(self, quantity: str, from_unit: str | None = None) -> float:
        """Multiply a value in ``from_unit`` (default: the SI unit) by this to show it."""
        table = _TO_SI[quantity]
        src = table[from_unit] if from_unit else 1.0
        return src / table[self.unit(quantity)]

    def show(self, value, quantity: str, from_unit: str | None = None):
        """``value`` (SI, or ``from_unit``) in the display unit (floats or numpy arrays)."""
        return value * self.factor(quantity, from_unit)

    def of_si(self, si_unit: str) -> tuple[float, str]:
        """(factor, display unit) of a field carried in ``si_unit`` (``"ns"``, ``"N"``, ...);
        a quantity this system does not choose a unit for, or a unit that is not a quantity's
        (``"Hz"``, ``""``): (1, ``si_unit``), the field as recorded (``t_ns`` stays in ns in
        SI)."""
        q = quantity_of(si_unit)
        if q is None or q not in self.chosen:
            return 1.0, si_unit
        return self.factor(q, si_unit), self.unit(q)

    def text(self, quantity: str) -> str:
        """The display unit for plain text (``m/s²``)."""
        u = self.unit(quantity)
        return _PRETTY.get(u, u)

    def math(self, quantity: str) -> str:
        """The display unit for a matplotlib label (mathtext where needed)."""
        u = self.unit(quantity)
        return _MATH.get(u, u)

    def fmt(self, value_si: float, quantity: str, digits: int = 4) -> str:
        """``"12.35 mm"``: an SI value in the display unit, ``digits`` significant."""
        return f"{self.show(value_si, quantity):.{digits}g} {self.text(quantity)}"

    def describe(self) -> str:
        """``disp mm, vel mm/s, ...``: the display unit of every quantity."""
        return ", ".join(f"{q} {self.text(q)}" for q in QUANTITIES)


SI = Units()
LAB = Units(MappingProxyType({"disp": "mm", "vel": "mm/s", "accel": "m/s^2", "force": "kN",
                              "time": "ms", "t": "s"}), "lab")
_SYSTEMS = {"si": SI, "lab": LAB}


def parse_units(text: str | Units | None) -> Units:
    """``"si"``, ``"lab"``, ``"disp=mm,force=kN"`` or ``"lab,disp=cm"`` -> :class:`Units`.

    Raises :class:`UnitError` naming the known systems, quantities or units."""
    if isinstance(text, Units):
        return text
    if text is None or not text.strip():
        return SI
    parts = [p.strip() for p in text.split(",") if p.strip()]
    base = SI
    if parts and "=" not in parts[0]:
        name = parts.pop(0).lower()
        if name not in _SYSTEMS:
            raise UnitError(f"--units {text!r}: unknown system {name!r}; use si, lab or a map "
                            f"such as disp=mm,force=kN")
        base = _SYSTEMS[name]
    if not parts:
        return base
    chosen = dict(base.chosen)
    for p in parts:
        q, sep, u = (s.strip() for s in p.partition("="))
        if not sep:
            raise UnitError(f"--units {text!r}: {p!r} is not quantity=unit (e.g. disp=mm)")
        if q not in _TO_SI:
            raise UnitError(f"--units {text!r}: unknown quantity {q!r}; one of "
                            + ", ".join(f"{k} ({_DESCRIBE[k]})" for k in QUANTITIES))
        unit = {"m/s2": "m/s^2", "mm/s2": "mm/s^2", "cm/s2": "cm/s^2", "m/s²": "m/s^2",
                "µm": "um", "µs": "us"}.get(u, u)
        if unit not in _TO_SI[q]:
            raise UnitError(f"--units {text!r}: {u!r} is not a unit of {q}; one of "
                            f"{', '.join(_TO_SI[q])}")
        chosen[q] = unit
    return Units(MappingProxyType(chosen), text.strip())
