"""Helpers for the CLI tests: run ``rths`` as a real process and make short real recordings."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

from rths.verdict import EXIT_INVALID

ROOT = Path(__file__).resolve().parent.parent
RECORDS = os.environ.get("RTHS_RECORDS", "/work/shared/ground_motions")
PAPER = ROOT / "examples" / "paper"
# 5 s of lead-in at rest + 1 s of record: 3000 steps, short but with motion
SHORT = ("run.duration_s=6",)
# a realtime run that a loaded 2-core machine's stalls of seconds do not abort (the misses are
# held and counted, a real difference to the afap run): for tests of what reads recordings
REALTIME = ("run.pace='realtime'", "timing.max_consecutive_misses=5000",
            "safety.watchdog_steps=5000")


def env(records: bool = True) -> dict[str, str]:
    e = {k: v for k, v in os.environ.items() if k != "RTHS_RECORDS"}
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    if records:
        e["RTHS_RECORDS"] = RECORDS
    return e


def rths(*args: str, cwd: Path | None = None, records: bool = True,
         timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m rths.cli ARGS`` in a fresh process; text output captured."""
    return subprocess.run([sys.executable, "-m", "rths.cli", *map(str, args)], cwd=cwd,
                          env=env(records), capture_output=True, text=True, timeout=timeout)


def record(tmp: Path, name: str, case: str = "takatori10_amd", *sets: str,
           simulate: bool = False) -> Path:
    """A real recording of ``examples/paper/<case>.toml`` (``rths run`` afap, or simulate)."""
    out = tmp / f"{name}.mcap"
    over = [a for s in (*SHORT, f"run.out_dir='{tmp}'", *sets) for a in ("--set", s)]
    cmd = (["simulate"] if simulate else ["run", "--no-report", "--quiet"])
    p = rths(*cmd, PAPER / f"{case}.toml", *over, "--out", out, cwd=tmp)
    # completed: 0 (valid or questionable); a realtime run on a shared VM may be completed but
    # judged invalid on its timing or tracking (exit 4, the verdict's: docs/monitors.md)
    realtime = any("realtime" in str(a) for a in (*cmd, *over))
    assert p.returncode in ((0, EXIT_INVALID) if realtime else (0,)), p.stderr
    return out


class RecordingCache:
    """``record`` once per session: the first call with a case, its sets and ``simulate``
    makes the recording in ``folder``; every call (the first too) gets its own copy at
    ``tmp/<name>.mcap``, so a module's tests see the same file as from its own run (an afap
    run is lockstep: the same config gives the same physics) while writing beside it only in
    their own folder. Saves a run of four node processes per module that asks again."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.made: dict[tuple, Path] = {}

    def __call__(self, tmp: Path, name: str, case: str = "takatori10_amd", *sets: str,
                 simulate: bool = False) -> Path:
        key = (case, sets, simulate)
        if key not in self.made:
            own = self.folder / f"r{len(self.made)}"
            own.mkdir()
            self.made[key] = record(own, name, case, *sets, simulate=simulate)
        out = Path(tmp) / f"{name}.mcap"
        shutil.copyfile(self.made[key], out)
        return out


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
