"""Checks made before any node process starts (``rths run``, ``rths node``): output paths
writable, the ground-motion record readable, the run's arrays within the machine's memory.
Each failure is a ``PreflightError`` whose message names the file or the setting, so a test
that cannot run fails at once instead of after the handshake or at the end of the run.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

from rths_core.config import Config, ConfigError, check_amd_substep
from rths_core.ground.named import load_record
from rths_master.ground import records_dir

# float64 arrays per step held by the master (records, time stamps) and by the ground-motion
# preparation (padded record, filter passes, integrals), with headroom: an upper estimate
BYTES_PER_STEP = 8 * 64
MEMORY_FRACTION = 0.5  # of MemAvailable a run may plan to use


class PreflightError(ConfigError):
    """A test that cannot start; the message says what to change."""


def check_writable(*files: Path) -> None:
    """Each file's folder is created if needed and must accept a new file; an existing file
    must be writable and not a folder."""
    for f in files:
        f = Path(f)
        if f.is_dir():
            raise PreflightError(f"{f}: is a folder, not a file")
        if f.exists() and not os.access(f, os.W_OK):
            raise PreflightError(f"{f}: not writable")
        try:
            f.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=f.parent, prefix=".rths-probe-"):
                pass
        except OSError as exc:
            raise PreflightError(f"{f}: cannot write there: {exc.strerror or exc}") from None


def mem_available_bytes() -> int | None:
    """MemAvailable of /proc/meminfo [bytes]; None where unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def planned_steps(cfg: Config, record_duration_s: float) -> int:
    """Steps of the run: duration_s / dt, or (pad lead-in + record + tail) / dt."""
    if cfg.run.duration_s > 0:
        return int(round(cfg.run.duration_s / cfg.run.dt_s))
    total_s = cfg.ground_motion.pad_s + record_duration_s + cfg.run.tail_s
    return int(math.ceil(total_s / cfg.run.dt_s))


def check_memory(n_steps: int, available: int | None = None) -> None:
    """The run's arrays, ``n_steps * BYTES_PER_STEP``, must fit in MEMORY_FRACTION of the
    available memory."""
    need = n_steps * BYTES_PER_STEP
    avail = mem_available_bytes() if available is None else available
    if avail is not None and need > MEMORY_FRACTION * avail:
        raise PreflightError(
            f"run.dt_s too small for this machine: {n_steps:,} steps need about "
            f"{need / 2**30:.1f} GiB of arrays, {avail / 2**30:.1f} GiB available; use a larger "
            f"dt_s or a shorter run.duration_s")


def preflight(cfg: Config, outputs: list[Path]) -> int:
    """Every check before a test starts; returns the planned number of steps. A record that
    cannot be read raises the ground-motion module's ``RecordError``."""

    check_writable(*outputs)
    for name in cfg.site_names("table"):  # the table slaves' AMD emulator, before any start
        check_amd_substep(name, cfg.sites[name], cfg.run.dt_s)
    gm = load_record(cfg.ground_motion.record, records_dir(cfg))
    n = planned_steps(cfg, gm.duration_s)
    check_memory(n)
    return n
