"""The run summary as a typed model (issue 22): ``RunSummary`` and its sections.

``rths_master.summary.build_summary`` returns ``RunSummary.model_validate(s).model_dump(
mode="json", exclude_unset=True)``, i.e. today's JSON keys: a key the builders leave out
stays out (an optional section absent), a key they set to null stays null. Its JSON Schema is
``rths summary schema``; ``rths summary validate FILE`` checks a summary file.

Two kinds of section: *rows* one function computes from a formula (``tracking``,
``per_story``, a slave's latency figures, the link sizing) are closed (``extra="forbid"``):
a key added there without its field here fails the build at once, so the model cannot drift
from the builder. *Open* sections (``extra="allow"``) are filled in several places, by node
kinds or by later versions (the latency section is merged from the step core and the Zenoh
master, the recording from the master's receipt and the recorder's own statistics, the verdict
per monitor, the link per compensation): a key one of them gains later must not make an older
reader refuse the file, so only the keys named here are typed and the rest pass through.
The top level is open for the same reason: nodes add their own sections after the master's
build (``openfresco``, ``console``, ``udp_plants``: typed here, a future node's: kept).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError


class _Row(BaseModel):
    """A closed row: exactly the keys of the function that computes it."""

    model_config = ConfigDict(extra="forbid")


class _Open(BaseModel):
    """An open section: its named keys typed, keys added elsewhere (or later) kept as they are."""

    model_config = ConfigDict(extra="allow")


def _f(description: str, **kw: Any) -> Any:
    return Field(description=description, **kw)


def _opt(description: str) -> Any:
    return Field(None, description=description)


class Tracking(_Row):
    """Tracking of a site's measured displacement against its target
    (``rths_core.metrics.tracking_errors``)."""

    J1_mm: float = _f("J1: RMS tracking error [mm]")
    J2: float = _f("J2: normalized RMS tracking error [-]")
    J3: float = _f("J3: normalized peak tracking error [-]")
    delay_s: float = _f("cross-correlation delay of measured vs target [s]")


class StoryPeaks(_Row):
    """One story's peaks over the run."""

    story: int = _f("the story, 1 = the lowest", ge=1)
    peak_drift_m: float = _f("peak |story drift| [m]", ge=0)
    peak_abs_floor_accel_mps2: float = _f("peak |absolute acceleration| of the story's floor "
                                          "[m/s^2]", ge=0)


class LimitTrip(_Open):
    """A limit a site reported (first step); a kind may add its own figures
    (``rths_master.kinds``): open."""

    site: str = _f("the site that reported it")
    what: str = _f("the limit, e.g. 'AMD limit sensor', 'stroke, velocity'")
    step: int = _f("the first step it was reported at", ge=0)
    t_s: float = _f("that step's time [s]")
    text: str = _f("one line for people")
    peak_stroke_m: float | None = _opt("the AMD's peak |stroke| over the run [m] (an AMD "
                                       "limit only)")


class SlaveLatency(_Row):
    """One slave's exchange figures [ms] (``protocol.clock.exchange_stats``)."""

    exchanges: int = _f("exchanges answered (the figures are over these)", ge=0)
    rtt_p50_ms: float = _f("round trip, median [ms]")
    rtt_p99_ms: float = _f("round trip, 99th percentile [ms]")
    rtt_p999_ms: float = _f("round trip, 99.9th percentile [ms]")
    rtt_max_ms: float = _f("round trip, maximum [ms]")
    processing_p50_ms: float = _f("slave's processing time (rx to tx), median [ms]")
    processing_p99_ms: float = _f("slave's processing time, 99th percentile [ms]")
    processing_max_ms: float = _f("slave's processing time, maximum [ms]")
    one_way_up_p50_ms: float = _f("master to slave, offset-corrected, median [ms]")
    one_way_up_p99_ms: float = _f("master to slave, 99th percentile [ms]")
    one_way_up_max_ms: float = _f("master to slave, maximum [ms]")
    one_way_down_p50_ms: float = _f("slave to master, offset-corrected, median [ms]")
    one_way_down_p99_ms: float = _f("slave to master, 99th percentile [ms]")
    one_way_down_max_ms: float = _f("slave to master, maximum [ms]")
    clock_offset_ms: float = _f("estimated slave clock minus master clock [ms]")


