"""The research wing: experiments that were measured and not adopted, kept runnable and tested.

All but one tried a remedy for what docs/results.md found (the shipped model drops or jams the
puller in closed loop) and did not help enough to become part of the method; the noise study
measured the task itself (how precise a controller must be), and changed nothing. Their figures, how
they were run and on which seeds, are in docs/research-log.md; the code stays so that every one of
those figures can be made again. A learner can skip this folder: the paper's method is complete
without it, and nothing in the core (the model, its training, the policy, the evaluation, the
simulator) imports from here, except two options that are off by default and reach in only when set,
so that the logged runs can be made again: ``evaluate --smoothing`` and ``train --feedback``.

- ``blend``: the scripted expert corrects a trained policy on its own states, a DAgger round
  (``python -m zipdpl blend``);
- ``dart``: noisy demonstrations that the expert corrects, DART (``python -m zipdpl dart``);
- ``noise``: how precise the commands must be, the expert with noisy arm targets
  (``python -m zipdpl noise``), and ``NoisyCommands``, which ``dart`` uses too;
- ``smoothing``: ``SmoothedPolicy``, a low-pass of the arm's steps around a ``Policy``
  (``python -m zipdpl evaluate --smoothing BETA``);
- ``feedback``: training on the model's own joint predictions, and the free-running joint error
  (``python -m zipdpl train --feedback F``).
"""
