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
    assert out.strip() == str(["Config", "Recording", "RunResult", "SimulationResult", "Stream",
                               "example", "load_config", "open_recording", "run", "simulate",
                               "sweep"])
    for name in rths.__all__:
        assert name in rths.__doc__


def test_simulate_then_open_the_recording_as_arrays(tmp_path):
    cfg = rths.load_config(None, ["run.duration_s=3.0", "ground_motion.pad_s=0.5"])
    assert isinstance(cfg, rths.Config) and cfg.run.duration_s == 3.0
    summary, record = rths.simulate(cfg, out=tmp_path / "api.mcap")
    assert summary["status"] == "completed" and summary["steps"] == 1500
    rec = rths.open_recording(tmp_path / "api.mcap")
    st = rec.streams["master/state"]
    assert st.seq.tolist() == list(range(1, 1501))
    x = st.columns["disp_m[floor1]"]  # per DOF by floor, per site by the site's name
    assert st.units["disp_m[floor1]"] == "m" and x.dtype == float and np.isfinite(x).all()
    assert st["force_meas_n[actuator]"].shape == st["force_meas_n[table]"].shape == (1500,)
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


def test_results_recording_and_stream_are_typed_short_and_named(tmp_path):
    import inspect

    cfg = rths.load_config(None, ["run.duration_s=1.0", "ground_motion.pad_s=0.2"])
    res = rths.simulate(cfg, out=tmp_path / "s.mcap")
    assert isinstance(res, rths.SimulationResult) and res.recording == tmp_path / "s.mcap"
    rec = res.open()
    assert isinstance(rec, rths.Recording) and rec.sites == {"actuator": "actuator",
                                                            "table": "table"}
    assert rec.steps == 500 and rec.status == "completed"
    assert len(repr(rec)) < 200 and "500 steps" in repr(rec) and "actuator" in repr(rec)
    st = rec["master/state"]
    assert isinstance(st, rths.Stream) and len(repr(st)) < 200 and "500 steps" in repr(st)
    assert np.allclose(st.t_s, st.seq * 0.002)
    with np.testing.assert_raises(KeyError):
        st["disp_m[0]"]  # the old positional name: a KeyError listing the columns
    # the signatures and docs are the API's own, not the internals'
    sig = inspect.signature(rths.run)
    assert rths.run.__name__ == "run" and {"out", "pace", "run_dir", "progress"} <= set(
        sig.parameters)
    assert "Parameters" in rths.run.__doc__ and "Parameters" in rths.simulate.__doc__


def test_to_dataframe_and_xarray_carry_units(tmp_path):
    cfg = rths.load_config(None, ["run.duration_s=1.0", "ground_motion.pad_s=0.2"])
    rec = rths.simulate(cfg, out=tmp_path / "s.mcap").open()
    st = rec["master/state"]
    df = st.to_dataframe()
    assert df.index.name == "t_s" and len(df) == 500
    assert df.attrs["units"]["disp_m[floor1]"] == "m"
    assert df.attrs["units"]["abs_accel_mps2[floor1]"] == "m/s^2"
    np.testing.assert_array_equal(df["disp_m[floor1]"].to_numpy(), st["disp_m[floor1]"])
    ds = rec.to_xarray()
    v = ds["master/state:force_meas_n[actuator]"]
    assert v.attrs["units"] == "N" and v.dims == ("t_s",) and v.size == 500
    np.testing.assert_array_equal(v.to_numpy(), st["force_meas_n[actuator]"])
    wide = rec.to_dataframe()
    assert ("actuator/feedback", "force_n") in wide.columns
    assert wide.attrs["units"][("actuator/feedback", "force_n")] == "N"


def test_run_is_quiet_and_leaves_no_folder_unless_asked(tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    cfg = rths.load_config(None, ["run.duration_s=0.5", "ground_motion.pad_s=0.1"])
    res = rths.run(cfg, pace="afap", insecure=True)
    assert res.ok and res.summary["status"] == "completed" and res.summary["steps"] == 250
    assert res.recording is None and res.run_dir is None
    assert list(tmp_path.iterdir()) == []  # no runs/<name>-<time>/ in the working directory
    out, _ = capfd.readouterr()
    assert out == ""  # no progress on stdout
    kept = rths.run(cfg, tmp_path / "r.mcap", pace="afap", insecure=True,
                    run_dir=tmp_path / "runs")
    assert kept.ok and kept.open().steps == 250 and (tmp_path / "runs").is_dir()
