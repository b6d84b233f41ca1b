"""``rths simulate``: the same model as a pure numerical simulation (no network).

Ideal sites (``rths.ideal_sites``): each specimen is deformed exactly to its target and each
table reproduces its floor exactly; the emulated specimens and AMDs (with their limits) still
supply the forces. There is no delay to correct, so the force correction is off. The step
core, safety policy and record are the distributed run's; writes the same summary JSON and an
MCAP with the same messages (a Target and a Feedback per site, a State per step).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from protocol import keys
from protocol.codec import encode_control, encode_fields
from protocol.messages import MESSAGE_TYPES, Feedback, State, Target, json_schema
from recordings.mcap_writer import McapLogWriter
from recordings.meta import run_attachments, run_metadata
from rths.ideal_sites import ideal_loops
from rths_core.config import Config
from rths_master.core import N_FB, StepCore, StepRecord
from rths_master.local import run_local
from rths_master.summary import no_latency, with_sections

_EXEC_D = list(Feedback.model_fields).index("exec_disp_m")
_EXEC_F = list(Feedback.model_fields).index("exec_force_n")


class _Recording:
    """The simulation's MCAP: the recorder's metadata and attachments, then per step a Target
    and a Feedback per site and the State, stamped on the simulated clock from the start."""

    def __init__(self, cfg: Config, out: Path, run_id: str, names: list[str]) -> None:
        self.path = Path(out)
        self.writer = McapLogWriter(self.path, exclusive=True)  # never over another run's file
        for m in MESSAGE_TYPES:
            self.writer.add_schema(m.__name__, json_schema(m))
        # self-contained, like the recorder's: config, run, versions, host; ground input and
        # record file attached
        for name, rec in run_metadata(cfg, run_id, "simulate").items():
            self.writer.add_metadata(name, rec)
        for name, media_type, blob in run_attachments(cfg):
            self.writer.add_attachment(name, media_type, blob)
        self.names = names
        self.base = time.time_ns()
        self.dt_ns = int(round(cfg.run.dt_s * 1e9))
        self.fb = [0] * len(Feedback.model_fields)
        self.st = [0] * len(State.model_fields)
        self.k_t = [keys.target(run_id, n) for n in names]
        self.k_f = [keys.feedback(run_id, n) for n in names]
        self.k_s = keys.state(run_id)
        self.no_rtt = [0] * len(names)
        self.k_q = keys.quality(run_id)
        self.quality = None  # the monitors over time (issue 21), on the simulated clock
        self.rate_hz = cfg.acceptance.sample_rate_hz
        self._q = (0, 0)  # the sample's (seq, t_ns)

    def on_step(self, core: StepCore) -> None:
        seq, write, fb = core.k, self.writer.write, self.fb
        t_ns = self.base + seq * self.dt_ns
        for i in range(core.n_sites):
            write(self.k_t[i], "Target",
                  encode_fields(Target.TYPE_ID, (seq, t_ns, *core.targets[i])), t_ns, t_ns, seq)
            fb[0:3] = (seq, t_ns, t_ns)
            fb[3:3 + N_FB] = core.last[i]
            fb[_EXEC_D], fb[_EXEC_F] = core.targets[i][0], core.targets[i][3]  # lockstep
            write(self.k_f[i], "Feedback", encode_fields(Feedback.TYPE_ID, fb), t_ns, t_ns, seq)
        write(self.k_s, "State",
              encode_fields(State.TYPE_ID, core.state_fields(t_ns, self.no_rtt, self.st)),
              t_ns, t_ns, seq)
        if core.monitors is not None:
            if self.quality is None:
                from rths_master.quality_stats import QualitySampler
                self.quality = QualitySampler(core.monitors, self.rate_hz, put=self._put_q)
            self._q = (seq, t_ns)
            self.quality.step(seq, t_ns)

    def _put_q(self, payload: bytes) -> None:
        seq, t_ns = self._q
        self.writer.write(self.k_q, "Quality", payload, t_ns, t_ns, seq)

    def finish(self, summary: dict) -> None:
        """The run's end, as the master sends it (end, or abort + reason), the receipt and the
        summary: written in-process, what was "sent" is what was written (recordings.info)."""
        seq = summary["steps"]
        t_end = self.base + seq * self.dt_ns
        cmd = "end" if summary["status"] == "completed" else "abort"
        if self.quality is not None:  # the last sample
            self._q = (seq, t_end)
            self.quality.final(seq, t_end)
        self.writer.write(self.k_s, "Control",
                          encode_control(seq, t_end, cmd, summary["abort_reason"] or ""),
                          t_end, t_end, seq)
        sent = {"master/state": seq + 1, **{f"{x}/target": seq for x in self.names},
                **{f"{x}/feedback": seq for x in self.names}}
        if self.quality is not None:
            sent["master/quality"] = self.quality.sent
        self.writer.add_metadata("receipt", {"sent": json.dumps(sent, sort_keys=True),
                                             "written": json.dumps(sent, sort_keys=True),
                                             "missing": "{}", "lost": "0"})
        self.writer.add_metadata("summary", {"json": json.dumps(summary, default=str)})

    def discard(self) -> None:
        """A failed simulation leaves nothing to block a retry."""
        try:
            self.writer.close()
        finally:
            self.path.unlink(missing_ok=True)


def simulate(cfg: Config, out: Path | None = None, run_id: str = "simulate",
             progress=None) -> tuple[dict, StepRecord]:
    """The test in this process with ideal sites, as fast as possible; ``out``: an MCAP."""
    names = cfg.site_names()
    loops = ideal_loops(cfg)  # stepped by the one driver as LocalSites (run_local)
    rec = _Recording(cfg, out, run_id, names) if out is not None else None
    try:
        summary, core = run_local(cfg, loops, pace="simulate", force_correction=False,
                                  on_step=rec.on_step if rec else None, progress=progress,
                                  latency=no_latency(cfg))
        if rec is not None:
            rec.finish(summary)
    except BaseException:
        if rec is not None:
            rec.discard()
        raise
    if rec is not None:
        rec.writer.close()
    with_sections(summary, recording={"path": str(out) if out else None,
                                      "messages": rec.writer.messages_written if rec else 0,
                                      "lost": 0})
    return summary, core.rec


__all__ = ["simulate"]
