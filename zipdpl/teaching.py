"""For teachers: the notebooks' exercises listed, solved copies, student copies, and grading.

    python -m zipdpl exercises list                       # every exercise: notebook, function
    python -m zipdpl exercises solve out/teacher          # copies with the worked solutions in
    python -m zipdpl exercises strip out/teacher out/class  # back to the stubs, outputs cleared
    python -m zipdpl exercises grade submissions/         # run each notebook, read its checks

Not in the paper; plumbing for a class (docs/teaching.md). An exercise is a code cell of a
notebook that defines a function whose body is the stub ``raise NotImplementedError  # your code
here``; its worked solution is the function of the same name in ``tests/solutions/*.py``. A later
cell calls a check from ``zipdpl.exercises``, which prints one line per check: ``[PASS] title``,
``[FAIL] title: what was wrong`` or ``[ ] title: not done yet``.

- ``solve`` writes each notebook with every stub replaced by its solution's body (the
  notebook's signature and comments kept, the solution's docstring in), outputs cleared: the
  teacher's copy, or a key to hand out later.
- ``strip`` writes each notebook with every exercise function's body replaced by the stub again
  and every output cleared: the copies a class gets (the committed notebooks are stubbed already,
  with their outputs; a teacher who edits a solved copy strips it before handing it out).
- ``grade`` executes each notebook of a folder (a student's copies, or several students' folders
  below it) top to bottom in the fast mode (``ZIPDPL_FAST=1``: the checks are the same, the
  sizes small), and collects every check line: a table per notebook file of pass, fail and not
  done, written as Markdown and JSON beside the folder's notebooks (``grades.md``,
  ``grades.json``; in each student's folder). A notebook that raises outside a check counts its
  later checks as not run; one whose kernel dies, or whose cell runs past the timeout, stops
  there, named.
"""

import argparse
import ast
import json
import os
import re
import sys
import tempfile
from pathlib import Path

from zipdpl.atomic import atomic_path

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
SOLUTIONS = ROOT / "tests" / "solutions"
STUB = "raise NotImplementedError  # your code here"
CHECK_LINE = re.compile(r"^\[(PASS|FAIL| )\] ([^:\n]+)(?::\s*(.*))?$", re.M)
DEF = re.compile(r"^def (\w+)\(", re.M)


def exercise_cells(nb) -> list[tuple[int, str]]:
    """(cell index, function name) of every exercise stub or solved exercise in ``nb`` (a
    notebook as nbformat reads it, or its JSON dict): the code cells that define a function
    named ``my_*``."""
    out = []
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] != "code":
            continue
        for name in DEF.findall(_source(cell)):
            if name.startswith("my_"):
                out.append((i, name))
    return out


def solutions(folder=SOLUTIONS) -> dict[str, str]:
    """{function name: its source} of every ``my_*`` function in ``folder/*.py``."""
    found = {}
    for path in sorted(Path(folder).glob("*.py")):
        text = path.read_text()
        for node in ast.parse(text).body:
            if isinstance(node, ast.FunctionDef) and node.name.startswith("my_"):
                found[node.name] = ast.get_source_segment(text, node)
    return found


def _source(cell) -> str:
    s = cell["source"]
    return s if isinstance(s, str) else "".join(s)


def _functions(text: str) -> list[ast.FunctionDef]:
    return [n for n in ast.parse(text).body if isinstance(n, ast.FunctionDef)]


def _rewrite_exercises(nb, body_for) -> int:
    """Replace the body of each exercise function of ``nb`` (in place) by ``body_for(name,
    node)``, its new lines; the signature and the comments above the first statement stay. Every
    output cleared. Returns how many exercises were rewritten."""
    n = 0
    for i, name in exercise_cells(nb):
        cell = nb["cells"][i]
        text = _source(cell)
        lines = text.splitlines()
        for node in reversed(_functions(text)):
            if node.name == name:
                lines[node.body[0].lineno - 1 : node.end_lineno] = body_for(name, node)
        cell["source"] = "\n".join(lines)
        n += 1
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            cell["outputs"], cell["execution_count"] = [], None
    return n


