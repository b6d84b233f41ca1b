"""The Python API's functions and result types (re-exported by :mod:`rths`).

Quiet by default: no progress display, and no files unless asked for (``out=``, ``summary=``,
``run_dir=``). Units are SI throughout (m, s, N, kg); time stamps are int nanoseconds.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

from rths_core.config import Config

if TYPE_CHECKING:
    from rths.recording_api import Recording
    from rths_master.core import StepRecord
    from rths_master.summary_model import RunSummary

Pace = Literal["afap", "realtime"]


class _SimulationFields(NamedTuple):
    summary: dict[str, Any]
    record: StepRecord


class SimulationResult(_SimulationFields):
    """What :func:`simulate` returns; unpacks as ``summary, record = rths.simulate(cfg)``.

    Attributes
    ----------
    summary
        The run's summary (status, steps, peaks, tracking errors...), as ``rths simulate``
        writes it to JSON.
    record
        Per-step arrays of the numerical model (``x``, ``v``, ``a`` per DOF [m, m/s, m/s²],
        ``feedback[site]``...), row = step index.
    recording
        The MCAP written (``out=``), or None.

    ``typed_summary()`` gives the summary as a typed ``RunSummary``.
    """

    recording: Path | None

    def __new__(cls, summary: dict[str, Any], record: StepRecord,
                recording: Path | None = None) -> SimulationResult:
        self = super().__new__(cls, summary, record)
        self.recording = recording
        return self

    def open(self) -> Recording:
        """The recording as arrays (:func:`open_recording`); needs ``out=``."""
        return _open_written(self.recording)

    def typed_summary(self) -> RunSummary:
        """The summary as a typed ``rths_master.summary_model.RunSummary`` (its sections as
        attributes, e.g. ``.latency.rtt_p99_ms``); ``summary`` is its JSON."""
        return _typed(self.summary)


class _RunFields(NamedTuple):
    exit_code: int
    summary: dict[str, Any]


class RunResult(_RunFields):
    """What :func:`run` returns; unpacks as ``exit_code, summary = rths.run(cfg)``.

    Attributes
    ----------
    exit_code
        0: the test completed; 1: it aborted (``summary["abort_reason"]`` says why).
    summary
        The run's summary, as ``rths run --summary`` writes it.
    recording
        The MCAP written (``out=``), or None.
    run_dir
        The run's folder (config, node logs, recorder statistics): ``run_dir=`` if given, a
        failed run's kept temporary folder (to read its logs), else None (removed).

    ``typed_summary()`` gives the summary as a typed ``RunSummary``.
    """

    recording: Path | None
    run_dir: Path | None

    def __new__(cls, exit_code: int, summary: dict[str, Any], recording: Path | None = None,
                run_dir: Path | None = None) -> RunResult:
        self = super().__new__(cls, exit_code, summary)
        self.recording, self.run_dir = recording, run_dir
        return self

    @property
    def ok(self) -> bool:
        """The test completed."""
        return self.exit_code == 0

    def open(self) -> Recording:
        """The recording as arrays (:func:`open_recording`); needs ``out=``."""
        return _open_written(self.recording)

    def typed_summary(self) -> RunSummary:
        """The summary as a typed ``rths_master.summary_model.RunSummary`` (its sections as
        attributes, e.g. ``.latency.rtt_p99_ms``); ``summary`` is its JSON."""
        return _typed(self.summary)


def _typed(summary: dict[str, Any]) -> RunSummary:
    from rths_master.summary_model import parse
    return parse(summary)


def _open_written(path: Path | None) -> Recording:
    if path is None:
        raise ValueError("no recording was written: pass out='file.mcap'")
    return open_recording(path)


def load_config(path: str | Path | None = None, overrides: list[str] | None = None) -> Config:
    """Load and validate a test's config, frozen.

    Parameters
    ----------
    path
        A TOML or JSON file; None: the defaults, the paper's test (El Centro 1940 NS × 0.2,
        the AMD on). The packaged examples are ``rths.packaged.example("paper/...toml")``.
    overrides
        ``section.key=value`` strings applied before validation, as ``rths run --set``
        (``["run.duration_s=3.0", "ground_motion.scale=0.5"]``).

    Raises
    ------
    rths_core.config.ConfigError
        The file cannot be read or a value is invalid; the message names each one.
    """
    from rths_core.config import load_config as _load

    return _load(path, overrides)


def simulate(cfg: Config, out: str | Path | None = None) -> SimulationResult:
    """Run the test in this process with ideal sites, as fast as possible (no network).

    Each specimen is deformed exactly to its target and each table reproduces its floor;
    the emulated specimens and AMDs still supply the forces (``rths simulate``).

    Parameters
    ----------
    cfg
        The test (:func:`load_config`).
    out
        Write a native MCAP recording here (never over an existing file); None: no file.
    """
    from rths.simulation import simulate as _simulate

    path = Path(out) if out is not None else None
    summary, record = _simulate(cfg, out=path)
    return SimulationResult(summary, record, path)


def run(cfg: Config, out: str | Path | None = None, *, pace: Pace | None = None,
        summary: str | Path | None = None, run_dir: str | Path | None = None,
        progress: bool = False, insecure: bool = False,
        node_timeout_s: float = 30.0) -> RunResult:
    """Run the test with one OS process per node (master, slaves, recorder) over Zenoh on
    this machine, as ``rths run`` does.

    Parameters
    ----------
    cfg
        The test (:func:`load_config`).
    out
        Write the recorder's MCAP here; None: the recording is not kept.
    pace
        ``"afap"``: lockstep, as fast as possible (deterministic); ``"realtime"``: on the
        absolute ``run.dt_s`` clock. None: the config's ``run.pace``.
    summary
        Also write the summary JSON here.
    run_dir
        Keep the run's folder (config, node logs, recorder statistics) below this folder;
        None: a temporary folder, removed after a completed run (kept after a failed one:
        ``RunResult.run_dir``).
    progress
        Show the progress of the run on the terminal.
    insecure
        Plain TCP between the nodes; default: mutual TLS with certificates made for the run
        (or the config's ``network.security.tls_dir``).
    node_timeout_s
        How long a node may stay silent before the run is stopped [s].
    """
    from rths.orchestrate import run_distributed
    from rths_core.config import validate_config

    tmp = None if run_dir is not None else Path(tempfile.mkdtemp(prefix="rths-run-"))
    base = Path(run_dir) if run_dir is not None else tmp
    data = cfg.model_dump(mode="json")
    data["run"]["out_dir"] = str(base)
    cfg = validate_config(data, "<api>")
    rc, summ = run_distributed(cfg, pace=pace, out=Path(out) if out is not None else None,
                               summary=Path(summary) if summary is not None else None,
                               quiet=not progress, node_timeout_s=node_timeout_s,
                               insecure=insecure)
    kept: Path | None = base
    if tmp is not None and rc == 0:
        shutil.rmtree(tmp, ignore_errors=True)
        kept = None
    elif run_dir is not None:
        kept = Path(run_dir)
    return RunResult(rc, summ, Path(out) if out is not None else None, kept)


def open_recording(path: str | Path) -> Recording:
    """A native recording (``rths run --out``, ``simulate(out=)``) as arrays per stream.

    ``rec["master/state"]["disp_m[floor1]"]`` is the first floor's displacement [m] at each
    step of ``rec["master/state"].seq``; ``rec.to_dataframe()`` and ``rec.to_xarray()`` give
    the same with the units as attributes.

    Raises
    ------
    recordings.mcap_format.RecordingError
        The file is not a native rths recording (an export, a foreign MCAP) or unreadable.
    """
    from rths.recording_api import Recording

    return Recording.open(path)


__all__ = ["Config", "RunResult", "SimulationResult", "load_config", "open_recording", "run",
           "simulate"]
