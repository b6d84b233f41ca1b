"""Config loading: validation errors name the file and the field; overrides; examples."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from rths_core.config import Config, ConfigError, config_hash, load_config

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples" / "paper").glob("*.toml"))


def test_defaults_validate_and_are_frozen():
    c = Config()
    with pytest.raises(ValidationError, match="frozen"):
        c.run.dt_s = 0.001  # type: ignore[misc]


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_paper_examples_validate(path):
    c = load_config(path)
    assert c.run.name == path.stem
    assert c.model.mass_kg == 160_000


def test_examples_cover_the_papers_cases():
    names = {p.stem for p in EXAMPLES}
    assert {"elcentro20_amd", "elcentro20_nocontrol", "takatori10_amd", "takatori10_nocontrol",
            "jmakobe7_amd", "jmakobe7_nocontrol", "elcentro50_amd", "elcentro80_amd"} <= names


def test_error_names_file_and_field(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[structure]\nmass_kg = -1\n[run]\npace = 'fast'\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    msg = str(e.value)
    assert "bad.toml" in msg
    assert "model.mass_kg" in msg
    assert "run.pace" in msg


def test_unknown_field_is_rejected(tmp_path):
    p = tmp_path / "typo.toml"
    p.write_text("[structure]\nmas_kg = 1\n")
    with pytest.raises(ConfigError, match="model.mas_kg"):
        load_config(p)


def test_broken_toml_names_the_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[run\nname = 1")
    with pytest.raises(ConfigError, match="broken.toml"):
        load_config(p)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.toml")


def test_set_overrides_with_types():
    c = load_config(EXAMPLES[0], ["ground_motion.scale=0.5", "amd_control.enabled=false",
                                  "run.name=abc", "force_correction.cutoff_hz=0.5"])
    assert c.ground_motion.scale == 0.5
    assert c.amd_control.enabled is False
    assert c.run.name == "abc"
    assert c.force_correction.cutoff_hz == 0.5


def test_set_bad_value_is_a_clear_error():
    with pytest.raises(ConfigError, match="run.dt_s"):
        load_config(None, ["run.dt_s=-2"])
    with pytest.raises(ConfigError, match="expected dotted.key=value"):
        load_config(None, ["run.dt_s"])


def test_hash_ignores_pace_and_network_but_not_physics():
    a = load_config(None)
    assert config_hash(a) == config_hash(load_config(None, ["run.pace=realtime"]))
    assert config_hash(a) != config_hash(load_config(None, ["model.mass_kg=1000"]))


def test_cli_config_show_and_schema():
    env_py = sys.executable
    out = subprocess.run([env_py, "-m", "rths.cli", "config", "show", str(EXAMPLES[0]),
                          "--set", "ground_motion.scale=0.3"], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert json.loads(out.stdout)["ground_motion"]["scale"] == 0.3
    out = subprocess.run([env_py, "-m", "rths.cli", "config", "schema"], capture_output=True,
                         text=True, check=True, cwd=ROOT)
    schema = json.loads(out.stdout)
    assert "model" in schema["properties"] and "sites" in schema["properties"]
    bad = subprocess.run([env_py, "-m", "rths.cli", "config", "show", "--set", "run.dt_s=0"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 1
    assert "run.dt_s" in bad.stderr
