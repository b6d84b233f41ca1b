"""``rths controller-emulator SITE CONFIG --listen udp/HOST:PORT``: a reference lab controller.

It runs the site's emulated plant (its kind's, from ``rths_slave.kinds``: actuator, the
hydraulic actuator and the RC column; table, the shaking table, its displacement sensor and
the AMD with its drive — the very ``Plant`` class, parameters and seeds a slave with
``plant.kind = "emulator"`` steps) behind the UDP frame of docs/udp_frame.md: every valid
command frame advances the plant exactly one inner step (dt / substeps) with its displacement
command and AMD force and is answered by one measurement frame. What a lab tests its setup
against, and what the tests use.

Faults to inject (``FaultConfig``): a delay and a jitter before each answer, answers dropped or
corrupted (one random bit flipped after the CRC is computed) with a probability, sensor noise
and offset on the measured displacement, and a dead controller (the process exits abruptly
``die_after_s`` after the first command of a test).
A probe (``CMD_PROBE``) is answered with the current measurement, without stepping; a command
with seq 1 after others starts a new test (the plant is rebuilt).
"""

from __future__ import annotations

import json
import os
import random
import socket
import sys
import threading
import time
from dataclasses import asdict, dataclass, field

from protocol import udp_frame as uf
from rths_core.config import Config
from rths_core.events import node_logger
from rths_slave import kinds
from rths_slave.plant import Plant


@dataclass(frozen=True)
class FaultConfig:
    """Faults injected into the answers (all off by default)."""

    delay_s: float = 0.0  # added before every answer [s]
    jitter_s: float = 0.0  # uniform +- jitter on the delay [s]
    drop: float = 0.0  # probability that an answer is not sent [-]
    corrupt: float = 0.0  # probability that one bit of an answer is flipped [-]
    die_after_s: float = 0.0  # exit abruptly this long after a test's first command; 0 = never
    disp_noise_m: float = 0.0  # uniform +- noise on every measured displacement sent [m]
    disp_offset_m: float = 0.0  # constant offset of the displacement sensor (mis-zeroed) [m]
    seed: int = 0  # seed of the fault draws


@dataclass
class ControllerStats:
    commands: int = 0  # valid commands that stepped the plant
    probes: int = 0
    answers: int = 0  # measurement frames sent (corrupted ones included)
    dropped: int = 0
    corrupted: int = 0
    bad_commands: dict[str, int] = field(default_factory=dict)
    aborts: int = 0  # commands flagged ABORT
    tests: int = 0  # tests started (seq 1)
    end: str = ""


def make_plant(site: str, cfg: Config) -> Plant:
    """Site ``site``'s emulated plant (its kind's, ``rths_slave.kinds``) stepped once per
    command frame, at the inner step dt / substeps, seeded like the slave's own emulator
    (``rths_slave.kinds.site_seed``); an unknown site is a ValueError."""
    dt_s = cfg.run.dt_s / kinds.site_config(cfg, site).plant.substeps
    return kinds.emulated_plant(cfg, site, dt_s, dt_s)


def _measurement(p: Plant) -> tuple:
    """The plant's measurement in frame order: disp, vel, accel, force, amd stroke, amd vel."""
    return p.disp_m, p.vel_mps, p.accel_mps2, p.force_n, p.amd_stroke_m, p.amd_vel_mps


class ControllerEmulator:
    """Serves one site's plant on a UDP socket until ``stop`` is set."""

    def __init__(self, site: str, cfg: Config, listen: str, faults: FaultConfig,
                 log=None) -> None:
        self.site = site
        self.cfg = cfg
        self.kind = uf.KINDS[cfg.sites[site].kind]
        self.faults = faults
        self.log = log or node_logger(f"controller-{site}").info
        self.plant = make_plant(site, cfg)
        self.stats = ControllerStats()
        self.stop = threading.Event()
        host, port = uf.parse_udp_address(listen)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(0.2)  # to notice ``stop``
        self.address = f"udp/{host}:{self.sock.getsockname()[1]}"

    def serve(self) -> ControllerStats:
        f = self.faults
        rng = random.Random(f.seed)
        cmd = uf.CommandFrame(self.kind)
        meas = uf.MeasurementFrame(self.kind)
        rx = bytearray(uf.COMMAND.size + 64)
        st = self.stats
        sock = self.sock
        i_seq, i_u, i_q, i_fl = uf.C["seq"], uf.C["disp_cmd_m"], uf.C["force_cmd_n"], uf.C["flags"]
        last_seq = 0
        t_first = 0.0
        self.log(f"serving the {self.site} emulator on {self.address}")
        while not self.stop.is_set():
            try:
                n, peer = sock.recvfrom_into(rx)
            except TimeoutError:
                continue
            except OSError as exc:
                st.end = f"socket error: {exc}"
                break
            code = cmd.decode(rx, n)
            if code:
                r = uf.REASONS[code]
                st.bad_commands[r] = st.bad_commands.get(r, 0) + 1
                continue
            v = cmd.values
            seq, flags = v[i_seq], v[i_fl]
            if flags & uf.CMD_PROBE:
                st.probes += 1
                p = self.plant
                sock.sendto(meas.pack(seq, time.time_ns(), *_measurement(p), p.status), peer)
                continue
            if flags & uf.CMD_ABORT:
                st.aborts += 1
                self.log(f"abort from the slave at seq {seq}: holding the plant")
                continue
            if seq == 1:
                if last_seq:
                    self.plant = make_plant(self.site, self.cfg)
                st.tests += 1
                t_first = time.monotonic()
            last_seq = seq
            if f.die_after_s and t_first and time.monotonic() - t_first > f.die_after_s:
                self.log(f"dying as asked (--die-after-s {f.die_after_s:g}) at seq {seq}")
                os._exit(3)
            p = self.plant
            p.exchange(v[i_u], v[i_q], 0)
            p.end_step()
            st.commands += 1
            status = p.status | (uf.ST_SAFE if flags & uf.CMD_SAFE else 0)
            y = p.disp_m + f.disp_offset_m
            if f.disp_noise_m:
                y += rng.uniform(-f.disp_noise_m, f.disp_noise_m)
            buf = meas.pack(seq, time.time_ns(), y, p.vel_mps, p.accel_mps2, p.force_n,
                            p.amd_stroke_m, p.amd_vel_mps, status)
            if f.drop and rng.random() < f.drop:
                st.dropped += 1
                continue
            if f.corrupt and rng.random() < f.corrupt:
                bit = rng.randrange(8 * len(buf))
                buf[bit >> 3] ^= 1 << (bit & 7)
                st.corrupted += 1
            if f.delay_s or f.jitter_s:
                d = f.delay_s + (rng.uniform(-f.jitter_s, f.jitter_s) if f.jitter_s else 0.0)
                if d > 0.0:
                    time.sleep(d)
            sock.sendto(buf, peer)
            st.answers += 1
        st.end = st.end or "stopped"
        sock.close()
        return st


