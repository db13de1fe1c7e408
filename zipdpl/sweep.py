"""A sweep: many variants of the model over training seeds, each beside model D, in one table.

    python -m zipdpl sweep --variant D+num_points=16 --variant B+hidden=50 --seeds 0 1
    python -m zipdpl sweep --variants class.txt --cluster auto   # one variant a line, # comments

A variant is written as the tables name it (``zipdpl.model.model_name``): one of the paper's
models A-E, then ``+FIELD=VALUE`` for each ``ModelConfig`` field it changes, e.g.
``D+num_points=16`` or ``C+hidden=50+tactile_features=16``. Each (variant, training seed), and model
D for the same seeds, is one ``zipdpl.experiment.train_and_evaluate`` run, as ``experiment`` makes
them (docs/variants.md): in ``<runs>/<run_name>`` (default out/experiments/), so that model D's
runs and any finished run are reused by the next sweep of the same setting and demos. The runs
are jobs (zipdpl/jobs.py): one at a time here (the default), ``--jobs N`` at a time in local
processes, or as Ray tasks with ``--cluster`` (docs/cluster.md). Each run's row is written to
``<rows>/<run_name>.json`` as it finishes; run again, the sweep submits only the runs whose row is
missing. A run that fails is named with its error and the others go on.

The table (``--table``, default out/sweep/<setting>.md, and printed) has one line per model: the
bags opened per training seed, the mean success rate and, for each variant, the difference from
model D with its 95 % interval and the verdict of ``zipdpl.compare`` (which counts the spread
between training seeds as well as the trials). Two seeds are the fewest that give a verdict.
"""

import argparse
import ast
import json
import os
import sys
import time
from dataclasses import fields, replace
from pathlib import Path

import zipdpl
from zipdpl.atomic import check_folder, check_writable, write_text
from zipdpl.checks import check_int
from zipdpl.cli import as_flag, parser_flags
from zipdpl.data import DemoDataset, find_demos
from zipdpl.experiment import (
    BASELINE,
    RUNS,
    SETTINGS,
    RunJob,
    default_demos,
    run_job,
    run_name,
)
from zipdpl.jobs import JobsFailed, add_run_arguments, backend, failures_message
from zipdpl.model import ModelConfig, get_variant, model_name
from zipdpl.sim.env import SCENE_VERSION

ROWS = "out/sweep/rows"  # where the sweep keeps its rows unless told otherwise


def parse_variant(text: str, overrides: dict | None = None) -> ModelConfig:
    """A variant's name ("D+num_points=16") -> its ``ModelConfig``; ``overrides``: fields set first
    in every model (e.g. a test's small sizes). Refused, naming what is wrong, where the name is
    not a model letter and ``+FIELD=VALUE`` parts of ``ModelConfig`` fields."""
    letter, *parts = text.strip().split("+")
    known = {f.name for f in fields(ModelConfig)}
    changes = {}
    for part in parts:
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in known:
            raise ValueError(
                f"variant {text!r}: {part!r} is not FIELD=VALUE of a ModelConfig field; expected "
                f"e.g. D+num_points=16, fields: {', '.join(sorted(known))}"
            )
        changes[key] = _value(value.strip())
    try:
        return get_variant(letter.strip(), **{**(overrides or {}), **changes})
    except (TypeError, ValueError) as e:
        raise ValueError(f"variant {text!r}: {e}") from None


def _value(text: str):
    """A field's value as typed: a number, True/False, a tuple "(4, 8)" or "4,8", or a word."""
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def read_variants(path) -> list[str]:
    """The variant names in a file: one a line; blank lines and ``#`` comments are skipped."""
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as e:
        raise ValueError(f"--variants {path}: cannot read it ({e})") from None
    names = [ln.split("#", 1)[0].strip() for ln in lines]
    return [n for n in names if n]


