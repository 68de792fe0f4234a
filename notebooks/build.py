"""Build the study notebooks (``notebooks/*.ipynb``) from their readable sources.

Each notebook is written as a Python file in the "percent" format under
``notebooks/src/`` (the format of Jupytext, VS Code and Spyder):

- ``# %%`` starts a code cell;
- ``# %% [markdown]`` starts a markdown cell, whose lines are written as comments
  (``# text``; a lone ``#`` is an empty line).

Run from anywhere:  ``python notebooks/build.py``  (``--check`` only reports notebooks
that differ from their sources, exit code 1). The committed ``.ipynb`` files are the
product; they carry no outputs, and their cell ids are stable, so rebuilding an unchanged
source gives the same file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent
SOURCES = HERE / "src"

KERNELSPEC = {"display_name": "Python 3", "language": "python", "name": "python3"}
LANGUAGE_INFO = {"name": "python", "pygments_lexer": "ipython3"}


def parse(text: str) -> list[tuple[str, str]]:
    """Split percent-format source into ``(kind, source)`` cells."""
    cells: list[tuple[str, list[str]]] = []
    for line in text.splitlines():
        if line.startswith("# %%"):
            kind = "markdown" if "[markdown]" in line else "code"
            cells.append((kind, []))
            continue
        if not cells:
            if line.strip():
                raise ValueError("text before the first '# %%' cell marker")
            continue
        kind, lines = cells[-1]
        if kind == "markdown":
            if line.strip() == "#":
                line = ""
            elif line.startswith("# "):
                line = line[2:]
            elif line.strip():
                raise ValueError(f"markdown line is not a comment: {line!r}")
        lines.append(line)
    out = []
    for kind, lines in cells:
        while lines and not lines[-1].strip():
            lines.pop()
        while lines and not lines[0].strip():
            lines.pop(0)
        if lines:
            out.append((kind, "\n".join(lines)))
    return out


def build(source: Path) -> nbformat.NotebookNode:
    """The notebook of one source file (no outputs, stable cell ids)."""
    nb = nbformat.v4.new_notebook()
    nb.metadata = {"kernelspec": dict(KERNELSPEC), "language_info": dict(LANGUAGE_INFO)}
    for i, (kind, text) in enumerate(parse(source.read_text())):
        cell_id = f"{source.stem.split('_')[0]}-{i:02d}"
        if kind == "markdown":
            cell = nbformat.v4.new_markdown_cell(text, id=cell_id)
        else:
            cell = nbformat.v4.new_code_cell(text, id=cell_id)
        nb.cells.append(cell)
    nbformat.validate(nb)
    return nb


def render(nb: nbformat.NotebookNode) -> str:
    """The file text of a notebook."""
    return nbformat.writes(nb) + "\n"


def targets() -> list[tuple[Path, Path]]:
    """``(source, notebook)`` pairs."""
    return [(src, HERE / f"{src.stem}.ipynb") for src in sorted(SOURCES.glob("*.py"))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report stale notebooks")
    args = parser.parse_args(argv)
    stale = []
    for src, dst in targets():
        text = render(build(src))
        if dst.exists() and dst.read_text() == text:
            continue
        stale.append(dst.name)
        if not args.check:
            dst.write_text(text)
            print(f"wrote {dst.relative_to(HERE.parent)}")
    if args.check and stale:
        print("out of date: " + ", ".join(stale))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
