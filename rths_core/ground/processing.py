"""The processings of a record into ``GroundKinematics`` at the run's step (pure numerics):
``baseline`` (as recorded: at rest before, zero line, return to rest after; the default),
``legacy`` (taper + zero-phase high-pass + return to rest) and ``none`` (the samples as
given), and :func:`ground_kinematics`, which picks one by name.
"""

from __future__ import annotations

import math

import numpy as np

from rths_core.ground.kinematics import (
    GroundKinematics,
    _check_length,
    _integrate,
    _return_to_rest,
)
from rths_core.ground.record import GroundMotion

__all__ = [
    "PROCESSINGS",
    "baseline_kinematics",
    "ground_kinematics",
    "legacy_kinematics",
    "raw_kinematics",
]


def legacy_kinematics(
    gm: GroundMotion,
    dt_s: float,
    highpass_hz: float = 0.1,
    order: int = 4,
    taper_s: float = 1.0,
    pad_s: float = 5.0,
) -> GroundKinematics:
    """The first processing (``processing = "legacy"``): detrend, taper, zero-phase high-pass.

    Kept unchanged, bit for bit, so earlier runs can be reproduced. It reshapes the record
    (≈ 1–2 % NRMS on El Centro) and, being non-causal, moves the ground during the lead-in
    (≈ 14 mm for El Centro 20 %); :func:`baseline_kinematics` does neither.

    Steps:

    1. resample to ``dt_s`` (linear interpolation, :meth:`GroundMotion.resampled`);
    2. remove the least-squares line ``a0 + a1 t`` from the acceleration;
    3. taper ``taper_s`` at each end with a half cosine,
       ``w = ½ (1 − cos(π t / taper_s))`` (mirrored at the end);
    4. zero-pad ``pad_s`` before and after;
    5. zero-phase Butterworth high-pass, order ``order``, corner ``highpass_hz``
       (``scipy.signal.sosfiltfilt``: |H|² magnitude, no phase shift); skipped if 0;
    6. integrate by the trapezoidal rule, ``v = ∫a dt``, ``d = ∫v dt``, from v = d = 0;
    7. end correction: add ``c1 sin(π τ/T) + c2 sin(2π τ/T)`` (τ = time from the first
       padded sample, T = padded length) to the acceleration, with c1, c2 solved so that
       the re-integrated velocity and displacement are zero at the end. These shapes
       vanish at both ends and are far below the high-pass band, so the change is tiny
       (it only removes the filter's residual drift).

    The returned arrays satisfy the trapezoidal relations exactly (see
    :class:`GroundKinematics`), so the central second difference of the displacement is
    ``(d[k+1] − 2 d[k] + d[k−1]) / dt² = (a[k−1] + 2 a[k] + a[k+1]) / 4`` ≈ a[k].
    The same acceleration must drive the numerical model so that the table command
    y = x + z is consistent with the model's z̈.

    Parameters
    ----------
    gm : GroundMotion
        The record (m/s²).
    dt_s : float
        Output time step (s), e.g. the control step 0.002.
    highpass_hz : float
        High-pass corner (Hz), ≥ 0 and below Nyquist; 0 disables the filter.
    order : int
        Butterworth order (≥ 1) of the single pass (the forward–backward filter doubles it).
    taper_s, pad_s : float
        End taper length and zero pad at each end (s), ≥ 0.

    Returns
    -------
    GroundKinematics
        With ``start_s = -round(pad_s / dt_s) * dt_s``.
    """
    dt_s = float(dt_s)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    if not 0.0 <= highpass_hz < 0.5 / dt_s:
        raise ValueError(f"highpass_hz must be in [0, {0.5 / dt_s:g}) Hz, got {highpass_hz!r}")
    if order < 1:
        raise ValueError(f"order must be >= 1, got {order!r}")
    taper_s = _check_length(taper_s, "taper_s")
    pad_s = _check_length(pad_s, "pad_s")

    g = gm if math.isclose(gm.dt_s, dt_s, rel_tol=1e-12) else gm.resampled(dt_s)
    accel = np.array(g.accel_mps2, dtype=np.float64)
    from scipy import signal  # noqa: PLC0415 (legacy processing only; off the master's start)

    if accel.size >= 2:
        accel = signal.detrend(accel, type="linear")
    else:
        accel = accel - accel.mean()

    n_taper = min(int(round(taper_s / dt_s)), accel.size // 2)
    if n_taper > 0:
        w = 0.5 * (1.0 - np.cos(np.pi * np.arange(n_taper) / n_taper))
        accel[:n_taper] *= w
        accel[accel.size - n_taper :] *= w[::-1]

    n_pad = int(round(pad_s / dt_s))
    accel = np.concatenate([np.zeros(n_pad), accel, np.zeros(n_pad)])

    if highpass_hz > 0.0 and accel.size > 1:
        sos = signal.butter(order, highpass_hz, btype="highpass", fs=1.0 / dt_s, output="sos")
        # the signal is zero-padded and starts/ends at 0, so no extra padding is needed
        accel = signal.sosfiltfilt(sos, accel, padtype=None)

    n = accel.size
    if n >= 3:
        tau = np.arange(n) / (n - 1)
        basis = np.stack([np.sin(np.pi * tau), np.sin(2.0 * np.pi * tau)])
        accel, vel, disp = _return_to_rest(accel, basis, dt_s)
    else:
        vel, disp = _integrate(accel, dt_s)

    return GroundKinematics(
        dt_s=dt_s,
        accel_mps2=accel,
        vel_mps=vel,
        disp_m=disp,
        start_s=-n_pad * dt_s,
        source=(
            f"{g.source}; detrend, taper {taper_s:g} s, pad {pad_s:g} s, "
            f"HP {highpass_hz:g} Hz order {order} zero-phase, end-corrected"
        ),
    )


def baseline_kinematics(
    gm: GroundMotion,
    dt_s: float,
    taper_s: float = 0.0,
    pad_s: float = 5.0,
    return_s: float = 5.0,
) -> GroundKinematics:
    """Ground kinematics "as recorded" (``processing = "baseline"``, the default).

    The ground is at rest before the record, follows the record (shifted by its zero line)
    while it lasts, and glides back to rest in ``return_s`` after it. With r_k the record
    resampled to ``dt_s`` (t_k = k dt, T = its duration) and ∫ the trapezoidal rule:

    1. optional half-cosine taper of ``taper_s`` at each end of r (as in the legacy path;
       0 = none);
    2. lead-in: ``pad_s`` of zeros before t = 0, so a = v = d = 0 for t < 0 exactly
       (causal: nothing moves before the record starts);
    3. zero line: a(t) = r(t) + c₀ on [0, T] with c₀ = −v_r(T) / T' (T' = ∫ of the box
       on the record, ≈ T), so the velocity is zero at the record's end. A constant is the
       smallest change (least squares, min ∫c² dt) that zeros the end velocity, and it
       keeps the record's shape exactly: NRMS(a − r) = |c₀| / RMS(r) over the record;
    4. return to rest on (T, T + P], P = ``return_s``, u = (t − T)/P:
       a(t) = c₁ sin(π u) + c₂ sin(2π u), with c₁, c₂ solved (2×2) so that the integrated
       velocity and displacement are zero at T + P. The sin(2π u) term carries the
       displacement d(T) back (Δd = −c₂ P²/(2π)), the sin(π u) one absorbs the
       half-step residue of the velocity; both vanish at u = 0 and 1;
    5. v = ∫a dt, d = ∫v dt from v = d = 0.

    The arrays satisfy the trapezoidal relations of :class:`GroundKinematics` exactly, so
    ``(d[k+1] − 2 d[k] + d[k−1]) / dt² = (a[k−1] + 2 a[k] + a[k+1]) / 4`` ≈ a[k]: the table
    command z and the model's input z̈ agree to discretisation accuracy.

    A record with a large velocity drift that is not a zero-line offset keeps a drift of
    the displacement until its end (returned in the tail); the table must have the stroke
    for it (``legacy_kinematics`` high-passes it away instead, reshaping the record).

    Parameters
    ----------
    gm : GroundMotion
        The record (m/s²), already scaled.
    dt_s : float
        Output time step (s), e.g. the control step 0.002.
    taper_s, pad_s : float
        End taper (s, ≥ 0) and lead-in at rest before the record (s, ≥ 0).
    return_s : float
        Return-to-rest window after the record (s, ≥ 2 dt_s).

    Returns
    -------
    GroundKinematics
        Samples at ``start_s + k dt`` for t in [−pad, T + P], ``start_s = −round(pad/dt) dt``.
    """
    dt_s = float(dt_s)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    taper_s = _check_length(taper_s, "taper_s")
    pad_s = _check_length(pad_s, "pad_s")
    return_s = _check_length(return_s, "return_s", positive=True)
    n_ret = int(round(return_s / dt_s))
    if n_ret < 2:
        raise ValueError(f"return_s must be at least 2 steps ({2 * dt_s:g} s), got {return_s!r}")

    g = gm if math.isclose(gm.dt_s, dt_s, rel_tol=1e-12) else gm.resampled(dt_s)
    rec = np.array(g.accel_mps2, dtype=np.float64)
    n_taper = min(int(round(taper_s / dt_s)), rec.size // 2)
    if n_taper > 0:
        w = 0.5 * (1.0 - np.cos(np.pi * np.arange(n_taper) / n_taper))
        rec[:n_taper] *= w
        rec[rec.size - n_taper :] *= w[::-1]

    n_pad = int(round(pad_s / dt_s))
    i_end = n_pad + rec.size - 1  # index of the record's last sample, t = T
    accel = np.concatenate([np.zeros(n_pad), rec, np.zeros(n_ret)])

    box = np.zeros_like(accel)
    box[n_pad : i_end + 1] = 1.0
    box_vel = _integrate(box, dt_s)[0][i_end]
    offset = 0.0
    if box_vel > 0.0:
        offset = -_integrate(accel, dt_s)[0][i_end] / box_vel
        accel += offset * box

    u = np.arange(1, n_ret + 1) / n_ret
    basis = np.zeros((2, accel.size))
    basis[0, i_end + 1 :] = np.sin(np.pi * u)
    basis[1, i_end + 1 :] = np.sin(2.0 * np.pi * u)
    accel, vel, disp = _return_to_rest(accel, basis, dt_s)

    return GroundKinematics(
        dt_s=dt_s,
        accel_mps2=accel,
        vel_mps=vel,
        disp_m=disp,
        start_s=-n_pad * dt_s,
        source=(
            f"{g.source}; taper {taper_s:g} s, lead-in {pad_s:g} s at rest, "
            f"zero line {offset:+.3e} m/s2, displacement {disp[i_end]:+.4f} m returned "
            f"in {n_ret * dt_s:g} s"
        ),
    )


def raw_kinematics(gm: GroundMotion, dt_s: float, pad_s: float = 5.0) -> GroundKinematics:
    """The record as given (``processing = "none"``): linearly resampled to ``dt_s`` after a
    lead-in of ``pad_s`` at rest, velocity and displacement its trapezoidal integrals; no zero
    line, no taper, no return to rest. For records that already start and end at rest (the
    vRTHS benchmark's, padded with zeros): the run sees exactly the benchmark's input."""
    dt_s = float(dt_s)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    pad_s = _check_length(pad_s, "pad_s")
    g = gm if math.isclose(gm.dt_s, dt_s, rel_tol=1e-12) else gm.resampled(dt_s)
    n_pad = int(round(pad_s / dt_s))
    accel = np.concatenate([np.zeros(n_pad), np.asarray(g.accel_mps2, dtype=np.float64)])
    vel, disp = _integrate(accel, dt_s)
    return GroundKinematics(dt_s=dt_s, accel_mps2=accel, vel_mps=vel, disp_m=disp,
                            start_s=-n_pad * dt_s,
                            source=f"{g.source}; as recorded, lead-in {pad_s:g} s at rest")


PROCESSINGS = ("baseline", "legacy")
"""The corrections :func:`ground_kinematics` offers (the ground at rest before and after the
record); it also accepts ``"none"``, the samples as given (:func:`raw_kinematics`)."""


def ground_kinematics(
    gm: GroundMotion,
    dt_s: float,
    processing: str = "baseline",
    *,
    taper_s: float | None = None,
    pad_s: float = 5.0,
    return_s: float = 5.0,
    highpass_hz: float = 0.1,
    order: int = 4,
) -> GroundKinematics:
    """Ground acceleration, velocity and displacement at ``dt_s`` by the named processing.

    ``"baseline"`` → :func:`baseline_kinematics` (``taper_s``, ``pad_s``, ``return_s``);
    ``"legacy"`` → :func:`legacy_kinematics` (``highpass_hz``, ``order``, ``taper_s``,
    ``pad_s``); ``"none"`` → :func:`raw_kinematics` (``pad_s``). ``taper_s = None`` takes each
    one's default: 0 s for baseline, 1 s for legacy.
    """
    if processing == "baseline":
        return baseline_kinematics(gm, dt_s, 0.0 if taper_s is None else taper_s, pad_s, return_s)
    if processing == "none":
        return raw_kinematics(gm, dt_s, pad_s=pad_s)
    if processing == "legacy":
        return legacy_kinematics(gm, dt_s, highpass_hz=highpass_hz, order=order,
                                 taper_s=1.0 if taper_s is None else taper_s, pad_s=pad_s)
    raise ValueError(f"processing must be one of {(*PROCESSINGS, 'none')}, got {processing!r}")