class Latency(_Open):
    """Step round trips (the slowest site's, over steps every site answered) against the
    step's deadline; the Zenoh master merges in its per-slave figures and counts: open."""

    budget_ms: float = _f("a step's latency budget: deadline_fraction * dt [ms]")
    rtt_p50_ms: float = _f("round trip, median [ms] (0 without a network)")
    rtt_p99_ms: float = _f("round trip, 99th percentile [ms]")
    rtt_p999_ms: float = _f("round trip, 99.9th percentile [ms]")
    rtt_max_ms: float = _f("round trip, maximum [ms]")
    deadline_misses: int = _f("site-steps whose feedback missed its deadline (held)", ge=0)
    over_budget: int = _f("steps whose round trip exceeded budget_ms", ge=0)
    per_slave: dict[str, SlaveLatency] | None = _opt("per site: its exchange figures")
    period_jitter_ms: float | None = _opt("std of the master's step period [ms]")
    period_max_dev_ms: float | None = _opt("largest |step period - dt| [ms]")
    os_scheduling: dict[str, Any] | None = _opt("what the master's OS scheduling set (nice, "
                                                "cpus; rths_core.process)")
    late_feedback: int | None = _opt("feedbacks that came after their step's deadline")
    overruns: int | None = _opt("realtime steps whose work overran the period")


class Criterion(_Open):
    """One acceptance criterion's result (``rths_core.acceptance.judge``)."""

    criterion: str = _f("the criterion, e.g. 'energy_error'")
    site: str | None = _f("its site (null: run-wide)")
    value: float = _f("the measured value, in unit")
    unit: str = _f("the unit of value, warn and fail ('-': a fraction, 's', 'events', ...)")
    warn: float = _f("the warning threshold, in unit")
    fail: float = _f("the failure threshold, in unit")
    status: Literal["pass", "warn", "fail"] = _f("the criterion's result")
    code: int = _f("0 pass, 1 warn, 2 fail", ge=0, le=2)
    enabled: bool = _f("false: reported, not judged")


class SaturationEvent(_Open):
    step: int = _f("the step", ge=0)
    t_s: float = _f("its time [s]")
    flag: str = _f("the saturating signal")
    value: float = _f("its value then (SI)")


class VerdictSite(_Open):
    """A site's integrity monitors at the end (``rths_core.monitors``)."""

    signal: Literal["disp", "accel"] = _f("the tracked signal")
    tracking_indicator: float = _f("the tracking indicator, in tracking_indicator_unit")
    tracking_indicator_unit: str = _f("its unit (the signal's unit squared)")
    tracking_indicator_rate: float = _f("its rate of change [unit/s]")
    tracking_indicator_lag_s: float = _f("its lag [s]")
    energy_error_j: float = _f("the energy error [J]")
    energy_error_ratio: float = _f("energy error / input energy [-]")
    site_energy_j: float = _f("the energy the site took [J]")
    delay_s: float = _f("the run's delay estimate [s]")
    delay_window_s: float = _f("the last window's delay estimate [s]")
    j1: float = _f("J1 [signal unit]")
    j2: float = _f("J2 [-]")
    j3: float = _f("J3 [-]")
    saturations: int = _f("saturation events", ge=0)
    saturation_events: list[SaturationEvent] = _f("the first saturation events")
    misses_frac: float = _f("steps whose feedback missed its deadline / steps [-]")
    skipped: int | None = _opt("due steps its slave skipped behind a stall of its own "
                               "(delay-tolerant)")
    skipped_frac: float | None = _opt("skipped / steps [-] (delay-tolerant)")
    not_judged: str | None = _opt("criteria not judged for this site, and why")


