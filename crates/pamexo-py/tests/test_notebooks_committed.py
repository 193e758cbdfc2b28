"""The notebooks in examples/ are committed executed: each holds figures and no error, and
uses the public API only (the tests re-execute them with nbmake)."""

import json
import pathlib

import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[3] / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 4


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_a_committed_notebook_shows_its_figures_and_uses_the_public_api(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    outputs = [o for c in code for o in c.get("outputs", [])]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert images, f"{path.name}: no figure in its outputs (run scripts/execute-notebooks.py)"
    assert not errors, f"{path.name}: {errors[0].get('ename')}: {errors[0].get('evalue')}"
    assert all(c.get("execution_count") for c in code), f"{path.name}: a code cell was not run"
    source = "\n".join("".join(c["source"]) for c in code)
    assert "_native" not in source, f"{path.name}: uses the private pamexo._native"
    assert 'matplotlib.use("Agg")' not in source, f"{path.name}: suppresses its inline figures"
