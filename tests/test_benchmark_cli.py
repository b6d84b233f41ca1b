"""``rths benchmark vrths``: the table the benchmark's way, and its input errors."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from rths import vrths_model
from rths.cli import main

DATA = Path(os.environ.get(vrths_model.DATA_ENV, "/work/shared/benchmarks/vrths"))


@pytest.mark.skipif(not (DATA / "Case_1.mat").is_file(), reason=f"no benchmark files in {DATA}")
def test_benchmark_prints_the_published_row_beside_the_runs(capsys, tmp_path):
    rc = main(["benchmark", "vrths", "--data", str(DATA), "--cases", "2", "--perturbed", "1",
               "--controllers", "sample", "--json", str(tmp_path / "j.json")])
    out, err = capsys.readouterr()
    assert rc == 0
    lines = out.splitlines()
    pub = next(line for line in lines if line.startswith("published sample"))
    assert pub.split()[2:] == [f"{v:.1f}" for v in vrths_model.PUBLISHED_SAMPLE[2]]
    row = next(line for line in lines if line.startswith("sample (lead + PI), nominal"))
    j = [float(v) for v in row.split(",", 1)[1].split()[1:10]]
    assert j[0] == pytest.approx(4.6, abs=0.05) and j[1] == pytest.approx(9.8, rel=0.05)
    assert any(line.strip().startswith("1 perturbed, mean") for line in lines)
    assert "[   2/2 runs]" in err  # the progress display
    assert (tmp_path / "j.json").is_file()


def test_benchmark_input_errors(capsys, tmp_path, monkeypatch):
    monkeypatch.delenv(vrths_model.DATA_ENV, raising=False)
    assert main(["benchmark", "vrths"]) == 1
    assert f"set {vrths_model.DATA_ENV}" in capsys.readouterr().err
    assert main(["benchmark", "vrths", "--data", str(tmp_path / "nope")]) == 1
    assert "is not a folder" in capsys.readouterr().err
    assert main(["benchmark", "vrths", "--data", str(tmp_path), "--controllers", "magic"]) == 1
    assert "--controllers: ['magic'] not in sample" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["benchmark", "other"])
    assert e.value.code == 64


@pytest.mark.skipif(not (DATA / "Case_1.mat").is_file(), reason=f"no benchmark files in {DATA}")
def test_benchmark_through_the_runtime(capsys):
    """--runtime: the case's config through the step core and the servo loop."""
    rc = main(["benchmark", "vrths", "--data", str(DATA), "--runtime", "--cases", "4",
               "--perturbed", "0", "--controllers", "pid_tsc"])
    out, _ = capsys.readouterr()
    assert rc == 0 and "the runtime: step core + servo loop" in out
    row = next(line for line in out.splitlines() if line.startswith("PID + TSC, nominal"))
    j = [float(v) for v in row.split(",", 1)[1].split()[1:10]]
    assert j[0] <= 1.0 and j[1] <= 3.0  # J1 <= 1 ms, J2 <= 3 % with the benchmark's noise