def sweep(
    variants,
    seeds=(0, 1),
    setting: str | None = None,
    data: str | None = None,
    runs=RUNS,
    rows_dir=ROWS,
    table="auto",
    cluster: str | None = None,
    jobs: int = 1,
    threads="auto",
    workers: int = 1,
    overrides: dict | None = None,
    job=run_job,
    **train_kw,
) -> dict:
    """Train and evaluate every variant of ``variants`` (names, or ``ModelConfig``s) and model D
    for every training seed, on the back end of ``cluster`` / ``jobs`` (``zipdpl.reproduce``'s
    meaning; ``threads`` too), and write the table. Returns {"setting", "seeds", "baseline" (D's
    name), "rows" {name: [rows by seed]}, "comparisons" {name: ``Comparison``}, "table" (the
    Markdown)}. ``train_kw`` go to ``train_and_evaluate`` (e.g. ``trials``, ``epochs``).
    Raises ``JobsFailed`` after writing the table of the rest where a run failed."""
    from zipdpl.compare import compare
    from zipdpl.model import DeepPredictiveModel

    seeds = list(seeds)
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds: expected distinct training seeds, got {seeds!r}")
    for s in seeds:
        check_int("seeds", s, 0, what="(training seeds)")
    check_int("jobs", jobs)
    check_int("workers", workers)
    if threads != "auto":
        check_int("threads", threads, 1, none=True)
    check_folder("runs", runs)
    if rows_dir is not None:
        check_folder("rows", rows_dir)
    setting = setting or zipdpl.pick("class", "fast")
    if setting not in SETTINGS:
        raise ValueError(f"setting: expected one of {sorted(SETTINGS)}, got {setting!r}")
    cfgs = [
        parse_variant(v, overrides) if isinstance(v, str) else replace(v, **(overrides or {}))
        for v in variants
    ]
    if not cfgs:
        raise ValueError("variants: expected at least one variant, e.g. D+num_points=16")
    base = get_variant(BASELINE, **(overrides or {}))
    models = {model_name(c): c for c in [base, *cfgs]}  # D first; a variant named twice once
    for name, cfg in models.items():  # a model that cannot be built: refused before any run
        try:
            DeepPredictiveModel(cfg)
        except (TypeError, ValueError) as e:
            raise ValueError(f"variant {name!r}: {e}") from None
    if table == "auto":
        table = Path("out/sweep") / f"{setting}.md"
    if table is not None:
        check_writable("--table", table)
    pool = backend(cluster, jobs)  # a bad --cluster is refused here, before any work
    data = default_demos(data)
    DemoDataset(find_demos(data))  # demos no run could train on: refused before the runs
    changes = {k: v for k, v in train_kw.items() if k != "trials"}  # as run folders name them
    want = dict(setting=setting, epochs=train_kw.get("epochs") or SETTINGS[setting].epochs)
    want["trials_per_state"] = train_kw.get("trials") or SETTINGS[setting].trials
    t0 = time.time()
    rows, todo = {}, []  # (name, seed): its row; the runs still to make
    for seed in seeds:
        for name in models:
            path = Path(rows_dir) / f"{run_name(name, setting, seed, data, changes)}.json"
            row = _kept(path, want)
            if row is not None:
                rows[name, seed] = row
            else:
                todo.append((name, seed, path))
    alone = cluster is None and jobs == 1
    specs = [
        RunJob(
            models[name],
            seed,
            cwd=os.getcwd(),
            threads=(None if alone else 1) if threads == "auto" else threads,
            kw=dict(
                setting=setting,
                data=str(data),
                runs=str(runs),
                workers=workers if alone else 1,
                progress_bar=False,
                **train_kw,
            ),
        )
        for name, seed, _ in todo
    ]
    failed = []
    with pool:
        if todo:
            print(f"sweep: {len(todo)} run(s) to make, {len(rows)} kept, on {pool.describe()}")
        for d in pool.run(job, specs, labels=[j.label() for j in specs]):
            name, seed, path = todo[d.index]
            if d.error is not None:
                failed.append(d)
                print(f"failed: {d.label}: {d.error}\n{d.detail}", file=sys.stderr, flush=True)
                continue
            rows[name, seed] = row = dict(d.value, setting=setting)
            write_text(path, json.dumps(row, indent=1) + "\n")
            n = 3 * row["trials_per_state"]
            print(f"done: {d.label}: {row['successes']['all']} of {n} opened", flush=True)
    by_model = {
        name: [rows[name, s] for s in seeds]
        for name in models
        if all((name, s) in rows for s in seeds)
    }
    base_name = model_name(base)
    comparisons = {
        name: compare(rs, by_model[base_name], name, base_name)
        for name, rs in by_model.items()
        if name != base_name and base_name in by_model
    }
    text = sweep_table(by_model, comparisons, base_name, setting, seeds, failed)
    if table is not None:
        write_text(table, text + "\n")
        print(f"wrote {table}")
    print(text)
    print(f"sweep: {len(todo) - len(failed)} run(s) made in {time.time() - t0:.0f} s")
    if failed:
        raise JobsFailed(
            failures_message(failed, f"{len(todo)} runs")
            + "\nrun the same sweep again to make the missing ones (finished runs are reused)"
        )
    return dict(
        setting=setting,
        seeds=seeds,
        baseline=base_name,
        rows=by_model,
        comparisons=comparisons,
        table=text,
    )


