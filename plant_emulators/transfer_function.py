"""Continuous transfer function with input dead time, discretized exactly for a ZOH input.

    Y(s)/U(s) = N(s)/D(s) · e^(−L s)

The rational part is converted to a state space (A, B, C, D) in controller canonical form
(``tf2ss``, as ``scipy.signal.tf2ss``) and discretized with a zero-order hold at ``dt_s``
(``zoh``: ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]``, as ``scipy.signal.cont2discrete``)
once, in ``__init__``. Both are written here on numpy and ``scipy.linalg.expm`` so that a
slave's start-up does not import ``scipy.signal`` (seconds on a loaded machine); the results
are the same bits (``tests/test_plant_transfer_function.py``). The dead time is a ring buffer
of ``n_delay = round(L / dt_s)`` input samples, so the modelled delay is ``n_delay · dt_s``
(exact when L is a multiple of dt_s).

Timing convention: ``step(u_k)`` holds ``u_k`` (after the delay, i.e. ``u_{k − n_delay}``)
over [t_k, t_k + dt) and returns y(t_k + dt). With ZOH this is the exact continuous response at
the sample instants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DeadTimeTF", "TransferFunctionParams", "tf2ss", "zoh"]


def tf2ss(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                      np.ndarray]:
    """(A, B, C, D) of the single-input single-output N(s)/D(s) in controller canonical form,
    coefficients highest power first, ``den[0] != 0``:

        A = [[-a1 .. -an], [I 0]],  B = e1,  C = b[1:] - b0 a[1:],  D = b0

    with ``a = den / den[0]`` and ``b`` the numerator over ``den[0]``, padded to ``len(den)``
    (leading numerator zeros below 1e-14 trimmed first, as ``scipy.signal.normalize`` does;
    ValueError if ``len(num) > len(den)``)."""
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
    num = np.atleast_1d(np.asarray(num, float))
    num, den = num / den[0], den / den[0]
    lead = 0
    while lead < num.size - 1 and abs(num[lead]) <= 1e-14:
        lead += 1
    num = num[lead:]
    m, k = num.size, den.size
    if m > k:
        raise ValueError("Improper transfer function. `num` is longer than `den`.")
    num = np.hstack((np.zeros(k - m), num))[None, :]
    d = np.atleast_2d(num[:, 0])
    if k == 1:
        return np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), d.reshape((1, 1))
    a = np.r_[-np.array([den[1:]]), np.eye(k - 2, k - 1)]
    b = np.eye(k - 1, 1)
    c = num[:, 1:] - np.outer(num[:, 0], den[1:])
    return a, b, c, d.reshape((1, 1))


def zoh(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of x' = A x + B u with u held over each ``dt_s`` [s]:
    ``expm([[A, B], [0, 0]] dt_s) = [[Ad, Bd], [0, I]]`` (C and D are unchanged)."""
    from scipy.linalg import expm  # noqa: PLC0415 (configure time only; light beside signal)

    n, m = a.shape[0], b.shape[1]
    em = np.vstack((np.hstack((a, b)), np.zeros((m, n + m))))
    ms = expm(dt_s * em)[:n, :]
    return ms[:, :n], ms[:, n:]


@dataclass(frozen=True, slots=True)
class TransferFunctionParams:
    """A continuous-time rational transfer function plus an input dead time.

    Coefficients are listed highest power of s first, like ``scipy.signal``.
    """

    num: tuple[float, ...]  # numerator coefficients of N(s), output units / input units
    den: tuple[float, ...]  # denominator coefficients of D(s); den[0] != 0
    dead_time_s: float = 0.0  # input dead time L, s (>= 0)

    def __post_init__(self) -> None:
        if len(self.den) == 0 or not all(math.isfinite(c) for c in self.den):
            raise ValueError("den must be a non-empty tuple of finite floats")
        if self.den[0] == 0.0:
            raise ValueError("den[0] (leading denominator coefficient) must be non-zero")
        if len(self.num) == 0 or not all(math.isfinite(c) for c in self.num):
            raise ValueError("num must be a non-empty tuple of finite floats")
        if len(_trim(self.num)) > len(self.den):
            raise ValueError("num has a higher degree than den: the transfer function is improper")
        if not (math.isfinite(self.dead_time_s) and self.dead_time_s >= 0.0):
            raise ValueError(f"dead_time_s must be finite and >= 0, got {self.dead_time_s}")

    @property
    def relative_degree(self) -> int:
        """deg D − deg N (leading zero numerator coefficients ignored)."""
        return len(self.den) - len(_trim(self.num))

    def frequency_response(self, omega_rad_s: float) -> complex:
        """G(jω) including the dead time factor e^(−jωL)."""
        s = 1j * omega_rad_s
        n = sum(c * s ** (len(self.num) - 1 - i) for i, c in enumerate(self.num))
        d = sum(c * s ** (len(self.den) - 1 - i) for i, c in enumerate(self.den))
        return complex(n / d * np.exp(-s * self.dead_time_s))


def _trim(coeffs: tuple[float, ...]) -> tuple[float, ...]:
    """Drop leading zero coefficients (keep at least one)."""
    i = 0
    while i < len(coeffs) - 1 and coeffs[i] == 0.0:
        i += 1
    return tuple(coeffs[i:])