class VerdictTiming(_Open):
    realtime: bool = _f("the run was paced by a clock")
    held: int = _f("steps a feedback was held", ge=0)
    held_frac: float = _f("held / steps [-]")
    stall_max_s: float = _f("the longest step period [s]")
    stall_step: int = _f("its step")
    period_dev_max_s: float = _f("largest |step period - dt| [s]")
    feedback_age_max_s: float = _f("the oldest feedback used (delay-tolerant) [s]")
    skipped: int = _f("steps the delay-tolerant link skipped", ge=0)


class Verdict(_Open):
    """The integrity monitors judged by ``[acceptance]`` (``rths_master.quality``)."""

    verdict: Literal["valid", "questionable", "invalid"] = _f("the run's verdict")
    worst: int = _f("the worst criterion code: 0 pass, 1 warn, 2 fail", ge=0, le=2)
    deciding: list[str] = _f("the criteria at the worst level, e.g. 'energy_error (actuator)'")
    reason: str = _f("one line: why")
    criteria: list[Criterion] = _f("every criterion's result")
    judged_steps: int = _f("the steps judged", ge=0)
    status: str = _f("the run's status when judged")
    input_energy_j: float = _f("the largest input energy [J]")
    sites: dict[str, VerdictSite] = _f("per site: its monitors' final figures")
    timing: VerdictTiming = _f("the run's timing")


class Recording(_Open):
    """The recording: the master's receipt from the recorder, the recorder's own statistics
    (``rths run``), or the simulation's file. Every key optional: which are there depends
    on who wrote it and whether the recorder answered (null: not known)."""

    path: str | None = _opt("the MCAP file (on host)")
    host: str | None = _opt("the recorder's host")
    messages: int | None = _opt("messages in the file (null: not known)")
    lost: int | None = _opt("messages sent but not written, plus gaps in the file")
    invalid: int | None = _opt("messages the recorder refused (undecodable)")
    out_of_window: int | None = _opt("messages outside the recorder's seq window")
    confirmed: bool | None = _opt("written == sent, file closed and fsynced, no error")
    sent: dict[str, int] | None = _opt("per topic: messages the master sent")
    written: dict[str, int] | None = _opt("per topic: messages written (null: no receipt)")
    missing: dict[str, int] | None = _opt("per topic: sent but not written")
    unconfirmed: dict[str, int] | None = _opt("per topic: sent, with no receipt to confirm")
    seq_gaps: int | None = _opt("holes in a stream's seqs inside the file")
    unanswered: dict[str, int] | None = _opt("per stream: steps no feedback answered")
    confirm_wait_s: float | None = _opt("how long the receipt took [s]")
    bundle_steps: int | None = _opt("bundle mode: steps per recorder Bundle (recording."
                                    "bundle_period_s; unset: 1 in realtime, 0.02 s of "
                                    "steps in afap)")
    counts_from: str | None = _opt("where the counts come from, if not the receipt")
    error: str | None = _opt("why the recording is not confirmed")
    incomplete: str | None = _opt("an aborted test's unconfirmed recording: why")
    removed: str | None = _opt("why the file was removed (the test never started)")


class LinkSite(_Open):
    """A delay-tolerant site's link figures [ms] (``rths_core.numerics.link.LinkMonitor``,
    the compensator, the slave's forward path from its Status): open."""

    age_p50_ms: float = _f("age of the feedback used, median [ms]")
    age_p99_ms: float = _f("age, 99th percentile [ms]")
    age_max_ms: float = _f("age, maximum [ms]")
    age_assumed_max_ms: float = _f("the sizing's largest age [ms]")
    steps_over_sizing: int = _f("steps whose feedback was older than the sizing", ge=0)
    return_lag_p50_ms: float = _f("return path lag above its fastest, median [ms]")
    return_lag_p999_ms: float = _f("return path lag, 99.9th percentile [ms]")
    return_jitter_ms: float = _f("return path jitter [ms]")
    return_loss: float = _f("return path loss [-]")
    compensation: str = _f("the delayed feedback's compensation")
    stiffness_final: float | None = _opt("the stiffness compensation's final estimate "
                                         "[force per input unit]")
    forward_lag_p50_ms: float | None = _opt("forward path lag, median [ms]")
    forward_lag_p999_ms: float | None = _opt("forward path lag, 99.9th percentile [ms]")
    forward_jitter_ms: float | None = _opt("forward path jitter [ms]")
    forward_loss: float | None = _opt("forward path loss [-]")
    bridged: int | None = _opt("steps the slave's playout bridged")
    held: int | None = _opt("steps the slave held its target")
    skipped: int | None = _opt("targets the slave skipped")
    answered_ahead: int | None = _opt("answers that came before their target was sent")