def run_controller_emulator(site: str, cfg: Config, listen: str, faults: FaultConfig,
                            stats_path: str | None = None) -> int:
    """The process: serve until SIGINT/SIGTERM; log (and optionally write) the statistics."""
    from rths_core.process import run_with_signals

    emu = ControllerEmulator(site, cfg, listen, faults)

    def stop(sig: str) -> None:
        emu.stats.end = f"signal {sig}"
        emu.stop.set()

    st = run_with_signals(emu.serve, stop)
    d = asdict(st) | {"site": site, "address": emu.address, "faults": asdict(faults)}
    emu.log(json.dumps(d))
    if stats_path:
        with open(stats_path, "w") as fh:
            json.dump(d, fh, indent=2)
    return 0


def add_controller_emulator_parser(sub) -> None:
    """``rths controller-emulator`` (called from rths.cli.build_parser)."""
    from rths.cli_common import _common, _load

    p = sub.add_parser("controller-emulator",
                       help="a reference lab controller: the site's emulated plant behind the "
                            "UDP frame (docs/udp_frame.md)")
    p.add_argument("site", help="a site of the config (the plant emulated is its kind's)")
    _common(p)
    p.add_argument("--listen", help="udp/HOST:PORT (default: the site's plant.address)")
    p.add_argument("--delay-ms", type=float, default=0.0, help="delay before each answer [ms]")
    p.add_argument("--jitter-ms", type=float, default=0.0, help="uniform +- jitter [ms]")
    p.add_argument("--drop", type=float, default=0.0, help="probability of a dropped answer")
    p.add_argument("--corrupt", type=float, default=0.0,
                   help="probability of a corrupted answer (one bit flipped)")
    p.add_argument("--die-after-s", type=float, default=0.0,
                   help="exit abruptly this long after a test's first command (dead controller)")
    p.add_argument("--disp-noise-m", type=float, default=0.0,
                   help="uniform +- noise on the measured displacement [m] (sensor noise)")
    p.add_argument("--disp-offset-m", type=float, default=0.0,
                   help="constant offset of the measured displacement [m] (a mis-zeroed sensor)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault draws")
    p.add_argument("--stats", help="write the statistics (JSON) here at exit")

    def run(args) -> int:
        cfg = _load(args)
        if args.site not in cfg.sites:
            print(f"rths: unknown site {args.site!r}: the config's sites are "
                  f"{', '.join(cfg.site_names())}", file=sys.stderr)
            return 1
        listen = args.listen or cfg.sites[args.site].plant.address
        if not listen:
            print(f"rths: give --listen udp/HOST:PORT (the config has no "
                  f"{args.site}.plant.address)", file=sys.stderr)
            return 1
        for name in ("drop", "corrupt"):
            if not 0.0 <= getattr(args, name) <= 1.0:
                print(f"rths: --{name} must be a probability in [0, 1]", file=sys.stderr)
                return 1
        if min(args.delay_ms, args.jitter_ms, args.die_after_s, args.disp_noise_m) < 0:
            print("rths: --delay-ms, --jitter-ms, --die-after-s and --disp-noise-m must be >= 0",
                  file=sys.stderr)
            return 1
        try:
            uf.parse_udp_address(listen)
        except ValueError as exc:
            print(f"rths: --listen: {exc}", file=sys.stderr)
            return 1
        faults = FaultConfig(delay_s=args.delay_ms * 1e-3, jitter_s=args.jitter_ms * 1e-3,
                             drop=args.drop, corrupt=args.corrupt,
                             die_after_s=args.die_after_s, disp_noise_m=args.disp_noise_m,
                             disp_offset_m=args.disp_offset_m, seed=args.seed)
        try:
            return run_controller_emulator(args.site, cfg, listen, faults, args.stats)
        except OSError as exc:
            print(f"rths: cannot listen on {listen}: {exc.strerror}", file=sys.stderr)
            return 1

    p.set_defaults(fn=run)
