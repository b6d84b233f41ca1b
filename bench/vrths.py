"""``make bench``-style heavy run of the vRTHS table: ``rths benchmark vrths`` with every
controller (today's ATS included), 20 perturbed plants per case, two workers.

    RTHS_VRTHS=<folder of the benchmark's .mat files> .venv/bin/python -m bench.vrths \
        [rths benchmark options, e.g. --perturbed 20 --jobs 2 --json bench/vrths_results.json]
"""

from __future__ import annotations

import sys

from rths.cli import main

DEFAULTS = ["--controllers", "sample,pid_tsc,ats,ats_filtered,model_ff", "--jobs", "2",
            "--json", "bench/vrths_results.json"]

if __name__ == "__main__":
    sys.exit(main(["benchmark", "vrths", *DEFAULTS, *sys.argv[1:]]))
