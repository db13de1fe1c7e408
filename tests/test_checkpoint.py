"""The checkpoint module stands on its own: the policy and evaluation never import the trainer,
a loaded checkpoint can be handed on instead of a path, and a checkpoint names its model."""

import subprocess
import sys

from tiny import TINY, tiny_checkpoint

from zipdpl.checkpoint import SHIPPED, as_checkpoint, checkpoint_name, load_checkpoint
from zipdpl.policy import Policy


def test_policy_and_evaluation_do_not_import_the_trainer():
    code = (
        "import sys, zipdpl.policy, zipdpl.evaluate, zipdpl.demo, zipdpl.sim.rollout; "
        "print('zipdpl.train' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_a_loaded_checkpoint_is_the_same_as_its_path(demos, tmp_path):
    path = tiny_checkpoint(demos, tmp_path / "run", epochs=1)
    ckpt = load_checkpoint(path)
    assert as_checkpoint(ckpt)[0] is ckpt and as_checkpoint(path)[1] == str(path)
    a, b = Policy.from_checkpoint(path), Policy.from_checkpoint(ckpt)
    for k, v in a.model.state_dict().items():
        assert (b.model.state_dict()[k] == v).all()
    assert (a.command_offset == b.command_offset).all()


def test_checkpoint_names_its_model(demos, tmp_path):
    assert checkpoint_name(load_checkpoint(SHIPPED)) == "D"
    ckpt = load_checkpoint(tiny_checkpoint(demos, tmp_path / "b", epochs=1, variant="B"))
    # the tiny sizes differ from B's, and are named in the order of their fields' names
    want = "B" + "".join(f"+{k}={v}" for k, v in sorted(TINY.items()))
    assert checkpoint_name(ckpt) == want
    # names count from the recipe's form (the step output): the paper's own form says so
    paper = load_checkpoint(
        tiny_checkpoint(demos, tmp_path / "d", epochs=1, variant="D", joint_output="angle")
    )
    tiny = {**TINY, "joint_output": "angle"}
    assert checkpoint_name(paper) == "D" + "".join(f"+{k}={v}" for k, v in sorted(tiny.items()))
