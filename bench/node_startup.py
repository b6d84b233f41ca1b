"""What a node process spends before its first message: the CLI's parser (every subcommand
registered, as ``rths node`` builds it), the node's modules and its configure-time objects
(each site's servo loop, one step; the master's ground motion) for the paper's config.

Run as ``python -m bench.node_startup slave|master|recorder [--canary]`` from the repository;
prints one JSON line: ``role``, ``cpu_s`` (user + sys of the process so far), ``wall_s`` (from
the first import), ``modules`` (the scipy, matplotlib, numpy and cryptography packages loaded,
to one dot).
``--canary`` then runs a function that needs scipy.signal (``tests/test_node_startup.py``
checks that the probe sees it). Timings on a loaded machine vary by the load; CPU less so.
"""

from __future__ import annotations

import json
import resource
import sys
import time

HEAVY_PREFIXES = ("scipy", "matplotlib", "numpy", "cryptography")


def main(role: str, canary: bool = False) -> dict:
    t0 = time.perf_counter()
    from rths.cli import build_parser

    build_parser()
    import protocol.zenoh_transport  # noqa: F401
    import rths.daemon  # noqa: F401
    import rths.nodes  # noqa: F401
    import rths.operator  # noqa: F401
    from rths_core.config import load_config

    cfg = load_config("examples/paper/elcentro20_amd.toml")
    if role == "slave":
        import rths_slave.runtime  # noqa: F401
        from rths_slave.site_loops import make_loop

        for s in cfg.site_names():
            make_loop(cfg, s).step(0.001, 0.0, 0.0, 0.0)
    elif role == "master":
        import rths.preflight  # noqa: F401
        import rths_master.loop  # noqa: F401
        import rths_master.summary  # noqa: F401
        from rths_master.ground import prepare_ground

        prepare_ground(cfg)
    elif role == "recorder":
        import recordings.meta  # noqa: F401
        import recordings.recorder  # noqa: F401
        import rths.preflight  # noqa: F401
    else:
        raise SystemExit(f"role {role!r}: slave, master or recorder")
    if canary:  # a function that does use scipy.signal
        import numpy as np

        from rths_core.metrics import delay_xcorr

        delay_xcorr(np.ones(8), np.ones(8), 0.01)
    r = resource.getrusage(resource.RUSAGE_SELF)
    return {"role": role, "cpu_s": round(r.ru_utime + r.ru_stime, 3),
            "wall_s": round(time.perf_counter() - t0, 3),
            "modules": sorted(m for m in sys.modules
                              if m.startswith(HEAVY_PREFIXES) and m.count(".") <= 1
                              and "._" not in m and not m.startswith("numpy."))}


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1] if len(sys.argv) > 1 else "slave",
                          "--canary" in sys.argv[2:])))