class Link(_Open):
    """The delay-tolerant coupling (``link.coupling``), or why the run was lockstep."""

    coupling: Literal["delay_tolerant", "lockstep"] = _f("the coupling the run used")
    configured: str | None = _opt("the configured coupling, if not the one used")
    why: str | None = _opt("why the configured coupling was not used")
    sites: dict[str, LinkSite] | None = _opt("per site: its link figures")
    sizing: list[str] | None = _opt("hints where the sizing does not fit the link")


class LinkSizing(_Row):
    """A site's link measured at the handshake against its sizing
    (``rths_master.link_probe.sizing_report``)."""

    rtt_min_ms: float = _f("shortest measured round trip [ms]")
    rtt_max_ms: float = _f("longest measured round trip [ms]")
    samples: int = _f("round trips measured", ge=0)
    proposed: dict[str, float] = _f("the proposed forward_ms, playout_ms [ms]")
    configured: dict[str, float] = _f("the configured forward_ms, playout_ms [ms]")
    hint: str | None = _opt("what to set, if the configured sizing is shorter")


class Console(_Open):
    url: str = _f("the run's console URL")
    exit_code: int | None = _f("the console's exit code (null: still running)")


class UdpPlant(_Open):
    """A UDP plant's link statistics (``rths run`` with ``plant.kind = "udp"``)."""

    slave: dict[str, Any] | None = _f("the slave's side (null: no statistics written)")
    controller: dict[str, Any] | None = _f("the controller emulator's side (null: none)")


class OpenFresco(_Open):
    """``rths openfresco-site``: the OpenSees client's link."""

    messages: dict[str, int] = _f("per message kind: messages the client sent")
    rejected: int = _f("messages refused", ge=0)
    rejected_first: list[str] = _f("the first refused messages' reasons")
    client_sizes: list[int] = _f("the client's setup sizes")


