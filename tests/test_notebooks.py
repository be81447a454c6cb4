"""The tutorial notebooks run top to bottom, with a small budget injected.

Each notebook has a cell tagged ``parameters`` that sets ``BUDGET``; the test adds a cell
right after it with a smaller budget, then executes the notebook with nbclient in a
kernel that runs this interpreter (so the notebooks see the installed basil-gp).
``python tests/test_notebooks.py`` re-executes the notebooks with their own budget and
saves them with their outputs (the committed copies).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
if not NOTEBOOKS.is_dir():  # tests run from a copy without the notebooks
    pytest.skip(f"the notebooks are not here ({NOTEBOOKS})", allow_module_level=True)
# A budget per notebook that keeps the whole module to a few seconds of search.
BUDGETS = {
    "01_quickstart.ipynb": 10,
    "02_hand_written_policies.ipynb": 3,
    "03_deap_scripting.ipynb": 3,
    "04_archive_exploration.ipynb": 2,
    "05_custom_tasks.ipynb": 3,
}
KERNEL = "basil-gp-tests"


def _kernel_manager(kernel_dir: Path):
    """A kernel manager whose kernel is ``sys.executable``, whatever kernels are installed."""
    from jupyter_client import KernelManager
    from jupyter_client.kernelspec import KernelSpecManager

    spec_dir = kernel_dir / KERNEL
    spec_dir.mkdir(parents=True, exist_ok=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "basil-gp tests",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec), encoding="utf-8")
    return KernelManager(
        kernel_name=KERNEL, kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(kernel_dir)])
    )


def execute(path: Path, workdir: Path, budget: int | None = None):
    """Run the notebook at ``path`` in ``workdir`` (with ``BUDGET = budget`` when given)."""
    nb = nbformat.read(path, as_version=4)
    if budget is not None:
        index = next(
            i for i, cell in enumerate(nb.cells) if "parameters" in cell.metadata.get("tags", ())
        )
        injected = nbformat.v4.new_code_cell(f"BUDGET = {budget}  # injected by the tests")
        nb.cells.insert(index + 1, injected)
    km = _kernel_manager(workdir / "kernels")
    client = nbclient.NotebookClient(
        nb,
        km=km,
        timeout=300,
        record_timing=False,
        coalesce_streams=True,
        resources={"metadata": {"path": str(workdir)}},
    )
    try:
        client.execute()
    finally:  # nbclient leaves a kernel manager it was given running
        if km.has_kernel:
            km.shutdown_kernel(now=True)
    return nb


def text_output(nb) -> str:
    """Everything the notebook printed or displayed as text."""
    parts = []
    for cell in nb.cells:
        for output in cell.get("outputs", ()):
            if output.get("output_type") == "stream":
                parts.append(output["text"])
            elif "data" in output:
                parts.append(output["data"].get("text/markdown", ""))
                parts.append(output["data"].get("text/plain", ""))
    return "".join(parts)


def test_every_notebook_is_tested():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == sorted(BUDGETS)


@pytest.mark.parametrize("name", sorted(BUDGETS))
def test_notebook_has_a_budget_cell(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    cells = [c for c in nb.cells if "parameters" in c.metadata.get("tags", ())]
    assert len(cells) == 1 and re.search(r"^BUDGET = \d+", cells[0].source, re.M)


@pytest.mark.parametrize("name", sorted(BUDGETS))
def test_committed_outputs_are_clean(name):
    """The committed copy was executed top to bottom, in order, without an error."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    assert not any(o.get("output_type") == "error" for c in code for o in c.outputs)


@pytest.mark.parametrize("name", sorted(BUDGETS))
def test_notebook_runs(name, tmp_path):
    nb = execute(NOTEBOOKS / name, tmp_path, budget=BUDGETS[name])
    printed = text_output(nb)
    if name == "01_quickstart.ipynb":
        mean = float(re.search(r"test return (-?[\d.]+)", printed).group(1))
        assert mean > 150, printed  # ten generations already balance the pole for a while
    elif name == "02_hand_written_policies.ipynb":
        assert "unsupported operator '>='" in printed and "did you mean 'velocity'" in printed
        assert int(re.search(r"^(\d+) generations", printed, re.M).group(1)) <= BUDGETS[name]
    elif name == "04_archive_exploration.ipynb":
        assert "| rules | predicates |" in printed and "def act(obs) -> int:" in printed
    elif name == "05_custom_tasks.ipynb":
        assert "exact: True" in printed and "by hand: test return" in printed
        assert "s[" not in printed  # the policies speak the names given to get_task


if __name__ == "__main__":  # python tests/test_notebooks.py [NAME ...]: refresh the outputs
    import tempfile

    for name in sys.argv[1:] or sorted(BUDGETS):
        with tempfile.TemporaryDirectory() as tmp:
            executed = execute(NOTEBOOKS / name, Path(tmp))  # the default budget
        nbformat.write(executed, NOTEBOOKS / name)
        print(f"executed and saved {NOTEBOOKS / name}")
