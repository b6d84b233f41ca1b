"""The notebooks of examples/notebooks execute from top to bottom (nbclient), so they never
rot: the paper's test from the API, a recording analysed with pandas, the vRTHS benchmark."""

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("pandas")

NOTEBOOKS = Path(__file__).resolve().parent.parent / "examples" / "notebooks"


@pytest.mark.parametrize("name", ["paper_test", "recording_pandas", "benchmark"])
def test_the_notebook_runs(name, tmp_path):
    if name == "benchmark" and not (Path(os.environ.get("RTHS_VRTHS", "/nonexistent"))
                                    / "Case_1.mat").is_file():
        pytest.skip("RTHS_VRTHS: the vRTHS benchmark's files are not here")
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")  # kept clean
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    outs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outs if o.output_type == "error"]
    last = [c for c in nb.cells if c.cell_type == "code"][-1]
    assert any(o.output_type == "execute_result" for o in last.outputs)  # its table / value
    if name == "paper_test":  # the drift and the RC column's loop, drawn
        assert any("image/png" in o.get("data", {}) for o in outs)