class RunSummary(_Open):
    """The summary of a run (``summary.json``, ``rths info --json``, the sweep rows).
    Peaks are over the run's steps, SI units in the key names."""

    status: Literal["completed", "aborted", "incomplete"] = _f(
        "completed; aborted (abort_reason says why); incomplete (completed, its recording "
        "not confirmed)")
    abort_reason: str | None = _f("why the test stopped or is incomplete (null: it completed)")
    steps: int = _f("steps run", ge=0)
    dt_s: float = _f("the step [s]", gt=0)
    pace: str = _f("afap, realtime or simulate")
    case: str = _f("the run's name (run.name)")
    record: str = _f("the ground motion record")
    scale: float = _f("the record's scale [-]")
    amd_control: bool = _f("the AMD controller was on")
    force_correction: str = _f("the force correction (force_correction.kind)")
    sites: dict[str, str] = _f("per site: its kind")
    peak_drift_m: float = _f("peak |story drift| over every story [m]", ge=0)
    peak_drift_story: int = _f("the story of that peak (1 = the lowest)", ge=1)
    simulated_s: float = _f("the simulated time the steps cover, lead-in included [s]", ge=0)
    lead_in_s: float = _f("the lead-in at rest before the record (ground_motion.pad_s) [s]")
    peak_abs_floor_accel_mps2: float = _f("peak |absolute floor acceleration| [m/s^2]", ge=0)
    # one per site kind (rths_master.kinds.KINDS: peak_key): over the sites of that kind
    peak_specimen_force_n: float = _f("peak |specimen force| over the actuator sites [N]", ge=0)
    peak_amd_stroke_m: float = _f("peak |AMD stroke| over the table sites [m]", ge=0)
    per_story: list[StoryPeaks] = _f("per story: its peaks")
    tracking: dict[str, Tracking] = _f("per site: its tracking (delay-tolerant actuators: by "
                                       "feedback seq)")
    wall_s: float = _f("the run's wall time [s]", ge=0)
    realtime_factor: float = _f("simulated time of the steps / wall_s [-]", ge=0)
    limit_trips: list[LimitTrip] = _f("every limit a site reported")
    amd_limit_tripped_step: int | None = _f("the first step an AMD limit sensor tripped "
                                            "(null: none)")
    latency: Latency | None = _opt("round trips against the step's deadline (absent: no "
                                   "exchange measured, e.g. a refused run)")
    # the Zenoh master's own counts (the master section: top-level keys)
    late_targets: dict[str, int] | None = _opt("per site: late targets its supervisor dropped "
                                               "and held")
    rejected_messages: int | None = _opt("feedbacks refused (forged, corrupt, out of window)")
    abort_acks: dict[str, str] | None = _opt("per site: its acknowledgement of the abort")
    rejected_status: int | None = _opt("Status messages refused (node not its key's)")
    rejected_hellos: int | None = _opt("hello answers refused (node not its key's)")
    link_security: dict[str, str] | None = _opt("per node: how its link was secured")
    insecure_nodes: list[str] | None = _opt("nodes without TLS")
    dead_nodes: list[str] | None = _opt("nodes the master saw die")
    dead_nodes_t_ns: dict[str, int] | None = _opt("per dead node: when the master noticed "
                                                  "(time.time_ns()) [ns]")
    # the run section (top-level keys)
    run_id: str | None = _opt("the run's id")
    link: Link | None = _opt("the delay-tolerant coupling's figures")
    verdict: Verdict | None = _opt("the integrity monitors judged by [acceptance]")
    link_sizing: dict[str, LinkSizing] | None = _opt("per site: the link measured at the "
                                                     "handshake against its sizing")
    recording: Recording | None = _opt("the recording and what confirms it")
    run_dir: str | None = _opt("the run's directory (rths run)")
    exit_codes: dict[str, int | None] | None = _opt("per node process: its exit code (rths run)")
    security: str | None = _opt("insecure, tls or 'tls (certificates of this run)'")
    console: Console | None = _opt("the run's console (rths run --console)")
    security_certs_s: float | None = _opt("time to make this run's CA and certificates [s]")
    refused: dict[str, Any] | None = _opt("a refused run: what refused it (other_master)")
    udp_plants: dict[str, UdpPlant] | None = _opt("per UDP site: its plant link's statistics")
    openfresco: OpenFresco | None = _opt("the OpenFresco site's own section")


def dump(summary: RunSummary) -> dict:
    """The summary's JSON keys and values: the keys it was given, nulls kept."""
    return summary.model_dump(mode="json", exclude_unset=True)


class SummaryError(ValueError):
    """A dict that is not a run summary: the message names each missing or mistyped key."""


def parse(summary: object) -> RunSummary:
    """``summary`` (a JSON object) as a ``RunSummary``; ``SummaryError`` names what is wrong,
    e.g. ``missing key 'steps'; latency.budget_ms: Input should be a valid number``."""
    try:
        return RunSummary.model_validate(summary)
    except ValidationError as exc:
        raise SummaryError("; ".join(_problem(e) for e in exc.errors())) from None


def _problem(e: dict) -> str:
    where = ".".join(str(k) for k in e["loc"])
    if e["type"] == "missing":
        return f"missing key {where!r}"
    if e["type"] == "extra_forbidden":
        return f"unknown key {where!r}"
    return f"{where or 'the summary'}: {e['msg']} (got {e['input']!r:.60})"


def checked(summary: dict) -> dict:
    """``summary`` validated and dumped (``dump``); ``SummaryError`` names a missing or
    mistyped key."""
    return dump(parse(summary))


def schema() -> dict:
    """The JSON Schema of the summary (``rths summary schema``)."""
    return RunSummary.model_json_schema()