def solve_notebook(nb, found: dict) -> int:
    """Replace the stub of each exercise function of ``nb`` by its solution's body (in place),
    keeping the notebook's signature and comments; outputs cleared. Returns how many were
    solved; an exercise without a solution, or whose solution takes other arguments, is named."""

    def body(name, node):
        if name not in found:
            raise ValueError(f"exercise {name}: no solution of that name in tests/solutions")
        (solution,) = _functions(found[name])
        args = [a.arg for a in node.args.args]
        if args != [a.arg for a in solution.args.args]:
            raise ValueError(
                f"exercise {name}: the notebook's arguments {args} differ from the solution's"
            )
        lines = found[name].splitlines()[solution.body[0].lineno - 1 :]  # as indented there
        pad = node.col_offset - solution.col_offset
        return [(" " * pad + x if pad > 0 and x.strip() else x) for x in lines]

    return _rewrite_exercises(nb, body)


def strip_notebook(nb) -> int:
    """Replace the body of each exercise function of ``nb`` by the stub (in place), keeping its
    signature and the comment lines above its first statement; every output cleared. Returns the
    count."""
    return _rewrite_exercises(nb, lambda name, node: [" " * (node.col_offset + 4) + STUB])


def _write(nb, path: Path) -> None:
    import nbformat

    with atomic_path(path) as tmp:
        nbformat.write(nb, str(tmp))


def _notebooks(folder) -> list[Path]:
    paths = sorted(Path(folder).glob("[0-9]*.ipynb"))
    if not paths:
        raise ValueError(f"{folder}: no notebooks (NN_name.ipynb) found")
    return paths


def read_notebook(path):
    """The notebook at ``path`` (nbformat 4); a file that is not one is refused, naming it."""
    import nbformat

    try:
        return nbformat.read(str(path), as_version=4)
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read it ({e})") from None
    except Exception as e:  # nbformat's NotJSONError, a validation error, a missing key
        first = str(e).strip().splitlines()[0][:200] if str(e).strip() else type(e).__name__
        raise ValueError(f"{path}: not a notebook nbformat can read ({first})") from None


def transform(src, dst, how) -> list[tuple[str, int]]:
    """Write each notebook of ``src`` to ``dst`` through ``how(nb) -> count``. ``dst`` may not be
    ``src``: the copies would replace the notebooks they are made from."""
    from zipdpl.atomic import check_folder

    dst = check_folder("out", dst)
    if dst.exists() and Path(src).resolve() == dst.resolve():
        raise ValueError(
            f"out: {dst} is the folder of the notebooks themselves ({src}); the copies would "
            "replace them (their outputs lost): expected another folder"
        )
    paths = _notebooks(src)
    notebooks = [(path, read_notebook(path)) for path in paths]  # every one read before a write
    dst.mkdir(parents=True, exist_ok=True)
    done = []
    for path, nb in notebooks:
        n = how(nb)
        _write(nb, dst / path.name)
        done.append((path.name, n))
    return done


def check_lines(nb) -> list[dict]:
    """Every check line in ``nb``'s outputs: {"cell", "status" ("pass", "fail", "not done"),
    "title", "detail"}."""
    names = {"PASS": "pass", "FAIL": "fail", " ": "not done"}
    rows = []
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] != "code" or "check_" not in _source(cell):
            continue
        text = "".join(o.get("text", "") for o in cell.get("outputs", []) if "text" in o)
        for status, title, detail in CHECK_LINE.findall(text):
            rows.append(dict(cell=i, status=names[status], title=title.strip(), detail=detail))
    return rows


