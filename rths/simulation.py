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
from recordings.mcap_io import McapLogWriter
from recordings.meta import run_attachments, run_metadata
from rths.ideal_sites import ideal_loop
from rths_core.config import Config
from rths_master.core import StepCore, StepRecord
from rths_master.local import run_local
from rths_master.summary import no_latency, with_sections


def simulate(cfg: Config, out: Path | None = None, run_id: str = "simulate",
             progress=None) -> tuple[dict, StepRecord]:
    names = cfg.site_names()
    loops = [ideal_loop(cfg.sites[n], cfg.run.dt_s) for n in names]
    writer = None
    on_step = None
    if out is not None:
        writer = McapLogWriter(Path(out), exclusive=True)  # never over another run's file
        for m in MESSAGE_TYPES:
            writer.add_schema(m.__name__, json_schema(m))
        # self-contained, like the recorder's: config, run, versions, host; ground input and
        # record file attached
        for name, rec in run_metadata(cfg, run_id, "simulate").items():
            writer.add_metadata(name, rec)
        for name, media_type, blob in run_attachments(cfg):
            writer.add_attachment(name, media_type, blob)
        base = time.time_ns()
        dt_ns = int(round(cfg.run.dt_s * 1e9))
        fb = [0] * len(Feedback.model_fields)
        st = [0] * len(State.model_fields)
        k_t = [keys.target(run_id, n) for n in names]
        k_f = [keys.feedback(run_id, n) for n in names]
        k_s = keys.state(run_id)
        no_rtt = [0] * len(names)
        write = writer.write

        def on_step(core: StepCore) -> None:
            seq = core.k
            t_ns = base + seq * dt_ns
            for i in range(core.n_sites):
                write(k_t[i], "Target", encode_fields(Target.TYPE_ID, (seq, t_ns,
                                                                       *core.targets[i])),
                      t_ns, t_ns, seq)
                fb[0:3] = (seq, t_ns, t_ns)
                fb[3:] = core.last[i]
                write(k_f[i], "Feedback", encode_fields(Feedback.TYPE_ID, fb), t_ns, t_ns, seq)
            write(k_s, "State", encode_fields(State.TYPE_ID, core.state_fields(t_ns, no_rtt, st)),
                  t_ns, t_ns, seq)

    try:
        summary, core = run_local(cfg, loops, pace="simulate", force_correction=False,
                                  on_step=on_step, progress=progress, latency=no_latency(cfg))
        if writer is not None:  # the run's end, as the master sends it: end or abort + reason
            seq = summary["steps"]
            t_end = base + seq * dt_ns
            cmd = "end" if summary["status"] == "completed" else "abort"
            writer.write(k_s, "Control", encode_control(seq, t_end, cmd,
                                                        summary["abort_reason"] or ""),
                         t_end, t_end, seq)
            # written in-process: what was "sent" is what was written; the receipt and the
            # summary make the file say completed (recordings.info)
            sent = {"master/state": seq + 1,
                    **{f"{x}/target": seq for x in names}, **{f"{x}/feedback": seq
                                                               for x in names}}
            writer.add_metadata("receipt", {"sent": json.dumps(sent, sort_keys=True),
                                            "written": json.dumps(sent, sort_keys=True),
                                            "missing": "{}", "lost": "0"})
            writer.add_metadata("summary", {"json": json.dumps(summary, default=str)})
    except BaseException:
        if writer is not None:  # a failed simulation leaves nothing to block a retry
            try:
                writer.close()
            finally:
                Path(out).unlink(missing_ok=True)
            writer = None
        raise
    finally:
        if writer is not None:
            writer.close()
    with_sections(summary, recording={"path": str(out) if out else None,
                                      "messages": writer.messages_written if writer else 0,
                                      "lost": 0})
    return summary, core.rec


__all__ = ["simulate"]
