"""Command smoothing: a low-pass of the step a trained policy asks of each arm joint.

Not in the paper, measured and not adopted (docs/research-log.md, "Smoothing the commands"): the
windowed recipe's failures were blamed on tick-to-tick jitter, and smoothing the shipped D's
commands did not help (at beta 0.8 it dropped the puller more often in state ii). The paper sends
the predictions as they are; so does ``Policy``. ``SmoothedPolicy`` wraps one and, after its
warm-up, sends the measured angle plus a low-passed step instead of the prediction:

    d_t = prediction_t - joints_t                   (7,) the step asked of each arm joint, rad
    s_t = beta * s_{t-1} + (1 - beta) * d_t         s = 0 at the end of the warm-up
    target_t = joints_t + s_t

The gripper's target is sent as predicted, and the warm-up's ticks (the robot holding its pose,
zipdpl/policy.py) as they are. A steady step (a steady motion) passes unchanged, so the arm is
not slowed down; tick-to-tick jitter is damped. (Low-passing the targets themselves would slow
it: the model predicts one tick's motion from the measured pose, and a low-pass of such targets
moves at 1 - beta of that speed.)

    python -m zipdpl smoothing --checkpoint data/sample/checkpoints/D.pt --beta 0.8 \\
        --trials 30 --seed 2000 --workers 2 --json out/smoothing_0.8.json

    from zipdpl.policy import Policy
    from zipdpl.research.smoothing import SmoothedPolicy
    policy = SmoothedPolicy(Policy.from_checkpoint("data/sample/checkpoints/D.pt"), beta=0.8)

The command is ``python -m zipdpl evaluate`` (its flags, its tables, its results) with each
worker's policy wrapped: ``evaluate(..., policy_wrapper=functools.partial(SmoothedPolicy,
beta=0.8))``, recorded in the results as ``"policy_wrapper": "SmoothedPolicy(beta=0.8)"``.
"""

import argparse
import functools
import sys

import numpy as np

from zipdpl.checks import check_number


def check_beta(beta, name: str = "beta"):
    """The smoothing factor must be a number in [0, 1) (0: no smoothing); ``name``: the argument
    named in the refusal."""
    check_number(name, beta, 0, 1, what="the smoothing factor")


class SmoothedPolicy:
    """``policy`` (a ``Policy``) with its arm steps low-passed by ``beta`` (module docstring):
    ``reset()``, then ``act(obs)``. Every other attribute (``history``, ``name``, ``model``,
    ``tick``, ...) is the wrapped policy's; its history's ``action`` is what was sent."""

    def __init__(self, policy, beta: float):
        check_beta(beta)
        self.policy = policy
        self.beta = float(beta)
        self.reset()

    def __getattr__(self, name):  # only called for names not found on the wrapper itself
        if name == "policy":  # not set yet (e.g. while unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.policy, name)

    def reset(self):
        """Start a new trial: the wrapped policy's reset, and s = 0."""
        self.policy.reset()
        self.step_avg = np.zeros(7, np.float32)  # (7,) the smoothed arm step s_t

    def act(self, obs: dict) -> np.ndarray:
        """One control tick: the wrapped policy's targets, with the arm's step low-passed."""
        warming_up = self.policy.tick < self.policy.warmup_ticks  # before the policy counts it
        action = np.array(self.policy.act(obs), dtype=np.float32)  # (8,) rad, m
        if warming_up or self.beta == 0.0:
            return action
        q = np.asarray(obs["joints"], np.float32)[:7]  # (7,) measured arm joints
        beta = np.float32(self.beta)
        self.step_avg = beta * self.step_avg + (1 - beta) * (action[:7] - q)  # s_t
        action[:7] = q + self.step_avg  # target_t = joints_t + s_t
        history = getattr(self.policy, "history", None)
        if getattr(self.policy, "keep_history", False) and history:
            history[-1]["action"] = action.copy()  # the history records what was sent
        return action


def main(argv: list[str] | None = None) -> int:
    from zipdpl.evaluate import add_trial_arguments, run_trials

    p = argparse.ArgumentParser(
        prog="python -m zipdpl smoothing",
        description="Closed-loop trials of a checkpoint with its arm steps low-passed "
        "(zipdpl/research/smoothing.py; the flags and tables of python -m zipdpl evaluate)",
    )
    p.add_argument("--checkpoint", required=True, help="a checkpoint.pt (run or released)")
    p.add_argument("--beta", type=float, required=True, help="the smoothing factor, 0 to <1")
    add_trial_arguments(p)
    a = p.parse_args(argv)
    try:
        check_beta(a.beta, "--beta")
    except ValueError as e:
        print(f"zipdpl smoothing: {e}", file=sys.stderr)  # check_beta names --beta
        return 2
    wrapper = functools.partial(SmoothedPolicy, beta=a.beta)
    return run_trials(a, a.checkpoint, "smoothing", policy_wrapper=wrapper)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
