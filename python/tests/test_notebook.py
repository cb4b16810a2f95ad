"""The example notebook runs from top to bottom, and its own checks hold: the exact engine
within 1% of Kolafa-Rottner at 0.3 and 0.5, and substeps that close the time-stepped gap."""
import os

import nbclient
import nbformat

NOTEBOOK = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        "examples", "trade.ipynb")


def test_the_trade_notebook_runs_and_its_checks_hold():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3").execute()
    printed = "".join(o.get("text", "") for c in nb.cells for o in c.get("outputs", []))
    assert "Kolafa-Rottner" in printed
    assert any("image/png" in o.get("data", {}) for c in nb.cells for o in c.get("outputs", []))
