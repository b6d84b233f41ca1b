"""The documented Python API of the top package: config, simulate, run, recordings as arrays."""

import subprocess
import sys

import numpy as np

import rths


def test_import_is_lazy_and_names_are_the_documented_ones():
    # `import rths` must not pull numpy/scipy in (the CLI's start-up); the names load on use
    code = ("import sys, rths; assert 'scipy' not in sys.modules and 'numpy' not in sys.modules;"
            "print(sorted(rths.__all__))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == str(["Config", "load_config", "open_recording", "run", "simulate",
                               "sweep"])
    for name in rths.__all__:
        assert name in rths.__doc__ or name == "Config"


def test_simulate_then_open_the_recording_as_arrays(tmp_path):
    cfg = rths.load_config(None, ["run.duration_s=3.0", "ground_motion.pad_s=0.5"])
    assert isinstance(cfg, rths.Config) and cfg.run.duration_s == 3.0
    summary, record = rths.simulate(cfg, out=tmp_path / "api.mcap")
    assert summary["status"] == "completed" and summary["steps"] == 1500
    rec = rths.open_recording(tmp_path / "api.mcap")
    st = rec.streams["master/state"]
    assert st.seq.tolist() == list(range(1, 1501))
    x = st.columns["disp_m[0]"]
    assert st.units["disp_m[0]"] == "m" and x.dtype == float and np.isfinite(x).all()
    assert np.abs(x).max() > 0  # the building moved under the record
    fb = rec.streams["actuator/feedback"]
    assert fb.seq.size == 1500 and fb.units["force_n"] == "N"


def test_unknown_name_is_a_clear_error():
    try:
        rths.no_such_thing  # noqa: B018
    except AttributeError as e:
        assert "no_such_thing" in str(e)
    else:
        raise AssertionError("an unknown name must raise")


def test_the_api_names_survive_the_import_of_every_module():
    # a submodule named like an API name would replace it on the package once imported
    import pkgutil

    for m in pkgutil.iter_modules(rths.__path__):
        assert m.name not in rths.__all__, f"rths/{m.name}.py shadows rths.{m.name}"
