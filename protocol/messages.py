"""Versioned messages. The pydantic models are the schema (and the JSON-schema source); the
hot path encodes and decodes them with ``protocol.codec`` as msgpack arrays

    [type_id, version, field_0, field_1, ...]

in the models' field order. Times are int nanoseconds; everything else is SI.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field

from protocol import PROTOCOL_VERSION


class _Msg(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    TYPE_ID: ClassVar[int]


class Target(_Msg):
    """Master -> slave, one per step: what the slave must reproduce at step ``seq``."""

    TYPE_ID: ClassVar[int] = 1
    seq: int = Field(description="step index k")
    t_ns: int = Field(description="master send time [ns]")
    disp_m: float = Field(description="desired displacement (specimen delta, or table y) [m]")
    vel_mps: float = Field(description="desired velocity [m/s]")
    accel_mps2: float = Field(description="desired acceleration [m/s^2]")
    force_n: float = Field(description="desired AMD reaction on the floor [N] (table only)")
    nonce: int = Field(0, description="the test's nonce (the arm Control's): a slave executes "
                       "only targets of the test it is armed for")


class Feedback(_Msg):
    """Slave -> master, one per target, echoing its seq."""

    TYPE_ID: ClassVar[int] = 2
    seq: int = Field(description="seq of the target answered")
    t_rx_ns: int = Field(description="slave receive time of the target [ns]")
    t_tx_ns: int = Field(description="slave send time [ns]")
    disp_m: float = Field(description="measured displacement [m]")
    vel_mps: float = Field(description="measured velocity [m/s]")
    accel_mps2: float = Field(description="measured acceleration [m/s^2]")
    force_n: float = Field(description="measured force: specimen force or AMD reaction [N]")
    cmd_m: float = Field(description="command sent to the plant [m]")
    ctrl_p: float = Field(description="PID proportional term [m]")
    ctrl_i: float = Field(description="PID integral term [m]")
    ctrl_d: float = Field(description="PID derivative term [m]")
    ctrl_ff: float = Field(description="TSC-predicted reference r_hat [m]")
    amd_stroke_m: float = Field(description="AMD mass stroke relative to the table [m]")
    amd_vel_mps: float = Field(description="AMD mass velocity relative to the table [m/s]")
    flags: int = Field(description="bit flags, see protocol.messages.FLAG_*")
    exec_disp_m: float = Field(0.0, description="the target's displacement the slave took for "
                               "this seq [m]: the target itself in lockstep, the slave's "
                               "extrapolation of the target stream in the delay-tolerant "
                               "coupling (a refused one is held: see flags)")
    exec_force_n: float = Field(0.0, description="the target's force the slave took for this "
                                "seq [N] (AMD force command of a table), as exec_disp_m")


class State(_Msg):
    """Master -> recorder, one per step: the numerical substructure after step ``seq``.

    Per-DOF lists are in the model's DOF order (floor 1 first); per-site lists in the config's
    site order (``sites``; the recording's ``run`` metadata names them)."""

    TYPE_ID: ClassVar[int] = 3
    seq: int = Field(description="step index k")
    t_ns: int = Field(description="master time at the end of the step [ns]")
    t_s: float = Field(description="simulated time k dt [s]")
    disp_m: list[float] = Field(description="relative floor displacements x per DOF [m]")
    vel_mps: list[float] = Field(description="x' per DOF [m/s]")
    accel_mps2: list[float] = Field(description="x'' relative per DOF [m/s^2]")
    abs_accel_mps2: list[float] = Field(description="x'' + z'' per DOF [m/s^2]")
    ground_accel_mps2: float = Field(description="z'' [m/s^2]")
    ground_disp_m: float = Field(description="z [m]")
    restoring_n: list[float] = Field(description="restoring force R on the model per DOF [N]")
    control_n: list[float] = Field(description="AMD forces on the model per DOF [N]")
    force_meas_n: list[float] = Field(
        description="measured force per site (specimen force f_m, AMD reaction q_m) [N]")
    force_corr_n: list[float] = Field(
        description="force per site after the force correction (f~_m; q_m unchanged) [N]")
    rtt_ns: list[int] = Field(description="round trip per site [ns]; -1 miss")
    misses: list[int] = Field(description="consecutive misses per site")
    flags: int = Field(description="bit flags, see protocol.messages.FLAG_*")


class Control(_Msg):
    """Lifecycle commands, sent in order on the target streams and on the state stream."""

    TYPE_ID: ClassVar[int] = 4
    seq: int
    t_ns: int
    command: str = Field(description="arm | start | end | abort")
    reason: str = Field("", description="why (abort)")
    nonce: int = Field(0, description="the test's nonce, a random 63-bit int chosen by the "
                       "master at arm; every Target/Targets of the test carries it")


class Hello(_Msg):
    """Handshake: each node answers ``rths/<run>/<node>/hello`` with this."""

    TYPE_ID: ClassVar[int] = 5
    node: str
    protocol_version: int = PROTOCOL_VERSION
    config_hash: str
    pid: int
    host: str
    info: str = Field("{}", description="JSON: limits and versions")
    insecure: bool = Field(False, description="the node's session runs without TLS")


class Bundle(_Msg):
    """Master -> recorder: the exchange messages of one or more steps (``recording.
    bundle_period_s``), wire bytes verbatim, so the recorder need not subscribe to (and slow
    down) the hot streams. ``seq`` is the first step's; each step's items are its targets,
    its feedbacks (late ones included), then its state."""

    TYPE_ID: ClassVar[int] = 6
    seq: int
    t_ns: int = Field(description="master time when the bundle was sent [ns]")
    items: list[tuple[str, int, bytes]] = Field(
        description="(stream key below rths/<run>/, master send or receive time [ns], wire "
                    "bytes of the message)")


class Targets(_Msg):
    """Master -> every slave in one put (``timing.combined_targets``): the step's targets of all
    sites, each slave reading its own four values (disp_m, vel_mps, accel_mps2, force_n, as in
    ``Target``) at ``4 * site_index`` (the config's site order). One put instead of one per
    site keeps the last slave from starting its step later than the first."""

    TYPE_ID: ClassVar[int] = 7
    seq: int = Field(description="step index k")
    t_ns: int = Field(description="master send time [ns]")
    values: list[float] = Field(description="per site: disp_m, vel_mps, accel_mps2, force_n")
    nonce: int = Field(0, description="the test's nonce (as in Target)")


class Status(_Msg):
    """Slave -> anyone, on ``rths/<run>/<node>/status``: the supervisor's lifecycle state, sent
    on every change and at ``safety.status_rate_hz``. A Status with state ``safing`` or
    ``safe`` whose reason names an abort is the slave's acknowledgement of that abort."""

    TYPE_ID: ClassVar[int] = 8
    seq: int = Field(description="last target seq executed (0 = none)")
    t_ns: int = Field(description="slave time when sent [ns]")
    node: str = Field(description="slave node name")
    state: str = Field(description="waiting | armed | running | safing | safe")
    reason: str = Field("", description="why the last transition happened")
    executed: int = Field(0, description="targets executed since armed")
    dropped: int = Field(0, description="targets dropped (stale, out of order, not armed)")
    refused: int = Field(0, description="targets refused by a limit (held instead)")
    flags: int = Field(0, description="flags of the last feedback (FLAG_*)")
    insecure: bool = Field(False, description="the slave's session runs without TLS")
    dropped_nonce: int = Field(0, description="targets dropped for another test's nonce")
    late: int = Field(0, description="late targets (older than safety.fresh_steps dt): "
                      "dropped, never executed, the previous command held for that dt")
    link_lag_p50_ns: int = Field(0, description="delay-tolerant coupling: the forward path's "
                                 "lag above its fastest delay as this slave measures it, median "
                                 "[ns] (0 in lockstep)")
    link_lag_p999_ns: int = Field(0, description="the forward lag's 99.9th percentile [ns]")
    link_jitter_ns: int = Field(0, description="the forward path's RFC 3550 jitter [ns]")
    link_loss: float = Field(0.0, description="the forward path's loss (seq gaps) [fraction]")
    link_bridged: int = Field(0, description="steps run on an extrapolation over a gap")
    link_held: int = Field(0, description="steps held beyond the extrapolation's bridge")
    link_skipped: int = Field(0, description="due steps skipped behind a stall of the slave")


class Operator(_Msg):
    """Console -> master and every slave's supervisor, on ``rths/<run>/console/<command>``: an
    operator's deliberate action. ``who``/``where`` name the person and the place so the
    run's end reason and recording say who stopped it."""

    TYPE_ID: ClassVar[int] = 9
    seq: int = Field(description="the console's action counter (repeats of one STOP share it)")
    t_ns: int = Field(description="console time when sent [ns]")
    command: str = Field(description="arm | start | stop")
    who: str = Field(description="the operator (name given to the console)")
    where: str = Field(description="the console's host and the browser's address")
    reason: str = Field("", description="free text from the operator")


class LinkStats(_Msg):
    """Master -> recorder, on ``rths/<run>/master/link``, in the delay-tolerant coupling only:
    one site's link figures over time, one per site at ``link.stats_rate_hz`` (and a last one
    after the end). Forward: the site's latest ``Status`` (its own measurement of the targets
    it receives); return: the master's ``LinkMonitor`` of the site's feedback; ages = steps·Δt
    (the age the compensation was sized for: ``age_assumed_ns``)."""

    TYPE_ID: ClassVar[int] = 10
    seq: int = Field(description="the master's step k when sampled")
    t_ns: int = Field(description="master time when sampled [ns]")
    site: str = Field(description="site (node) name")
    status_seq: int = Field(description="seq of the site's latest Status's last executed "
                            "target (0: no Status yet)")
    fwd_lag_p50_ns: int = Field(description="forward path (master -> site): lag above its "
                                "fastest delay, median over the site's window [ns]")
    fwd_lag_p999_ns: int = Field(description="forward lag's 99.9th percentile [ns]")
    fwd_jitter_ns: int = Field(description="forward RFC 3550 jitter [ns]")
    fwd_loss: float = Field(description="forward loss (target seq gaps) [fraction]")
    ret_lag_p50_ns: int = Field(description="return path (site -> master): lag above its "
                                "fastest delay, median over the master's window [ns]")
    ret_lag_p999_ns: int = Field(description="return lag's 99.9th percentile [ns]")
    ret_jitter_ns: int = Field(description="return RFC 3550 jitter [ns]")
    ret_loss: float = Field(description="return loss (feedback seq gaps) [fraction]")
    age_ns: int = Field(description="the newest feedback's age at step seq [ns]")
    age_max_ns: int = Field(description="the feedback's largest age since the previous "
                            "sample [ns]")
    age_assumed_ns: int = Field(description="the age the compensation was sized for "
                                "(max_age; beyond it the master aborts) [ns]")
    bridged: int = Field(description="the site's steps run on an extrapolation over a gap")
    held: int = Field(description="the site's steps held beyond the extrapolation's bridge")
    skipped: int = Field(description="the site's due steps skipped behind a stall")
    late: int = Field(description="the site's stale targets (arrived after their execution "
                      "time: dropped, never executed)")
    stiffness: float = Field(description="the compensator's stiffness estimate [N/m] "
                             "(actuator) or [N/N] (table, AMD force per command); 0 when the "
                             "compensation is not stiffness")


class Quality(_Msg):
    """Master -> recorder / console / bridge, on ``rths/<run>/master/quality``: one site's
    integrity monitors at one sample time, per site at ``acceptance.sample_rate_hz`` and a last
    one after the end (``rths_core.monitors``; criteria and verdict: ``rths_core.acceptance``).
    Run-wide figures (timing, the verdict so far) are the same in every site's sample of a
    step. Codes: 0 pass, 1 warn, 2 fail."""

    TYPE_ID: ClassVar[int] = 11
    seq: int = Field(description="the master's step k when sampled")
    t_ns: int = Field(description="master time when sampled [ns]")
    site: str = Field(description="site (node) name")
    tracking_indicator: float = Field(description="Mercan & Ricles (2009) tracking indicator: "
                                      "area of the synchronisation subspace plot (measured vs "
                                      "target) so far [m^2] (actuator) or [(m/s^2)^2] (table); "
                                      "> 0: the site lags, negative damping added")
    tracking_indicator_rate: float = Field(description="the indicator's growth over the last "
                                           "window [unit of the indicator per s]")
    energy_error_j: float = Field(description="Mosqueda et al. (2007) energy error so far: "
                                  "the energy the tracking error put into the model [J] "
                                  "(> 0: energy added)")
    energy_error_ratio: float = Field(description="energy error / max(input energy, energy "
                                      "the site dissipated) [fraction]")
    delay_s: float = Field(description="on-line delay of measured behind target over the "
                           "sliding window [s] (0 while the window is at rest: the codec "
                           "refuses NaN)")
    j1: float = Field(description="tracking error J1 so far: peak |error| [m] or [m/s^2]")
    j2: float = Field(description="tracking error J2 so far: NRMS of the error [fraction]")
    j3: float = Field(description="tracking error J3 so far: peak error / peak target "
                      "[fraction]")
    saturations: int = Field(description="the site's saturation events so far")
    misses_frac: float = Field(description="the site's deadline misses / steps so far")
    held_frac: float = Field(description="run: held (late) targets / steps so far")
    stall_max_ns: int = Field(description="run: the longest stall so far (largest gap "
                              "between two steps' ends) [ns]")
    period_dev_max_ns: int = Field(description="run: the period's largest deviation from "
                                   "dt so far [ns]")
    worst: int = Field(description="the site's worst criterion so far: 0 pass, 1 warn, 2 fail")
    verdict: str = Field(description="the run's verdict so far: valid, questionable, invalid")
    crossed: str = Field("", description="the criteria at warn or fail so far, by name, "
                         "comma-separated")


MESSAGE_TYPES: tuple[type[_Msg], ...] = (Target, Feedback, State, Control, Hello, Bundle,
                                         Targets, Status, Operator, LinkStats, Quality)
BY_ID: dict[int, type[_Msg]] = {m.TYPE_ID: m for m in MESSAGE_TYPES}
BY_NAME: dict[str, type[_Msg]] = {m.__name__: m for m in MESSAGE_TYPES}

# Feedback / State flags
FLAG_HELD = 1 << 0  # value held from the previous step (deadline miss)
FLAG_SATURATED = 1 << 1  # command or force saturated
FLAG_VEL_LIMIT = 1 << 2  # AMD velocity limit active
FLAG_LIMIT_SWITCH = 1 << 3  # AMD limit sensor tripped (motor off)
FLAG_STOPPER = 1 << 4  # AMD on a stopper
FLAG_STROKE = 1 << 5  # actuator / table stroke limit reached
FLAG_SAFE = 1 << 6  # slave ramping to its safe state
FLAG_REFUSED = 1 << 7  # the target broke a limit: refused, the slave held its last target
FLAG_VELOCITY = 1 << 8  # target velocity beyond the slave's limit
FLAG_JUMP = 1 << 9  # target too far from the previous one (per-step jump)
FLAG_ACCEL = 1 << 10  # table target acceleration beyond the limit
FLAG_FORCE = 1 << 11  # measured force beyond the actuator's capacity
# every flag that means "a limit of the lab was reached": the master aborts on any of them
FLAGS_LIMIT = (FLAG_STROKE | FLAG_LIMIT_SWITCH | FLAG_STOPPER | FLAG_REFUSED | FLAG_VELOCITY
               | FLAG_JUMP | FLAG_ACCEL | FLAG_FORCE)


def json_schema(model: type[_Msg]) -> dict[str, Any]:
    """JSON schema of the object form, with the wire array order under ``x-rths-wire``."""
    schema = model.model_json_schema()
    schema["x-rths-wire"] = {
        "encoding": "msgpack array [type_id, version, *fields]",
        "type_id": model.TYPE_ID,
        "version": PROTOCOL_VERSION,
        "fields": list(model.model_fields),
    }
    return schema


# the value fields of a site's target (after seq, t_ns) and of its feedback (after seq and the
# two time stamps): the one place record columns, codecs and figures take their names from
TARGET_VALUES: tuple[str, ...] = tuple(Target.model_fields)[2:6]
FEEDBACK_VALUES: tuple[str, ...] = tuple(Feedback.model_fields)[3:list(Feedback.model_fields)
                                                              .index("flags") + 1]
# what the slave took for a seq (after the values): the delay-tolerant master's compensator input
FEEDBACK_EXEC: tuple[str, ...] = ("exec_disp_m", "exec_force_n")
