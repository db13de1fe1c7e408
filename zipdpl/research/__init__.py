"""The research wing: experiments that were measured and not adopted, kept runnable and tested.

All but three tried a remedy for what docs/results.md found (the shipped model drops or jams the
puller in closed loop, or is slow in state (iii)) and did not help enough to become part of the
method; the noise study measured the task itself (how precise a controller must be), the probe
what a trained model keeps of the path's bend, and ``alone`` which part of a trained model keeps
a loss term falling; none changed anything. Their figures, how they were run and on which seeds,
are in docs/research-log.md; the code stays so that every one of those figures can be made again.
A learner can skip this folder: the paper's method is complete without it, and nothing in the
core (the model, its training, the policy, the evaluation, the simulator) imports from here
(tests/test_checkpoint.py checks it). A study plugs into the core's
hooks instead (``train(..., hooks=...)``, ``evaluate(..., policy_wrapper=...)``) and has its own
command, so that every logged run can be made again.

- ``blend``: the scripted expert corrects a trained policy on its own states, a DAgger round
  (``python -m zipdpl blend``);
- ``dart``: noisy demonstrations that the expert corrects, DART (``python -m zipdpl dart``);
- ``noise``: how precise the commands must be, the expert with noisy arm targets
  (``python -m zipdpl noise``), and ``NoisyCommands``, which ``dart`` uses too;
- ``smoothing``: ``SmoothedPolicy``, a low-pass of the arm's steps around a ``Policy``
  (``python -m zipdpl smoothing --checkpoint CKPT --beta BETA``: evaluate's trials, each worker's
  policy wrapped);
- ``feedback``: training on the model's own joint predictions, and the free-running joint error
  (``python -m zipdpl feedback --feedback F`` and any flag of ``train``);
- ``burn_in``: each training window starts from the LSTM state of a trial at that tick
  (``python -m zipdpl burn-in``, with ``train``'s flags);
- ``cosine_lr``: Adam's learning rate falling on a cosine over the run
  (``python -m zipdpl cosine-lr``, with ``train``'s flags);
- ``warmup_lr``: Adam's learning rate rising linearly over the first epochs
  (``python -m zipdpl warmup-lr --warmup-epochs W``, with ``train``'s flags);
- ``step_lr``: Adam's learning rate divided once, at one epoch, a step decay
  (``python -m zipdpl step-lr --decay-epoch D --factor F``, with ``train``'s flags);
- ``state_weight``: one bag state's windows drawn W times an epoch, a heavier weight on its demos
  (``python -m zipdpl state-weight --weight iii=2``, with ``train``'s flags);
- ``part_lr``: some of the model's parts at a multiple of Adam's rate (``python -m zipdpl part-lr
  --modules tactile_head,... --scale 3``, with ``train``'s flags);
- ``probe``: a measurement, like ``noise``: linear probes of what a trained model's attention
  points, its maps on a grid and its LSTM state carry about the bend of the path ahead
  (``python -m zipdpl probe --checkpoint CKPT``);
- ``alone``: a measurement too: a run trained on with only some of its parts (the others frozen)
  beside the whole of it, which part's learning keeps a loss term falling
  (``python -m zipdpl alone --checkpoint CKPT --modules image_decoder``).
"""
