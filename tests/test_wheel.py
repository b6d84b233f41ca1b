"""The wheel stands alone: built from the sources, installed in a fresh venv (no repository on
the path, beside another distribution's ``protocol`` package), it imports, runs the paper's
test from its packaged example and the vRTHS benchmark's runtime case.

The fresh venv reuses this venv's installed dependencies (a .pth to its site-packages, the
wheel installed with --no-deps), so the test needs no index and takes about a minute.
"""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SKIP = {".git", ".venv", "runs", "build", "dist", "__pycache__", ".pytest_cache",
        ".ruff_cache", ".hypothesis", "lab-certs", "site"}
OTHER_PROTOCOL = ('"""Another distribution\'s top-level package of the same name."""\n'
                  'WHO = "other"\n')


def _copy_sources(dst: Path) -> Path:
    """The repository's sources (no venv, no build products) in ``dst/src``."""
    src = dst / "src"
    shutil.copytree(ROOT, src, ignore=lambda d, names: [
        n for n in names if n in SKIP or n.endswith(".egg-info")])
    return src


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = _copy_sources(tmp)
    dist = tmp / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                    "--no-build-isolation", "-w", str(dist), str(src)],
                   check=True, capture_output=True, timeout=300)
    (whl,) = dist.glob("rths-*.whl")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=120)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                                "['purelib'])"], capture_output=True, text=True,
                               check=True).stdout.strip())
    # this venv's dependencies (numpy, zenoh...), after the fresh venv's own site-packages
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # a distribution of another project that owns site-packages/protocol (as one on the index
    # does): rths must neither overwrite it nor import it
    (site / "protocol").mkdir()
    (site / "protocol" / "__init__.py").write_text(OTHER_PROTOCOL)
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--quiet",
                    "--no-deps", "--no-index", str(whl)], check=True, capture_output=True,
                   timeout=300)
    work = tmp / "work"  # the working directory of every command: not the repository
    work.mkdir()
    return whl, venv, work


def _run(venv: Path, work: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    r = subprocess.run(list(args), cwd=work, env=env, capture_output=True, text=True,
                       timeout=timeout)
    assert r.returncode == 0, f"{args}: rc {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def test_the_wheel_installs_one_top_level_package_with_its_data(wheel_venv):
    whl, _, _ = wheel_venv
    names = zipfile.ZipFile(whl).namelist()
    assert {n.split("/", 1)[0] for n in names} == {"rths", "rths-0.1.0.dist-info"}
    for want in ("rths/examples/paper/elcentro20_amd.toml",
                 "rths/examples/benchmarks/vrths/case1.toml",
                 "rths/console/static/index.html", "rths/console/static/vendor/uPlot.LICENSE",
                 "rths/_layers/protocol/messages.py", "rths-0.1.0.dist-info/licenses/LICENSE"):
        assert want in names, want
    meta = zipfile.ZipFile(whl).read("rths-0.1.0.dist-info/METADATA").decode()
    assert "License-Expression: Apache-2.0" in meta
    assert "Provides-Extra: console" in meta and "Provides-Extra: analysis" in meta


def test_import_version_and_the_other_protocol_untouched(wheel_venv):
    _, venv, work = wheel_venv
    code = ("import sys, rths, rths.api, rths.recording_api, rths.cli; print(rths.__version__);"
            "print(rths.__file__); import protocol; print(protocol.WHO);"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('recordings', "
            "'rths_core', 'rths_master', 'plant_emulators')))")
    out = _run(venv, work, str(venv / "bin" / "python"), "-c", code).stdout.split("\n")
    assert out[0] == "0.1.0"
    assert out[1].startswith(str(venv)) and str(ROOT) not in out[1]  # the installed copy
    assert out[2] == "other"  # the other distribution's protocol, not ours
    assert out[3] == "[]"  # no layer of ours imported under a top-level name


def test_the_demo_from_the_packaged_example(wheel_venv):
    _, venv, work = wheel_venv
    py = str(venv / "bin" / "python")
    example = _run(venv, work, py, "-c", "import rths; print(rths.example("
                   "'paper/elcentro20_amd.toml'))").stdout.strip()
    assert example.startswith(str(venv))
    # the README's command, from a folder that has no examples/: the packaged one by its name
    _run(venv, work, str(venv / "bin" / "rths"), "run", "examples/paper/elcentro20_amd.toml",
         "--pace", "afap",
         "--set", "run.duration_s=2.0", "--out", "demo.mcap", "--summary", "demo.json",
         "--quiet", "--no-report", timeout=180)
    summary = json.loads((work / "demo.json").read_text())
    assert summary["status"] == "completed" and summary["steps"] == 1000
    info = _run(venv, work, str(venv / "bin" / "rths"), "info", "demo.mcap").stdout
    assert "master/state" in info


def test_the_benchmark_runtime_from_the_packaged_cases(wheel_venv):
    data = os.environ.get("RTHS_VRTHS")
    if not data or not (Path(data) / "Case_1.mat").is_file():
        pytest.skip("RTHS_VRTHS: the vRTHS benchmark's files are not here")
    _, venv, work = wheel_venv
    # one controller of the four (the time): the case's config read from the package
    out = _run(venv, work, str(venv / "bin" / "rths"), "benchmark", "vrths", "--runtime",
               "--cases", "1", "--perturbed", "0", "--controllers", "sample", "--data", data,
               timeout=300).stdout
    assert "sample" in out and "J1" in out, out
