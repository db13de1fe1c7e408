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
