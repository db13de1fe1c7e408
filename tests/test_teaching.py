"""The teacher's commands (zipdpl/teaching.py): every exercise has a solution; solved copies pass
every check when run, stripped copies are the committed stubs and pass none; the grades are
read from the checks' own lines."""

import ast
import builtins
import json
import shutil

import nbformat
import pytest

from zipdpl import teaching
from zipdpl.__main__ import main

QUICK = ("01_softmax_transformation.ipynb", "05_the_model_assembled.ipynb")  # seconds each


def test_every_exercise_has_a_solution_and_every_notebook_an_exercise():
    found = teaching.solutions()
    per_notebook = {}
    for path in teaching._notebooks(teaching.NOTEBOOKS):
        nb = nbformat.read(str(path), as_version=4)
        names = [n for _, n in teaching.exercise_cells(nb)]
        per_notebook[path.name] = names
        for name in names:
            assert name in found, f"{path.name}: {name} has no solution in tests/solutions"
    assert all(per_notebook.values()), per_notebook  # every notebook has an exercise
    assert sum(map(len, per_notebook.values())) >= 22


def test_strip_gives_back_the_committed_stubs(tmp_path):
    teaching.transform(
        teaching.NOTEBOOKS,
        tmp_path / "solved",
        lambda nb: teaching.solve_notebook(nb, teaching.solutions()),
    )
    teaching.transform(tmp_path / "solved", tmp_path / "class", teaching.strip_notebook)
    for path in teaching._notebooks(teaching.NOTEBOOKS):
        committed = nbformat.read(str(path), as_version=4)
        solved = nbformat.read(str(tmp_path / "solved" / path.name), as_version=4)
        stripped = nbformat.read(str(tmp_path / "class" / path.name), as_version=4)
        for i, name in teaching.exercise_cells(committed):
            assert teaching.STUB in committed.cells[i].source
            assert teaching.STUB not in solved.cells[i].source, (path.name, name)
            assert f"def {name}(" in solved.cells[i].source
            assert stripped.cells[i].source == committed.cells[i].source, (path.name, name)
        assert all(not c.get("outputs") for c in stripped.cells if c.cell_type == "code")
        assert len(stripped.cells) == len(committed.cells)


def test_solved_copies_pass_and_stubs_are_not_done(tmp_path, capsys):
    for name in QUICK:
        shutil.copy(teaching.NOTEBOOKS / name, tmp_path / name)
    solved = tmp_path / "solved"
    assert main(["exercises", "solve", str(solved), "--notebooks", str(tmp_path)]) == 0
    assert main(["exercises", "grade", str(solved)]) == 0
    res = {r["notebook"]: r for r in json.loads((solved / "grades.json").read_text())}
    assert set(res) == set(QUICK)
    for r in res.values():
        assert r["pass"] == r["exercises"] >= 2 and r["fail"] == r["not done"] == 0, r
        assert r["error"] is None
    assert main(["exercises", "grade", str(tmp_path)]) == 0  # the committed stubs
    stubs = {r["notebook"]: r for r in json.loads((tmp_path / "grades.json").read_text())}
    for r in stubs.values():
        assert r["not done"] == r["exercises"] and r["pass"] == 0, r
    md = (tmp_path / "grades.md").read_text()
    assert "| 05_the_model_assembled.ipynb | 0 | 0 | 2 |" in md
    out = capsys.readouterr().out
    assert "01_softmax_transformation.ipynb: 2 passed, 0 failed, 0 not done" in out


def test_a_wrong_answer_is_graded_as_failed(tmp_path):
    name = QUICK[1]
    nb = nbformat.read(str(teaching.NOTEBOOKS / name), as_version=4)
    teaching.solve_notebook(nb, teaching.solutions())
    i, _ = teaching.exercise_cells(nb)[0]  # my_lstm_input, with the joints first
    nb.cells[i].source = nb.cells[i].source.replace(
        "parts = [points.reshape(b, t, -1), joints]", "parts = [joints, points.reshape(b, t, -1)]"
    )
    nbformat.write(nb, str(tmp_path / name))
    (r,) = teaching.grade(tmp_path)
    assert r["pass"] == 1 and r["fail"] == 1, r
    (fail,) = [c for c in r["checks"] if c["status"] == "fail"]
    assert "the joints first" in fail["detail"]


def test_bad_folders_are_named(tmp_path, capsys):
    assert main(["exercises", "grade", str(tmp_path)]) == 2
    assert "no notebooks" in capsys.readouterr().err
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("def my_nothing():\n    pass")])
    with pytest.raises(ValueError, match="my_nothing: no solution"):
        teaching.solve_notebook(nb, teaching.solutions())