class DeadTimeTF:
    """Discrete-time simulation of ``TransferFunctionParams`` at a fixed step.

    Parameters
    ----------
    params : TransferFunctionParams
        Continuous transfer function and dead time.
    dt_s : float
        Step, s (> 0).

    Notes
    -----
    ``derivatives()`` returns ẏ and ÿ at the current sample instant t_k:

    * from the continuous state when the relative degree allows it:
      ẏ = C A x + C B u, ÿ = C A² x + C A B u (C B = 0 when the relative degree is >= 2);
    * the ZOH input u is piecewise constant, so ÿ (relative degree 2) or ẏ (relative degree 1)
      jump at sample instants. We use the mean of the left and right limits,
      u = (u_held_last + u_held_next) / 2, when the next held input is already known (a dead
      time of at least one sample) and the left limit otherwise. The mean is what a central
      finite difference of the sampled output approximates, to O(dt²);
    * relative degree 1: ẏ from the state as above, ÿ is the backward difference of ẏ;
      relative degree 0: both are backward differences of y.
    """

    __slots__ = (
        "params", "dt_s", "n_states", "n_delay", "relative_degree",
        "_ad", "_bd", "_cd", "_dd", "_ca", "_cb", "_ca2", "_cab",
        "_x", "_xn", "_buf", "_head", "_u_last", "_y", "_y_prev", "_yd_prev",
        "_dc_gain", "_a", "_b",
    )

    def __init__(self, params: TransferFunctionParams, dt_s: float) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        self.params = params
        self.dt_s = float(dt_s)
        self.relative_degree = params.relative_degree
        self.n_delay = int(round(params.dead_time_s / dt_s))

        a, b, c, d = tf2ss(np.asarray(params.num, float), np.asarray(params.den, float))
        n = a.shape[0]
        self.n_states = n
        self._a = a
        self._b = b
        if n > 0:
            ad, bd = zoh(a, b, dt_s)
            cd, dd = c, d
            ca = c @ a
            self._ad = [[float(v) for v in row] for row in ad]
            self._bd = [float(v) for v in bd[:, 0]]
            self._cd = [float(v) for v in cd[0, :]]
            self._dd = float(dd[0, 0])
            self._ca = [float(v) for v in ca[0, :]]
            self._cb = float((c @ b)[0, 0])
            self._ca2 = [float(v) for v in (ca @ a)[0, :]]
            self._cab = float((ca @ b)[0, 0])
        else:  # static gain
            self._ad, self._bd, self._cd, self._ca, self._ca2 = [], [], [], [], []
            self._dd = float(d[0, 0]) if d.size else 0.0
            self._cb = self._cab = 0.0
        # DC gain G(0) (inf for an integrator), used by reset(y0).
        num0 = float(params.num[-1])
        den0 = float(params.den[-1])
        self._dc_gain = num0 / den0 if den0 != 0.0 else math.inf

        self._x = [0.0] * n
        self._xn = [0.0] * n
        self._buf = [0.0] * self.n_delay
        self._head = 0
        self._u_last = 0.0
        self._y = 0.0
        self._y_prev = 0.0
        self._yd_prev = 0.0

    def reset(self, y0: float = 0.0) -> None:
        """Return to rest, or to the steady state with output ``y0`` (constant input y0/G(0))."""
        if y0 == 0.0:
            u0 = 0.0
            x0 = [0.0] * self.n_states
        else:
            if not (math.isfinite(self._dc_gain) and self._dc_gain != 0.0):
                raise ValueError("reset(y0 != 0) needs a finite, non-zero DC gain G(0)")
            u0 = y0 / self._dc_gain
            if self.n_states:
                x0 = [float(v) for v in -np.linalg.solve(self._a, self._b[:, 0] * u0)]
            else:
                x0 = []
        for i in range(self.n_states):
            self._x[i] = x0[i]
            self._xn[i] = 0.0
        for i in range(self.n_delay):
            self._buf[i] = u0
        self._head = 0
        self._u_last = u0
        self._y = float(y0)
        self._y_prev = float(y0)
        self._yd_prev = 0.0

    @property
    def output(self) -> float:
        """y at the current sample instant, output units."""
        return self._y

    @property
    def delayed_input(self) -> float:
        """Input held over the last step (after the dead time)."""
        return self._u_last

    def step(self, u: float) -> float:
        """Advance one dt with input ``u`` entering the dead time; return y(t + dt).

        x_{k+1} = A_d x_k + B_d u_{k−n}, y_{k+1} = C_d x_{k+1} + D_d u_{k−n}
        """
        if self.n_delay:
            buf = self._buf
            h = self._head
            ud = buf[h]
            buf[h] = u
            h += 1
            self._head = 0 if h == self.n_delay else h
        else:
            ud = u
        if self.relative_degree < 2:
            self._yd_prev = self._first_derivative()
        self._y_prev = self._y
        n = self.n_states
        x = self._x
        xn = self._xn
        ad = self._ad
        bd = self._bd
        for i in range(n):
            row = ad[i]
            acc = bd[i] * ud
            for j in range(n):
                acc += row[j] * x[j]
            xn[i] = acc
        y = self._dd * ud
        cd = self._cd
        for i in range(n):
            x[i] = xn[i]
            y += cd[i] * xn[i]
        self._u_last = ud
        self._y = y
        return y

    def _u_mid(self) -> float:
        """Mean of the input held over the last and the next step (left limit if unknown)."""
        if self.n_delay:
            return 0.5 * (self._u_last + self._buf[self._head])
        return self._u_last

    def _first_derivative(self) -> float:
        if self.relative_degree == 0:
            return (self._y - self._y_prev) / self.dt_s
        acc = self._cb * self._u_mid()
        ca = self._ca
        x = self._x
        for i in range(self.n_states):
            acc += ca[i] * x[i]
        return acc

    def derivatives(self) -> tuple[float, float]:
        """(ẏ, ÿ) at the current sample instant; see the class notes for the method."""
        yd = self._first_derivative()
        if self.relative_degree >= 2:
            acc = self._cab * self._u_mid()
            ca2 = self._ca2
            x = self._x
            for i in range(self.n_states):
                acc += ca2[i] * x[i]
            return yd, acc
        return yd, (yd - self._yd_prev) / self.dt_s
