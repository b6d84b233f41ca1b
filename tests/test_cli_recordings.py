"""CLI conventions and self-contained recordings: --version, exit codes, --set errors,
refused overwrites, and a recording that replays bit for bit from another folder."""

import shutil

from rths_cli_helpers import PAPER, record, rths, sha256


def test_moved_recording_replays_bit_for_bit_without_records(tmp_path):
    rec = record(tmp_path, "kobe", "jmakobe7_amd")
    moved = tmp_path / "archive" / "kobe.mcap"
    moved.parent.mkdir()
    shutil.move(rec, moved)
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    p = rths("replay", moved, cwd=elsewhere, records=False)
    assert p.returncode == 0, p.stderr
    assert "replayed 3000 steps" in p.stdout and "bit for bit" in p.stdout


def test_version_usage_and_help():
    p = rths("--version")
    assert p.returncode == 0 and p.stdout.startswith("rths ")
    p = rths("no-such-command")
    assert p.returncode == 64
    p = rths("play")
    assert p.returncode == 64  # missing FILE
    p = rths("--help")
    assert "exit codes" in p.stdout and "64" in p.stdout and "check failed" in p.stdout


def test_set_errors_name_the_set():
    p = rths("config", "show", PAPER / "takatori10_amd.toml", "--set", "run.dt_s=-1")
    assert p.returncode == 1 and "from --set run.dt_s=-1" in p.stderr
    assert "Traceback" not in p.stderr


def test_simulate_refuses_to_overwrite(tmp_path):
    out = tmp_path / "keep.mcap"
    out.write_bytes(b"precious")
    before = sha256(out)
    p = rths("simulate", "--set", "run.duration_s=1", "--out", out, cwd=tmp_path)
    assert p.returncode == 1 and "--force" in p.stderr and "Traceback" not in p.stderr
    assert sha256(out) == before


def test_play_needs_an_endpoint(tmp_path):
    p = rths("play", tmp_path / "x.mcap")
    assert p.returncode == 64 and "--connect" in p.stderr
