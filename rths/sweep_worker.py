"""What a sweep sets on a Dask worker it did not start (a lab's cluster): a worker plugin,
imported only where Dask is (``rths.sweep_engine.quiet_profiler`` registers it)."""

from __future__ import annotations

from distributed import WorkerPlugin


class QuietProfiler(WorkerPlugin):
    """Stops the worker's statistical profiler (its periodic stack walks of the running task,
    ``rths.sweep_engine.NO_PROFILER``'s reason); idempotent, so registered once per sweep."""

    idempotent = True
    name = "rths-quiet-profiler"

    def setup(self, worker) -> None:
        for key in ("profile", "profile-cycle"):
            pc = worker.periodic_callbacks.pop(key, None)
            if pc is not None:
                pc.stop()
