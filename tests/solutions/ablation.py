"""Solutions to notebook 09's exercises (kept out of the notebook)."""

from zipdpl.model import ModelConfig


def my_standard_error(successes, trials):
    import math  # the notebook does not import it: a solution brings what it needs

    rate = successes / trials
    return rate, math.sqrt(rate * (1 - rate) / trials)


def my_variant():
    return ModelConfig(num_points=4)  # model D with the paper's four attention points