def test_copies_never_replace_their_notebooks_and_a_broken_file_is_named(tmp_path, capsys):
    """solve and strip refuse to write over the notebooks they copy (their outputs would be
    lost) and a file as their folder; a file that is not a notebook is named, and graded as an
    error beside the others."""
    src = tmp_path / "nbs"
    src.mkdir()
    shutil.copy(teaching.NOTEBOOKS / QUICK[0], src / QUICK[0])
    before = (src / QUICK[0]).read_bytes()
    for argv in (["strip", str(src), str(src)], ["solve", f"{src}/.", "--notebooks", str(src)]):
        assert main(["exercises", *argv]) == 2
        assert "the folder of the notebooks themselves" in capsys.readouterr().err
    afile = tmp_path / "afile"
    afile.write_text("")
    assert main(["exercises", "strip", str(src), str(afile)]) == 2
    assert f"out: {afile} is a file" in capsys.readouterr().err
    assert (src / QUICK[0]).read_bytes() == before
    (src / "02_broken.ipynb").write_text("junk\n")
    assert main(["exercises", "strip", str(src), str(tmp_path / "copies")]) == 2
    err = capsys.readouterr().err
    assert f"{src / '02_broken.ipynb'}: not a notebook nbformat can read" in err
    assert not (tmp_path / "copies").exists()  # every notebook read before the first write
    (rows,) = [teaching.grade_notebook(src / "02_broken.ipynb")]
    assert rows["error"].startswith(f"{src / '02_broken.ipynb'}: not a notebook")
    assert (rows["pass"], rows["fail"], rows["not done"]) == (0, 0, 0)


def _bound(tree) -> set:
    """Names a piece of code binds: imports, functions, classes, assignments, loop targets."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
            if isinstance(node, ast.FunctionDef):
                args = node.args
                names |= {a.arg for a in args.args + args.kwonlyargs + args.posonlyargs}
                names |= {a.arg for a in (args.vararg, args.kwarg) if a is not None}
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.arg):
            names.add(node.arg)
    return names


def test_each_solution_needs_only_what_its_notebook_has_defined():
    """A solved copy runs: every name a solution reads is a builtin, bound in the solution itself
    (its arguments, locals, its own imports), or bound by the notebook's cells up to its own (an
    import the notebook lacks made 09's solved copy fail once)."""
    found = teaching.solutions()
    for path in teaching._notebooks(teaching.NOTEBOOKS):
        nb = nbformat.read(str(path), as_version=4)
        for i, name in teaching.exercise_cells(nb):
            before = set()
            for cell in nb.cells[:i]:
                if cell.cell_type == "code":
                    try:
                        before |= _bound(ast.parse(cell.source))
                    except SyntaxError:  # IPython syntax: no names the solutions need
                        pass
            tree = ast.parse(found[name])
            reads = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
            missing = reads - _bound(tree) - before - set(dir(builtins)) - {name}
            assert not missing, f"{path.name}: {name} reads {sorted(missing)}, never bound there"


def test_a_notebook_whose_kernel_dies_is_graded_and_named(tmp_path):
    """A learner's cell that ends the kernel (``os._exit``; or the memory running out) stops
    that notebook, named, and the grading goes on; before, the grader waited for it forever."""
    cells = ["print('hi')", "import os\nos._exit(1)", "print('never')"]
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    nbformat.write(nb, str(tmp_path / "01_dies.ipynb"))
    (r,) = teaching.grade(tmp_path)
    assert "kernel died" in r["error"]
    assert "kernel died" in (tmp_path / "grades.md").read_text()


def test_a_class_folder_is_graded_one_student_folder_at_a_time(tmp_path, capsys):
    """``grade submissions/``, where each student's copies are in a folder of their own: each
    folder gets its own grades.md and grades.json."""
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("print('hi')")])
    for student in ("alice", "bob"):
        (tmp_path / student).mkdir()
        nbformat.write(nb, str(tmp_path / student / "01_hello.ipynb"))
    (tmp_path / "notes").mkdir()  # a folder without notebooks is not a student's
    assert teaching.student_folders(tmp_path) == [tmp_path / "alice", tmp_path / "bob"]
    assert main(["exercises", "grade", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for student in ("alice", "bob"):
        assert json.loads((tmp_path / student / "grades.json").read_text())[0]["error"] is None
        assert f"wrote {tmp_path / student / 'grades.md'}" in out
    assert not (tmp_path / "grades.md").exists()
