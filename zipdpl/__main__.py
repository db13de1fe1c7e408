"""The command line: ``python -m zipdpl COMMAND ...`` (or ``zipdpl COMMAND ...``).

Commands:
  bench model    speed of the model blocks (docs/model.md)
  bench sim      speed of the simulator (docs/simulation.md)
  bench cluster  the job back ends: Ray's start and per-task overhead beside the local pool
  collect        record scripted demonstrations (docs/simulation.md)
  train          train a model on demonstrations (zipdpl/train.py, zipdpl/train_cli.py)
  evaluate       closed-loop trials: the paper's Tables I and II (zipdpl/evaluate.py)
  fit            a model's teacher-forced command error on the expert's trials (zipdpl/fit.py)
  reproduce      the ablation A-E: Tables I and II in docs/results.md (zipdpl/reproduce.py)
  sweep          many variants over training seeds, each beside model D, in one table
  demo           the main job: the shipped model unzips the bag in each state (zipdpl/demo.py)
  exercises      for teachers: list, solve, strip and grade the notebooks' exercises

research (measured, not adopted: docs/research-log.md; code in zipdpl/research/):
  blend          rollouts of a trained policy that the expert corrects, a DAgger round
  dart           noisy demonstrations that the expert corrects (DART)
  noise          how precise the commands must be: the expert with noisy arm targets
  smoothing      closed-loop trials with the arm's steps low-passed (evaluate's flags and tables)
  burn-in        train with each window's LSTM state from the ticks before it
  feedback       train on a share of the model's own joint predictions
  cosine-lr      train with a cosine learning rate
  warmup-lr      train with a learning-rate warm-up over the first epochs
  step-lr        train with the learning rate divided at one epoch (a step decay)
  state-weight   train with one bag state's windows drawn W times an epoch
  part-lr        train with some of the model's parts at a multiple of the learning rate
  probe          what a model's points, maps and state carry about the path's bend (linear probes)
  alone          a run trained on with only some of its parts: which part keeps a term falling
"""

import sys

CORE = (
    "bench",
    "collect",
    "train",
    "evaluate",
    "fit",
    "reproduce",
    "sweep",
    "demo",
    "exercises",
)
RESEARCH = (
    "blend",
    "dart",
    "noise",
    "smoothing",
    "burn-in",
    "feedback",
    "cosine-lr",
    "warmup-lr",
    "step-lr",
    "state-weight",
    "part-lr",
    "probe",
    "alone",
)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    command, rest = argv[0], argv[1:]
    if command == "bench" and rest[:1] == ["cluster"]:  # Ray beside the pool (zipdpl/jobs.py)
        from zipdpl.bench_cluster import main as run

        rest = rest[1:]
    elif command == "bench":
        from zipdpl.bench import main as run
    elif command == "collect":
        from zipdpl.sim.collect import main as run
    elif command == "train":
        from zipdpl.train_cli import main as run
    elif command == "evaluate":
        from zipdpl.evaluate import main as run
    elif command == "fit":
        from zipdpl.fit import main as run
    elif command == "reproduce":
        from zipdpl.reproduce import main as run
    elif command == "sweep":
        from zipdpl.sweep import main as run
    elif command == "demo":
        from zipdpl.demo import main as run
    elif command == "exercises":
        from zipdpl.teaching import main as run
    # --- research: measured and not adopted (zipdpl/research/) ---
    elif command == "blend":
        from zipdpl.research.blend import main as run
    elif command == "dart":
        from zipdpl.research.dart import main as run
    elif command == "noise":
        from zipdpl.research.noise import main as run
    elif command == "smoothing":
        from zipdpl.research.smoothing import main as run
    elif command == "burn-in":
        from zipdpl.research.burn_in import main as run
    elif command == "feedback":
        from zipdpl.research.feedback import main as run
    elif command == "cosine-lr":
        from zipdpl.research.cosine_lr import main as run
    elif command == "warmup-lr":
        from zipdpl.research.warmup_lr import main as run
    elif command == "step-lr":
        from zipdpl.research.step_lr import main as run
    elif command == "state-weight":
        from zipdpl.research.state_weight import main as run
    elif command == "part-lr":
        from zipdpl.research.part_lr import main as run
    elif command == "probe":
        from zipdpl.research.probe import main as run
    elif command == "alone":
        from zipdpl.research.alone import main as run
    else:
        print(
            f"zipdpl: unknown command {command!r}; expected one of: {', '.join(CORE)}; "
            f"research: {', '.join(RESEARCH)}",
            file=sys.stderr,
        )
        return 2
    return run(rest)


if __name__ == "__main__":
    sys.exit(main())
