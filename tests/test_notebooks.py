"""The committed notebooks read well unrun: outputs are there, none holds an error or a failed
exercise check, none names a path of the machine that ran it, each file stays under 1 MB
(docs/writing-notebooks.md), and the cells marked for nbval's comparison exist."""

import json
import re
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("[0-9]*.ipynb"))
MACHINE_PATH = re.compile(r"(/work/|/tmp/|/root/|/home/|[A-Z]:\\\\Users)")
CHECKED = "nbval-check-output"


def _outputs_text(cell) -> str:
    parts = []
    for out in cell.get("outputs", []):
        if out.get("output_type") == "error":
            parts.append(f"ERROR {out.get('ename')}: {out.get('evalue')}")
        for key in ("text",):
            if key in out:
                parts.append("".join(out[key]))
        data = out.get("data", {})
        for key in ("text/plain", "text/html", "text/markdown"):
            if key in data:
                parts.append("".join(data[key]))
    return "\n".join(parts)


def test_there_are_nine_notebooks():
    assert [p.name[:2] for p in NOTEBOOKS] == [f"{i:02d}" for i in range(1, 10)]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_outputs_read_well(path):
    assert path.stat().st_size < 1_000_000, f"{path.name}: {path.stat().st_size} bytes (> 1 MB)"
    cells = json.loads(path.read_text())["cells"]
    code = [c for c in cells if c["cell_type"] == "code" and "".join(c["source"]).strip()]
    assert sum(bool(c.get("outputs")) for c in code) >= len(code) // 2, "outputs not committed"
    for i, c in enumerate(cells):
        text = _outputs_text(c)
        assert "ERROR " not in text and "Traceback" not in text, f"{path.name} cell {i}: error"
        assert "[FAIL]" not in text, f"{path.name} cell {i}: a check failed"
        found = MACHINE_PATH.search(text)
        assert not found, f"{path.name} cell {i}: machine path {found.group(0)!r} in an output"


def test_some_cells_are_compared_by_nbval():
    """Deterministic cells whose output does not depend on the fast mode are tagged
    ``nbval-check-output``: make test reruns them and compares their output with the committed
    one."""
    tagged = {
        p.name: sum(
            CHECKED in c.get("metadata", {}).get("tags", [])
            for c in json.loads(p.read_text())["cells"]
        )
        for p in NOTEBOOKS
    }
    for name in ("01_softmax_transformation.ipynb", "03_tactile_cnn.ipynb", "09_ablation.ipynb"):
        assert tagged[name] >= 1, f"{name}: no cell tagged {CHECKED}"


def _equation_rows() -> list[list[str]]:
    """The README's table "The paper's equations in the code": [paper, file, notebooks] rows."""
    readme = (NOTEBOOKS[0].parents[1] / "README.md").read_text()
    table = readme.split("## The paper's equations in the code")[1].split("\n## ")[0]
    lines = [line for line in table.splitlines() if line.startswith("| ")][1:]  # not the header
    return [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines]


@pytest.mark.parametrize("row", _equation_rows(), ids=lambda r: r[0][:40])
def test_the_readmes_equation_table_points_at_the_notebooks_that_use_the_code(row):
    """Each file of a row exists and defines the row's names (``Class.method``: the class and the
    method); each notebook the row names imports from each file, and uses one of the names or
    names the row's equation (a renumbered notebook would not)."""
    root = NOTEBOOKS[0].parents[1]
    paper, code, notebooks = row
    files = re.findall(r"`(zipdpl/[\w/]+\.py)`", code)
    names = [n for n in re.findall(r"`([A-Za-z_][\w.]*)`", code) if "/" not in n]
    assert files, f"{paper}: no file named"
    texts = "\n".join((root / f).read_text() for f in files)
    for name in names:
        for part in name.split("."):
            assert re.search(rf"^\s*(class|def) {part}\b|^{part}\b", texts, re.M), (
                f"{paper}: {part} (of {name}) is not defined in {files}"
            )
    equations = re.findall(r"Eq\. \((\w+)\)", paper)
    for number in notebooks.split(", "):
        (path,) = [p for p in NOTEBOOKS if p.name.startswith(f"{number}_")]
        cells = json.loads(path.read_text())["cells"]
        source = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
        prose = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
        for f in files:
            module = f.removesuffix(".py").replace("/", ".")
            assert re.search(rf"\b{re.escape(module)}\b", source), f"{path.name}: no {module}"
        used = [n for n in names if re.search(rf"\b{n.split('.')[-1]}\b", source)]
        told = [e for e in equations if re.search(rf"\b{e}\b", prose)]
        assert used or told or not (names or equations), (
            f"{path.name} uses none of {names} and names none of the equations {equations}"
        )
