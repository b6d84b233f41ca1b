"""``rths simulate``: the same model as a pure numerical simulation (no network).

Ideal actuators: the specimen is deformed exactly to the target (delta_m = delta_d) and the
table reproduces y exactly (its acceleration is the target's); the emulated RC column and the
emulated AMD (with its limits) still supply the forces. There is no delay to correct, so the
force correction is off. Writes the same summary JSON and an MCAP with the same messages.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from protocol.codec import encode_fields, encode_target
from protocol.messages import MESSAGE_TYPES, Feedback, State, json_schema
from recordings.mcap_io import McapLogWriter
from rths.config import Config, config_hash
from rths_master.ground import prepare_ground
from rths_master.model import MasterModel
from rths_master.summary import REC_KEYS, build_summary
from rths_slave_actuator.loop import make_specimen
from rths_slave_table.loop import AmdDrive


def simulate(cfg: Config, out: Path | None = None, run_id: str = "simulate",
             progress=None) -> tuple[dict, dict[str, np.ndarray]]:
    ag, zg = prepare_ground(cfg)
    model = MasterModel(cfg, ag, zg, force_correction=False)
    specimen = make_specimen(cfg.actuator)
    drive = AmdDrive(cfg.table, cfg.run.dt_s)
    amd = drive.amd
    n = model.n_steps
    rec = {k: np.zeros(n + 1) for k in REC_KEYS}
    writer = None
    if out is not None:
        writer = McapLogWriter(Path(out))
        for m in MESSAGE_TYPES:
            writer.add_schema(m.__name__, json_schema(m))
        writer.add_metadata("config", {"json": cfg.model_dump_json(), "hash": config_hash(cfg)})
        writer.add_metadata("run", {"run_id": run_id, "name": cfg.run.name, "pace": "simulate"})
    base = time.time_ns()
    dt_ns = int(round(cfg.run.dt_s * 1e9))
    fb = [0] * len(Feedback.model_fields)
    st = [0] * len(State.model_fields)
    t0 = time.monotonic()
    status, reason = "completed", None
    steps = 0
    tripped_at = None
    stroke_x = cfg.actuator.plant.stroke_m / cfg.coupling.disp_scale
    for _ in range(n):
        seq = model.predict()
        t_ns = base + seq * dt_ns
        d = model.act_target[0]
        f_m = specimen.force(d)
        yt = model.tab_target
        q = drive.step(yt[3], yt[2])
        model.correct(f_m, q)
        integ = model.integ
        steps = seq
        for key, val in (("x", integ.x), ("v", integ.v), ("a", integ.a),
                         ("a_abs", integ.a + model.ag[seq]), ("delta_d", d), ("delta_m", d),
                         ("f_m", f_m), ("f_corr", f_m), ("y_d", yt[0]), ("y_m", yt[0]),
                         ("a_table_m", yt[2]), ("q_d", yt[3]), ("q_m", q),
                         ("amd_stroke", amd.stroke_m), ("u", model.u)):
            rec[key][seq] = val
        if writer is not None:
            run = run_id
            at = model.act_target
            writer.write(f"rths/{run}/actuator/target", "Target",
                         encode_target(seq, t_ns, at[0], at[1], at[2], at[3]), t_ns, t_ns, seq)
            writer.write(f"rths/{run}/table/target", "Target",
                         encode_target(seq, t_ns, yt[0], yt[1], yt[2], yt[3]), t_ns, t_ns, seq)
            fb[0:3] = (seq, t_ns, t_ns)
            fb[3:] = (d, at[1], 0.0, f_m, d, 0.0, 0.0, 0.0, d, 0.0, 0.0, 0)
            writer.write(f"rths/{run}/actuator/feedback", "Feedback", encode_fields(2, fb),
                         t_ns, t_ns, seq)
            fb[3:] = (yt[0], yt[1], yt[2], q, yt[0], 0.0, 0.0, 0.0, yt[0], amd.stroke_m,
                      amd.vel_mps, int(amd.flags))
            writer.write(f"rths/{run}/table/feedback", "Feedback", encode_fields(2, fb),
                         t_ns, t_ns, seq)
            st[:] = (seq, t_ns, integ.x, integ.v, integ.a, model.ag[seq], model.zg[seq], f_m,
                     f_m, model.restoring, model.f_amd, model.u, 0, 0, 0, 0, 0)
            writer.write(f"rths/{run}/master/state", "State", encode_fields(3, st), t_ns, t_ns,
                         seq)
        if progress is not None and seq % 500 == 0:
            progress(seq, n)
        if amd.limit_tripped and tripped_at is None:
            tripped_at = seq
            if cfg.amd_control.abort_on_limit_sensor:
                status, reason = "aborted", f"AMD limit sensor tripped at step {seq}"
                break
        if abs(integ.x) > stroke_x:
            status, reason = "aborted", f"drift exceeds the actuator stroke at step {seq}"
            break
    wall = time.monotonic() - t0
    if writer is not None:
        writer.close()
    summary = build_summary(cfg, "simulate", status, reason, steps, rec, None, 0, wall)
    summary["amd_limit_tripped_step"] = tripped_at
    summary["latency"] = {"budget_ms": 2.0, "rtt_p50_ms": 0.0, "rtt_p99_ms": 0.0,
                          "rtt_p999_ms": 0.0, "rtt_max_ms": 0.0, "deadline_misses": 0}
    summary["recording"] = {"path": str(out) if out else None,
                            "messages": writer.messages_written if writer else 0, "lost": 0}
    return summary, rec
