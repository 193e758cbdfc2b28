"""Executes the notebooks in place, so that they are committed with their outputs (figures
included): `.venv/bin/python scripts/execute-notebooks.py examples/*.ipynb`. The tests
re-execute them (nbmake) without writing."""

import pathlib
import sys

import nbclient
import nbformat

for name in sys.argv[1:]:
    path = pathlib.Path(name)
    nb = nbformat.read(path, as_version=4)
    # cell ids (nbformat 4.5), fixed by position so that a re-run keeps them
    nb.nbformat_minor = max(nb.nbformat_minor, 5)
    for i, cell in enumerate(nb.cells):
        cell["id"] = f"cell-{i}"
    client = nbclient.NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()
    # no run-dependent metadata: the committed file changes only when an output does
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
    nbformat.write(nb, path)
    print(f"{path}: executed, {sum(c.cell_type == 'code' for c in nb.cells)} code cells")