def _kept(path: Path, want: dict) -> dict | None:
    """The row in ``path`` if it was made with the setting, epochs and trials asked for, on this
    simulator; else None (the run is made, or its evaluation redone)."""
    if not path.exists():
        return None
    from zipdpl.reproduce import read_row

    row = read_row(path)
    if row.get("scene_version") != SCENE_VERSION or any(row.get(k) != v for k, v in want.items()):
        return None
    return row


def sweep_table(by_model, comparisons, base_name, setting, seeds, failed=()) -> str:
    """The sweep's Markdown: one line per model (D first), then the runs that failed."""
    trials = sorted({r["trials_per_state"] for rs in by_model.values() for r in rs})
    lines = [
        f"**Sweep: {len(comparisons)} variant(s) beside model {base_name}** ({setting} setting, "
        f"training seeds {', '.join(map(str, seeds))}, {', '.join(map(str, trials))} trials per "
        "bag state; the difference in points of the mean success rate over the seeds, with its "
        "95 % interval from their spread, and the verdict of `zipdpl.compare`)",
        "",
        "| model | bags opened per training seed | mean success | difference from "
        f"{base_name} (95 % interval) | verdict |",
        "|---|---|---|---|---|",
    ]
    for name, rs in by_model.items():
        opened = ", ".join(f"{r['successes']['all']}/{3 * r['trials_per_state']}" for r in rs)
        mean = sum(r["success"]["all"] for r in rs) / len(rs)
        c = comparisons.get(name)
        if c is None:
            diff, verdict = "(the baseline)" if name == base_name else "-", ""
        else:
            diff = f"{100 * c.difference:+.1f}"
            if c.interval is not None:
                diff += f" ({100 * c.interval[0]:+.1f} to {100 * c.interval[1]:+.1f})"
            verdict = c.verdict
        lines.append(f"| {name} | {opened} | {100 * mean:.1f} % | {diff} | {verdict} |")
    if failed:
        lines += ["", "Runs that failed (run the sweep again to retry them):", ""]
        lines += [f"- {d.label}: {d.error}" for d in failed]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m zipdpl sweep", description=__doc__.split("\n")[0])
    p.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME",
        help="a variant, e.g. D+num_points=16 (repeatable)",
    )
    p.add_argument("--variants", metavar="FILE", help="a file of variant names, one a line")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="training seeds")
    p.add_argument(
        "--setting",
        choices=sorted(SETTINGS),
        default=None,
        help="default: class (fast under ZIPDPL_FAST)",
    )
    p.add_argument("--data", default=None, help="demos (default data/demos, else the sample)")
    p.add_argument("--runs", default=RUNS, help=f"the run folders' folder (default {RUNS})")
    p.add_argument("--rows", default=ROWS, help=f"the rows' folder (default {ROWS})")
    p.add_argument("--table", default="auto", help="the table (default out/sweep/SETTING.md)")
    add_run_arguments(p, "each run as a task")
    p.add_argument("--workers", type=int, default=1, help="evaluation processes of a run alone")
    a = p.parse_args(argv)
    try:
        names = list(a.variant) + (read_variants(a.variants) if a.variants else [])
        sweep(
            names,
            seeds=a.seeds,
            setting=a.setting,
            data=a.data,
            runs=a.runs,
            rows_dir=a.rows,
            table=a.table,
            cluster=a.cluster,
            jobs=a.jobs,
            threads="auto" if a.threads is None else a.threads,
            workers=a.workers,
        )
    except ValueError as e:
        print(f"sweep: {as_flag(str(e), parser_flags(p))}", file=sys.stderr)
        return 2
    except JobsFailed as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
