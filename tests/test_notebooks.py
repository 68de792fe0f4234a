"""The study notebooks execute from a clean checkout, and are committed clean.

Every notebook in ``notebooks/`` is executed with nbclient in the Jupyter kernel
``python3`` of this interpreter (ipykernel installs it with ``pip install -e ".[test]"``),
with ``notebooks/`` as working directory (as Jupyter does) and ``SLIPPLAN_NOTEBOOK_QUICK=1``: the
sweeps are smaller, but every cell runs, and the assertions in the cells check the
paper's results (e.g. that the unrestricted run of Sec. 6.1 slips near 7.7 s).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

try:
    import nbformat
    from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
    from nbclient import NotebookClient
except ImportError as err:  # pragma: no cover - the test extra installs them
    pytest.fail(
        f"the notebook test needs nbclient, nbformat and ipykernel ({err}); install them "
        f'with pip install -e ".[test]"',
        pytrace=False,
    )

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = (
    "01_paper_sec61",
    "02_lookahead",
    "03_round_course",
    "04_planned_vs_greedy",
    "05_sensitivity",
    "06_replan",
)
KERNEL = "python3"
#: Seconds any one cell may take (a whole quick-mode notebook takes 10 s to 2.5 min on two
#: busy cores).
CELL_TIMEOUT = 600
#: Names jupyter_client replaces by the running interpreter when it starts a kernel.
_PYTHON_NAMES = {"python", "python3", f"python{sys.version_info[0]}.{sys.version_info[1]}"}


def _check_kernel() -> None:
    """Fail (not skip) with a clear message unless ``python3`` runs this interpreter."""
    try:
        spec = KernelSpecManager().get_kernel_spec(KERNEL)
    except NoSuchKernel:
        pytest.fail(
            f"no Jupyter kernel named {KERNEL!r}: install ipykernel into this environment "
            f'(pip install -e ".[test]"), or run "{sys.executable} -m ipykernel install '
            f'--sys-prefix"',
            pytrace=False,
        )
    exe = spec.argv[0] if spec.argv else ""
    if exe in _PYTHON_NAMES:
        return  # jupyter_client starts the kernel with sys.executable
    if Path(exe).parent != Path(sys.executable).parent:
        pytest.fail(
            f"the {KERNEL!r} kernel ({spec.resource_dir}) runs {exe}, not this interpreter "
            f"{sys.executable}; run \"{sys.executable} -m ipykernel install --sys-prefix\"",
            pytrace=False,
        )


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_executes(name, monkeypatch):
    _check_kernel()
    monkeypatch.setenv("SLIPPLAN_NOTEBOOK_QUICK", "1")
    path = NOTEBOOK_DIR / f"{name}.ipynb"
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name=KERNEL,
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},  # where Jupyter runs it
    )
    client.execute()  # raises CellExecutionError, naming the cell, if any cell fails
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors


def test_notebooks_committed_clean_and_built_from_their_sources():
    spec = importlib.util.spec_from_file_location("slipplan_notebook_build",
                                                  NOTEBOOK_DIR / "build.py")
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    pairs = build.targets()
    assert sorted(dst.stem for _, dst in pairs) == sorted(NOTEBOOKS)
    for src, dst in pairs:
        assert dst.exists(), f"{dst.name} missing: run python notebooks/build.py"
        nb = nbformat.read(dst, as_version=4)
        nbformat.validate(nb)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert not cell.outputs and cell.execution_count is None, (
                    f"{dst.name} is committed with outputs"
                )
        assert dst.read_text() == build.render(build.build(src)), (
            f"{dst.name} differs from {src.relative_to(ROOT)}: run python notebooks/build.py"
        )