def grade_notebook(path, timeout: int = 1200) -> dict:
    """Run ``path`` top to bottom in the fast mode (its own folder as the working directory) and
    return {"notebook", "checks": check_lines, "error": the first error outside a check or
    None, "pass", "fail", "not done"}."""
    from jupyter_client.manager import AsyncKernelManager
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

    try:
        nb = read_notebook(path)
    except ValueError as e:  # one student's broken file: graded as such, the others go on
        return dict(
            notebook=Path(path).name,
            checks=[],
            error=str(e),
            exercises=0,
            **{"pass": 0, "fail": 0, "not done": 0},
        )
    env = {**os.environ, "ZIPDPL_FAST": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    error = None
    with tempfile.TemporaryDirectory() as sockets:
        # IPC sockets in a private folder: no TCP ports to race for when kernels start side by
        # side (graders in parallel, or beside make test's notebooks)
        # the asynchronous manager: nbclient's loop then waits on the kernel's channels without
        # blocking, and so notices a kernel that died (the blocking one waited for it forever)
        km = AsyncKernelManager(kernel_name="python3", transport="ipc", ip=str(Path(sockets) / "k"))
        client = NotebookClient(
            nb,
            km=km,
            timeout=timeout,
            startup_timeout=120,
            resources={"metadata": {"path": str(Path(path).parent)}},
        )
        try:
            client.execute(env=env)
        except CellExecutionError as e:
            error = str(e).strip().splitlines()[-1][:300]
        except CellTimeoutError:
            error = f"a cell ran for more than {timeout} s: stopped there"
        except DeadKernelError:
            error = "the notebook's kernel died (e.g. os._exit or out of memory): stopped there"
    checks = check_lines(nb)
    expected = {c for c, _ in exercise_cells(nb)}
    res = dict(notebook=Path(path).name, checks=checks, error=error)
    for s in ("pass", "fail", "not done"):
        res[s] = sum(c["status"] == s for c in checks)
    res["exercises"] = len(expected)
    return res


def student_folders(folder) -> list[Path]:
    """The folders ``grade`` grades: ``folder`` itself where it holds notebooks (one student's
    copies), else each folder right below it that does (a class's, one folder per student)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder}: not a folder")
    if any(folder.glob("[0-9]*.ipynb")):
        return [folder]
    below = [d for d in sorted(folder.iterdir()) if d.is_dir() and any(d.glob("[0-9]*.ipynb"))]
    if not below:
        raise ValueError(f"{folder}: no notebooks (NN_name.ipynb) found, nor folders of them")
    return below


def grade(folder) -> list[dict]:
    """``grade_notebook`` for every notebook of ``folder``; writes ``grades.md`` and
    ``grades.json`` there. (A class's folder of students' folders: ``student_folders``.)"""
    folder = Path(folder)
    results = [grade_notebook(p) for p in _notebooks(folder)]
    lines = ["| notebook | pass | fail | not done | error |", "|---|---|---|---|---|"]
    for r in results:
        lines.append(
            f"| {r['notebook']} | {r['pass']} | {r['fail']} | {r['not done']} | "
            f"{r['error'] or ''} |"
        )
        for c in r["checks"]:
            if c["status"] != "pass":
                lines.append(f"| . {c['title']} | | {c['status']} | | {c['detail'][:120]} |")
    with atomic_path(folder / "grades.md") as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n")
    with atomic_path(folder / "grades.json") as tmp:
        Path(tmp).write_text(json.dumps(results, indent=1) + "\n")
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m zipdpl exercises", description=__doc__.split("\n")[0]
    )
    sub = ap.add_subparsers(dest="what", required=True)
    sub.add_parser("list", help="every exercise: notebook and function")
    s = sub.add_parser("solve", help="copies with the worked solutions in")
    s.add_argument("out")
    s.add_argument("--notebooks", default=str(NOTEBOOKS))
    t = sub.add_parser("strip", help="copies with the stubs in, outputs cleared")
    t.add_argument("src")
    t.add_argument("out")
    g = sub.add_parser("grade", help="run a folder's notebooks and read their checks")
    g.add_argument("folder")
    a = ap.parse_args(argv)
    try:
        if a.what == "list":
            for path in _notebooks(NOTEBOOKS):
                nb = read_notebook(path)
                for i, name in exercise_cells(nb):
                    print(f"{path.name}  cell {i}: {name}")
        elif a.what == "solve":
            found = solutions()
            for name, n in transform(a.notebooks, a.out, lambda nb: solve_notebook(nb, found)):
                print(f"{name}: {n} solved")
        elif a.what == "strip":
            for name, n in transform(a.src, a.out, strip_notebook):
                print(f"{name}: {n} stubbed")
        else:
            for folder in student_folders(a.folder):  # one student's, or each of a class's
                for r in grade(folder):
                    print(
                        f"{r['notebook']}: {r['pass']} passed, {r['fail']} failed, "
                        f"{r['not done']} not done"
                        + (f"; error: {r['error']}" if r["error"] else "")
                    )
                print(f"wrote {folder / 'grades.md'}")
    except ValueError as e:
        print(f"python -m zipdpl exercises: {e}", file=sys.stderr)
        return 2
    return 0
