"""The documentation site builds with ``mkdocs --strict``: every page in the nav, every link
and every API reference resolves (a canary with a broken link must fail the same build)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytest.importorskip("mkdocs")
pytest.importorskip("mkdocstrings")


def _build(config: Path, site: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f",
                           str(config), "-d", str(site)], capture_output=True, text=True,
                          env=env, timeout=300, cwd=ROOT)


def _config(tmp: Path, docs: Path) -> Path:
    text = (ROOT / "mkdocs.yml").read_text()
    assert "docs_dir: docs\n" in text and 'paths: ["."]' in text
    cfg = tmp / "mkdocs.yml"
    cfg.write_text(text.replace("docs_dir: docs\n", f"docs_dir: {docs}\n")
                   .replace('paths: ["."]', f'paths: ["{ROOT}"]'))
    return cfg


def test_the_site_builds_strict_with_the_api_reference(tmp_path):
    r = _build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert r.returncode == 0, r.stderr[-4000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("rths.api.run", "rths.api.simulate", "rths.recording_api.Recording",
                 "rths.recording_api.Stream.to_dataframe", "rths.packaged.example"):
        assert f'id="{name}"' in api, name
    gallery = (tmp_path / "site" / "gallery" / "index.html").read_text()
    assert gallery.count("<img") >= 6


def test_a_broken_link_fails_the_strict_build(tmp_path):
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs)
    with (docs / "python.md").open("a") as f:
        f.write("\nSee [a page that is not there](no_such_page.md).\n")
    r = _build(_config(tmp_path, docs), tmp_path / "site")
    assert r.returncode != 0 and "no_such_page.md" in r.stderr
    # the same copy without the broken link builds: the failure was the link
    shutil.copy(ROOT / "docs" / "python.md", docs / "python.md")
    assert _build(_config(tmp_path, docs), tmp_path / "site").returncode == 0
