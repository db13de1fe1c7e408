"""The checkpoint module stands on its own: the policy and evaluation never import the trainer,
no core module imports the research wing, a loaded checkpoint can be handed on instead of a path,
and a checkpoint names its model (one saved before ``joint_output`` existed: the paper's angle)."""

import ast
import subprocess
import sys
from pathlib import Path

from tiny import TINY, tiny_checkpoint

import zipdpl
from zipdpl.checkpoint import (
    ABSENT_CONFIG,
    SHIPPED,
    as_checkpoint,
    checkpoint_name,
    load_checkpoint,
    model_from_checkpoint,
)
from zipdpl.model import PAPER_HEADS, PAPER_TACTILE
from zipdpl.policy import Policy


def test_policy_and_evaluation_do_not_import_the_trainer():
    code = (
        "import sys, zipdpl.policy, zipdpl.evaluate, zipdpl.demo, zipdpl.sim.rollout; "
        "print('zipdpl.train' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _imports_research(tree: ast.AST, package: str = "zipdpl") -> list[str]:
    """Every ``import zipdpl.research...`` / ``from zipdpl.research... import`` (also ``from zipdpl
    import research``, and relative forms resolved from ``package``, the module's package)
    anywhere in ``tree``, functions included, as "line N: ...", in line order."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            parts = package.split(".")
            base = parts[: len(parts) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            names = [module] + [f"{module}.{a.name}" for a in node.names]
        else:
            continue
        if any(n == "zipdpl.research" or n.startswith("zipdpl.research.") for n in names):
            found.append((node.lineno, f"line {node.lineno}: {ast.unparse(node)}"))
    return [text for _, text in sorted(found)]


def test_no_core_module_imports_the_research_wing():
    """zipdpl/research/ builds on the core (train's hooks, the policy's wrappers), never the
    other way: no module outside it imports it, not even inside a function. Exempt: the command
    dispatcher (zipdpl/__main__.py, which imports each command's module when it runs) and the
    exercises."""
    root = Path(zipdpl.__file__).parent
    offenders, seen = {}, 0
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel.startswith(("research/", "exercises/")) or rel == "__main__.py":
            continue
        seen += 1
        package = ".".join(["zipdpl", *path.relative_to(root).parent.parts])
        found = _imports_research(ast.parse(path.read_text(), filename=str(path)), package)
        if found:
            offenders[f"zipdpl/{rel}"] = found
    assert seen > 20  # the core was walked (train.py, model.py, sim/*.py, ...)
    assert not offenders, f"core modules that import zipdpl.research: {offenders}"


def test_the_research_import_finder_finds_every_form():
    code = """
import zipdpl.research.blend
import os, zipdpl.research
from zipdpl.research.burn_in import burn_in_hooks
from zipdpl import research
def f():
    from zipdpl.research import smoothing
from .research import dart
from ..research import noise
import zipdpl.researcher  # not the wing
from zipdpl import train
from . import policy
from .sim import env
"""
    found = _imports_research(ast.parse(code))  # as in a module of zipdpl/
    assert [f.split(":")[0] for f in found] == [f"line {n}" for n in (2, 3, 4, 5, 7, 8)]
    found = _imports_research(ast.parse(code), "zipdpl.sim")  # as in a module of zipdpl/sim/
    assert [f.split(":")[0] for f in found] == [f"line {n}" for n in (2, 3, 4, 5, 7, 9)]


def test_a_loaded_checkpoint_is_the_same_as_its_path(demos, tmp_path):
    path = tiny_checkpoint(demos, tmp_path / "run", epochs=1)
    ckpt = load_checkpoint(path)
    assert as_checkpoint(ckpt)[0] is ckpt and as_checkpoint(path)[1] == str(path)
    a, b = Policy.from_checkpoint(path), Policy.from_checkpoint(ckpt)
    for k, v in a.model.state_dict().items():
        assert (b.model.state_dict()[k] == v).all()
    assert (a.command_offset == b.command_offset).all()


def _paper_tactile() -> dict:
    """tiny_config's keywords for a tiny D with the paper's tactile decoder."""
    return {"overrides": {**TINY, **PAPER_TACTILE}}


def test_checkpoint_names_its_model(demos, tmp_path):
    assert checkpoint_name(load_checkpoint(SHIPPED)) == "D"
    ckpt = load_checkpoint(tiny_checkpoint(demos, tmp_path / "b", epochs=1, variant="B"))
    # the tiny sizes differ from B's, and are named in the order of their fields' names
    want = "B" + "".join(f"+{k}={v}" for k, v in sorted(TINY.items()))
    assert checkpoint_name(ckpt) == want
    # the variants have the recipe's joint output (the step): the paper's own form says so
    paper = load_checkpoint(
        tiny_checkpoint(demos, tmp_path / "d", epochs=1, variant="D", joint_output="angle")
    )
    assert paper["config"]["joint_output"] == "angle"
    tiny = {**TINY, "joint_output": "angle"}
    want = "D" + "".join(f"+{k}={v}" for k, v in sorted(tiny.items()))
    assert checkpoint_name(paper) == want
    # a checkpoint saved before joint_output existed held the paper's angle output
    assert ABSENT_CONFIG == {
        "joint_output": "angle",
        "tactile_output": "reading",
        "tactile_step_range": 1.0,
        "decoder_features": False,
        "decoder_features_detached": False,
        "tactile_reading_head": False,
        "tactile_step_detached": False,
        "points_output": "points",
        "points_step_range": 1.0,
        "encoder_padding": "zeros",
        "map_grid": 0,
        "feature_encoder": "shared",
        "decoder_features_pool": 0,
        "points_step_head": False,
        "image_step_head": False,
    }
    recipe = load_checkpoint(tiny_checkpoint(demos, tmp_path / "r", epochs=1))
    assert recipe["config"]["joint_output"] == "step" and checkpoint_name(recipe) == "D" + "".join(
        f"+{k}={v}" for k, v in sorted(TINY.items())
    )
    del recipe["config"]["joint_output"]
    assert checkpoint_name(recipe) == want
    assert model_from_checkpoint(recipe)[0].cfg.joint_output == "angle"
    # likewise one saved before tactile_output (and the fields after it) existed: its tactile
    # decoder predicted the reading itself, and its image decoder read the weighted maps alone
    # (the previous shipped D, 2026-12-15, was such a checkpoint), and its LSTM took no grid
    paper_tactile = _paper_tactile()
    paper_tactile["overrides"].update(map_grid=0, **PAPER_HEADS)  # nor the second heads
    old = load_checkpoint(tiny_checkpoint(demos, tmp_path / "old", epochs=1, **paper_tactile))
    for k in set(ABSENT_CONFIG) - {"joint_output"}:
        del old["config"][k]
    cfg = model_from_checkpoint(old)[0].cfg
    assert (cfg.tactile_output, cfg.tactile_reading_head, cfg.tactile_step_detached) == (
        "reading",
        False,
        False,
    )
    assert not cfg.decoder_features and cfg.points_output == "points"
    assert cfg.encoder_padding == "zeros" and cfg.map_grid == 0
    assert cfg.feature_encoder == "shared"
    assert not cfg.points_step_head and not cfg.image_step_head
    assert checkpoint_name(old) == "D" + "".join(
        f"+{k}={v}" for k, v in sorted({**TINY, **PAPER_TACTILE, "map_grid": 0}.items())
    )
