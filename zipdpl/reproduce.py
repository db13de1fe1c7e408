"""The paper's ablation in simulation: train models A-E, evaluate them, write Tables I and II.

Paper, Sec. IV-B: the five models differ only in SMT, tactility and the tactile encoder (A base;
B + SMT; C + tactility through a CNN; D + both; E + both with a fully connected tactile encoder).
All are trained on the same 36 demonstrations with the same settings and tried 30 times per
initial bag state.

    python -m zipdpl reproduce                      # A-E x seeds 0, 1, 2: hours on a 2-core CPU
    python -m zipdpl reproduce --seeds 0            # one training seed per model
    python -m zipdpl reproduce --tables-only        # the tables again from the committed results
    python -m zipdpl reproduce --jobs 2             # two runs at a time, local processes
    python -m zipdpl reproduce --cluster auto       # each run a Ray task (docs/cluster.md)

Each (model, seed) is one ``zipdpl.experiment.train_and_evaluate`` in
``out/reproduce/<model>_s<seed>``, a job of zipdpl/jobs.py: one at a time in this process (the
default), ``--jobs`` at a time in local processes, or each a Ray task (``--cluster``); a run's row
is written as it finishes, and a run that fails is named with its error while the others go on.
It resumes: a (model, seed) whose row is already in
``rows_dir`` with the same setting is kept (so in a fresh clone, with the committed rows, it runs
only the seeds still missing); a finished training is not repeated and a finished evaluation is
reused, so an interrupted reproduction continues where it stopped. Seeds run in the outer loop,
so one complete seed of A-E comes first. Each finished run's row goes to
``data/sample/ablation/<model>_s<seed>.json`` (committed, small), the lowest seed's checkpoint to
``data/sample/checkpoints/<model>.pt`` (released; a file already there, such as the shipped D, is
kept), and the tables from all rows there into
docs/results.md between the markers below, with a bar chart in docs/images/ablation.png. The
tables end with the paper's orderings of the models (``CLAIMS``), each with the verdict of
``zipdpl.compare``, which counts the spread between training seeds as well as the trials.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

import zipdpl
from zipdpl.atomic import check_folder, write_text
from zipdpl.checks import check_int
from zipdpl.cli import as_flag, parser_flags
from zipdpl.data import COLLECTING, DemoDataset, demo_files, find_demos
from zipdpl.experiment import (
    PAPER_LOAD,
    PAPER_SUCCESS,
    SETTINGS,
    RunJob,
    run_job,
    train_and_evaluate,
)
from zipdpl.fastmode import flag_or_pick
from zipdpl.jobs import JobsFailed, add_run_arguments
from zipdpl.sim.bag_states import BAG_STATES
from zipdpl.sim.env import SCENE_VERSION
from zipdpl.sim.rollout import OUTCOMES

BEGIN = "<!-- reproduce: begin (written by python -m zipdpl reproduce; edits here are lost) -->"
END = "<!-- reproduce: end -->"
ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ROWS = ROOT / "data" / "sample" / "ablation"
DEFAULT_CHECKPOINTS = ROOT / "data" / "sample" / "checkpoints"
DEFAULT_DOC = ROOT / "docs" / "results.md"
DEFAULT_CHART = ROOT / "docs" / "images" / "ablation.png"
MODELS = "ABCDE"


def destinations(setting: str, out="out/reproduce") -> dict:
    """Where a reproduction's results go by default. The paper setting's are the committed ones:
    rows in data/sample/ablation/, the lowest seed's checkpoints in data/sample/checkpoints/, the
    tables in docs/results.md and the chart in docs/images/. Any other setting's stay under
    ``out`` (rows in ``rows_<setting>/``, the chart beside them; no checkpoints, no docs), so that
    a quick run never replaces the committed results."""
    if setting == "paper":
        return dict(
            rows_dir=DEFAULT_ROWS,
            checkpoints_dir=DEFAULT_CHECKPOINTS,
            doc=DEFAULT_DOC,
            chart=DEFAULT_CHART,
        )
    return dict(
        rows_dir=Path(out) / f"rows_{setting}",
        checkpoints_dir=None,
        doc=None,
        chart=Path(out) / f"ablation_{setting}.png",
    )


def run_one(job: RunJob) -> dict:
    """One (model, seed) of the reproduction, on any back end: ``zipdpl.experiment.run_job``
    with this module's ``train_and_evaluate``."""
    return run_job(job, train=train_and_evaluate)


def reproduce(
    models: str = MODELS,
    seeds=(0, 1, 2),
    setting: str | None = None,
    workers: int = 2,
    data: str = "data/demos",
    out: str = "out/reproduce",
    rows_dir="auto",
    checkpoints_dir="auto",
    doc="auto",
    chart="auto",
    progress_bar: bool = True,
    overrides: dict | None = None,
    cluster: str | None = None,
    jobs: int = 1,
    threads="auto",
    job=run_one,
    **experiment_kw,
) -> list[dict]:
    """Train and evaluate every model of ``models`` for every seed (resuming), then write the
    tables; returns the rows. ``rows_dir``, ``checkpoints_dir``, ``doc``, ``chart``: where the
    results go (None: not written; "auto": ``destinations(setting, out)``, so that only the paper
    setting writes to data/sample and docs). ``overrides``: ModelConfig fields changed in every
    model (e.g. smaller sizes for a test). ``experiment_kw`` go to ``train_and_evaluate`` (e.g.
    ``epochs``).

    Where the runs go (zipdpl/jobs.py): one at a time in this process (``jobs=1``, the default,
    each evaluated by ``workers`` processes), ``jobs`` at a time in local processes, or each as a
    Ray task (``cluster``: "auto", "ray://HOST:PORT", "HOST:PORT"). ``threads``: torch threads
    per training ("auto": torch's default where one run has this machine, else 1; a training's
    numbers depend on it). Each row is written as its run finishes; a run that fails is named with
    its error at the end (``JobsFailed``) and the others go on. ``job``: what runs one
    ``RunJob`` (``run_one``; a test wraps it)."""
    from zipdpl.checkpoint import RUN_CHECKPOINT
    from zipdpl.jobs import backend, failures_message
    from zipdpl.model import get_variant

    # every argument checked before the demos are collected and the first model is trained
    if not models or any(m not in PAPER_SUCCESS for m in models):
        raise ValueError(f"models: expected letters among {MODELS}, got {models!r}")
    seeds = list(seeds)
    if not seeds:
        raise ValueError("seeds: expected at least one training seed")
    for seed in seeds:
        check_int("seeds", seed, 0, what="(training seeds)")
    check_int("workers", workers)
    check_int("jobs", jobs)
    if threads != "auto":
        check_int("threads", threads, 1, none=True)
    setting = setting or zipdpl.pick("paper", "fast")
    if setting not in SETTINGS:
        raise ValueError(f"setting: expected one of {sorted(SETTINGS)}, got {setting!r}")
    check_folder("out", out)
    pool = backend(cluster, jobs)  # a bad --cluster is refused here, before any work
    auto = destinations(setting, out)
    rows_dir, checkpoints_dir, doc, chart = (
        auto[k] if v == "auto" else v
        for k, v in (
            ("rows_dir", rows_dir),
            ("checkpoints_dir", checkpoints_dir),
            ("doc", doc),
            ("chart", chart),
        )
    )
    if rows_dir is not None:  # every row this call may keep, read before any work
        for seed in seeds:
            for m in models:
                if (Path(rows_dir) / f"{m}_s{seed}.json").exists():
                    read_row(Path(rows_dir) / f"{m}_s{seed}.json")
    t0 = time.time()
    if not demo_files(data)[0] or (Path(data) / COLLECTING).exists():  # none, or interrupted
        from zipdpl.sim.collect import collect

        check_folder("data", data)  # a file, or a folder it cannot write in: not "out"
        print(f"no demos in {data}: collecting the paper's 36 (python -m zipdpl collect)")
        collect(36, Path(data), seed=0, progress_bar=progress_bar)
    DemoDataset(find_demos(data))  # demos no run could train on: refused before the runs
    # what a row was made with beyond the setting ({} for the setting's defaults), as JSON holds it
    protocol = {"overrides": dict(overrides or {}), **experiment_kw}
    protocol = json.loads(json.dumps(protocol, default=str)) if any(protocol.values()) else {}
    done_rows, todo = {}, []  # (model, seed): its row; the runs still to make
    for seed in seeds:
        for m in models:
            row = _kept_row(rows_dir, m, seed, setting, protocol, experiment_kw)
            if row is not None:
                done_rows[m, seed] = row
            else:
                todo.append((m, seed))
    with pool:
        alone = cluster is None and jobs == 1  # one run at a time has this machine to itself
        runs_threads = (None if alone else 1) if threads == "auto" else threads
        specs = [
            RunJob(
                get_variant(m, **overrides) if overrides else m,
                seed,
                cwd=os.getcwd(),
                threads=runs_threads,
                kw=dict(
                    setting=setting,
                    data=str(data),
                    out=str(Path(out) / f"{m}_s{seed}"),
                    workers=workers if alone else 1,  # beside other runs: one core each
                    progress_bar=progress_bar and alone,
                    **experiment_kw,
                ),
            )
            for m, seed in todo
        ]
        if todo:
            print(
                f"reproduce: {len(todo)} run(s) to make, {len(done_rows)} kept, on "
                f"{pool.describe()}",
                flush=True,
            )
        failed = []
        for d in pool.run(job, specs, labels=[j.label() for j in specs]):
            m, seed = todo[d.index]
            if d.error is not None:
                failed.append(d)
                print(f"failed: {d.label}: {d.error}\n{d.detail}", file=sys.stderr, flush=True)
                continue
            row = dict(d.value, setting=setting)
            if protocol:
                row["protocol"] = protocol
            done_rows[m, seed] = row
            print(
                f"done: {d.label}: {row['successes']['all']} of {3 * row['trials_per_state']} "
                f"opened (training {row.get('train_s') or 0:.0f} s, evaluation "
                f"{row.get('eval_s') or 0:.0f} s)",
                flush=True,
            )
            if rows_dir is not None:
                write_text(Path(rows_dir) / f"{m}_s{seed}.json", json.dumps(row, indent=1) + "\n")
            run = Path(out) / f"{m}_s{seed}"
            _release(m, seed, seeds, rows_dir, checkpoints_dir, run / RUN_CHECKPOINT)
    rows = [done_rows[m, seed] for seed in seeds for m in models if (m, seed) in done_rows]
    wall = time.time() - t0
    print(f"reproduction: {len(rows)} runs in {wall:.0f} s (this call; finished runs reused)")
    if failed:
        raise JobsFailed(
            failures_message(failed, f"{len(todo)} runs")
            + f"\nThe other rows are written{f' in {rows_dir}' if rows_dir else ''}; run the same "
            "command again to make the missing ones (finished runs are reused)"
        )
    if doc is not None or chart is not None:
        all_rows = load_rows(rows_dir) if rows_dir is not None else rows
        write_tables(all_rows, doc, chart)
    return rows


def _kept_row(rows_dir, m, seed, setting, protocol, experiment_kw) -> dict | None:
    """The row of model ``m`` and ``seed`` already in ``rows_dir`` if it was made the same way
    (the setting, the protocol, the scene, the length of training), else None: it runs again."""
    done = Path(rows_dir) / f"{m}_s{seed}.json" if rows_dir is not None else None
    if done is None or not done.exists():
        return None
    row = read_row(done)
    want_epochs = experiment_kw.get("epochs") or SETTINGS[setting].epochs
    same = (
        row.get("setting") == setting
        and row.get("protocol", {}) == protocol
        and row.get("scene_version") == SCENE_VERSION  # not a row of another scene
        and row.get("epochs") == want_epochs  # nor of another recipe's length
    )
    if not same:
        return None
    # a committed result (e.g. in a fresh clone, where out/ is empty): kept
    print(f"kept {done} (delete it to run model {m}, seed {seed} again)")
    return row


def _release(m, seed, seeds, rows_dir, checkpoints_dir, src: Path):
    """The released checkpoint is the lowest training seed's, over this call's seeds and the rows
    already there (a call for seed 1 alone does not release seed 1's run); a file already there,
    such as the shipped D, is kept."""
    from zipdpl.checkpoint import release_checkpoint

    known = [seed, *seeds]
    if rows_dir is not None:
        known += [int(f.stem.rsplit("_s", 1)[1]) for f in Path(rows_dir).glob(f"{m}_s*.json")]
    if checkpoints_dir is None or seed != min(known):
        return
    dst = Path(checkpoints_dir) / f"{m}.pt"
    if dst.exists():  # e.g. the shipped D and its committed evaluation: kept
        print(f"kept {dst} (delete it to replace it with this run's)")
    elif not src.exists():  # trained on a machine without this one's filesystem
        print(f"not released: {src} is on the machine that trained it (docs/cluster.md)")
    else:
        release_checkpoint(src, dst)


def load_rows(rows_dir=DEFAULT_ROWS) -> list[dict]:
    """The committed rows (one JSON per model and seed), sorted by model, then seed."""
    files = sorted(Path(rows_dir).glob("*_s*.json"))
    if not files:
        raise ValueError(f"{rows_dir}: no result rows (<model>_s<seed>.json); run reproduce")
    rows = [read_row(f) for f in files]
    return sorted(rows, key=lambda r: (r["name"], r["seed"]))


ROW_KEYS = ("name", "seed", "success", "load", "trials_per_state", "epochs")
"""What a result row holds at least (``zipdpl.experiment.row_from_results`` writes it)."""


def read_row(path) -> dict:
    """One result row (``<model>_s<seed>.json``), refused naming the file where it is not one: a
    truncated write, another JSON value (a list), a dict that lacks ``ROW_KEYS``."""
    path = Path(path)
    try:
        row = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(
            f"{path}: not a result row (truncated or foreign: {e}); delete it to run that model "
            "and seed again"
        ) from None
    if not isinstance(row, dict):
        raise ValueError(
            f"{path}: not a result row (a JSON {type(row).__name__}, expected an object with "
            f"{', '.join(ROW_KEYS)}); delete it to run that model and seed again"
        )
    missing = [k for k in ROW_KEYS if k not in row]
    if missing:
        raise ValueError(
            f"{path}: not a result row (it lacks {missing}); delete it to run that model and "
            "seed again"
        )
    return row


# ---- the tables and the chart ------------------------------------------------------------------


def aggregate(rows: list[dict]) -> dict:
    """{model: {"seeds", "success": {state: (mean, std) over seeds}, "load": {state: (max, avg)}
    averaged over the seeds that had successes, "trials"}}."""
    out = {}
    for name in sorted({r["name"] for r in rows}):
        rs = [r for r in rows if r["name"] == name]
        succ = {
            k: (
                float(np.mean([r["success"][k] for r in rs])),
                float(np.std([r["success"][k] for r in rs])),
            )
            for k in [*BAG_STATES, "all"]
        }
        load = {}
        for k in BAG_STATES:
            have = [r["load"][k] for r in rs if r["load"].get(k) is not None]
            load[k] = tuple(float(np.mean([h[i] for h in have])) for i in (0, 1)) if have else None
        out[name] = {
            "seeds": [r["seed"] for r in rs],
            "success": succ,
            "load": load,
            "trials": rs[0]["trials_per_state"],
            "epochs": sorted({r["epochs"] for r in rs}),
        }
    return out


def _md_table(head: list[str], body: list[list[str]]) -> list[str]:
    """A Markdown table's lines: the header ``head``, its rule, and one line per row of ``body``."""
    return [
        "| " + " | ".join(head) + " |",
        "|---" * len(head) + "|",
        *("| " + " | ".join(cells) + " |" for cells in body),
    ]


# The paper's comparisons of the models (Sec. V, from Table I): (the claim, the model it says is
# better, the worse one, the bag state compared; "all": over the three).
CLAIMS = [
    ("SMT helps without tactility: B > A", "B", "A", "all"),
    ("SMT helps with tactility: D > C", "D", "C", "all"),
    ("tactility helps without SMT: C > A", "C", "A", "all"),
    ("tactility helps with SMT: D > B", "D", "B", "all"),
    ("tactility matters in state (ii): D > B in (ii)", "D", "B", "ii"),
    ("the tactile CNN beats FC: D > E", "D", "E", "all"),
]


def check_claims(rows: list[dict], level=0.95) -> list[tuple[str, object]]:
    """[(claim, ``zipdpl.compare.Comparison`` of its better model against its worse)] for each
    of ``CLAIMS`` whose two models have rows."""
    from zipdpl.compare import compare_models

    names = {r["name"] for r in rows}
    return [
        (text, compare_models(rows, better, worse, state, level))
        for text, better, worse, state in CLAIMS
        if better in names and worse in names
    ]


def claims_markdown(rows: list[dict]) -> list[str]:
    """The lines of the orderings table: each claim of ``CLAIMS``, the paper's rates, each
    training seed's count here, the difference of the means with its interval, and the verdict."""
    checked = check_claims(rows)
    if not checked:
        return []
    body = []
    for text, c in checked:
        st = c.state
        paper = f"{PAPER_SUCCESS[c.a][st]:.1f} > {PAPER_SUCCESS[c.b][st]:.1f} %"
        runs = {
            m: sorted((r for r in rows if r["name"] == m), key=lambda r: r["seed"])
            for m in (c.a, c.b)
        }
        n = {m: rs[0]["trials_per_state"] * (3 if st == "all" else 1) for m, rs in runs.items()}
        mean = {c.a: sum(c.rates_a) / len(c.rates_a), c.b: sum(c.rates_b) / len(c.rates_b)}
        seen = "; ".join(
            f"{m}: {', '.join(str(r['successes'][st]) for r in rs)} of {n[m]} "
            f"({100 * mean[m]:.1f} %)"
            for m, rs in runs.items()
        )
        diff = f"{100 * c.difference:+.1f}"
        if c.interval is not None:
            diff += f" ({100 * c.interval[0]:+.1f} to {100 * c.interval[1]:+.1f})"
        body.append([text, paper, seen, diff, c.verdict])
    return [
        "",
        "**The paper's orderings, checked** (`zipdpl.compare`: the difference of the two models' "
        "mean success rates over training seeds, in points, with its 95 % interval from the "
        "spread of the seeds' rates, which holds the trials' noise too; a verdict only where the "
        "interval excludes 0)",
        "",
        *_md_table(
            [
                "the paper's claim",
                "paper (Table I)",
                "here: bags opened per training seed (mean)",
                "difference (95 % interval)",
                "verdict",
            ],
            body,
        ),
    ]


def tables_markdown(rows: list[dict], orderings: bool = True) -> str:
    """Tables I and II as Markdown: simulated (mean +- std over training seeds) beside the paper;
    with ``orderings``, then the paper's orderings of the models checked (``claims_markdown``)."""
    agg = aggregate(rows)
    states = list(BAG_STATES)
    columns = [f"({s})" for s in states]

    def pct(mean_std, n_seeds):
        m, s = mean_std
        return f"{100 * m:.1f} %" + (f" ± {100 * s:.1f}" if n_seeds > 1 else "")

    def success_cell(a, paper, k):
        c = pct(a["success"][k], len(a["seeds"]))
        return c + (f" [{paper[k]:.1f} %]" if paper else "")

    def counts_cells(r):
        n = r["trials_per_state"]
        cells = [
            f"{r['successes'][k]}/{n} · {r['progress'][k]:.2f} · {r['drops'][k]}" for k in states
        ]
        return cells + [
            f"{r['successes']['all']}/{3 * n} · {r['mean_progress']:.2f} · {r['dropped']}"
        ]

    def outcome_cells(r):
        if "outcomes" not in r:  # a row from before trials said how they ended
            return ["not recorded"] * len(states)
        return [" / ".join(str(r["outcomes"][k][o]) for o in OUTCOMES) for k in states]

    def load(v):
        return "-" if v is None else f"{v[0]:.1f} / {v[1]:.1f}"

    lines = [
        "**Table I: success rate per initial bag state** (simulation: mean ± std over training "
        "seeds; the paper's real-robot figure in brackets)",
        "",
        *_md_table(
            ["Model", "seeds", *columns, "All"],
            [
                [name, ", ".join(map(str, a["seeds"]))]
                + [success_cell(a, PAPER_SUCCESS.get(name), k) for k in [*states, "all"]]
                for name, a in agg.items()
            ],
        ),
        "",
        "Counts per run, per bag state: successes of trials · mean progress at the end (the share"
        " of the zipper opened) · trials that dropped the puller",
        "",
        *_md_table(
            ["Model", "seed", *columns, "All"],
            [[r["name"], str(r["seed"]), *counts_cells(r)] for r in rows],
        ),
        "",
        "How each run's trials ended, per bag state: opened / dropped / jammed / stalled / slow "
        '(docs/simulation.md, "How a trial ended")',
        "",
        *_md_table(
            ["Model", "seed", *columns],
            [[r["name"], str(r["seed"]), *outcome_cells(r)] for r in rows],
        ),
        "",
        "**Table II: fingertip load over successful trials, max / avg in N** (the mean over "
        "successful trials of each trial's largest and average load; '-': no success; the "
        "paper's in brackets)",
        "",
        *_md_table(
            ["Model", "(i)", "(iii)"],
            [
                [name]
                + [
                    f"{load(agg[name]['load'][k])} [{PAPER_LOAD[name][k][0]} / "
                    f"{PAPER_LOAD[name][k][1]}]"
                    for k in ("i", "iii")
                ]
                for name in ("B", "D")
                if name in agg
            ],
        ),
    ]
    if orderings:
        lines += claims_markdown(rows)
    epochs = sorted({e for a in agg.values() for e in a["epochs"]})
    trials = sorted({a["trials"] for a in agg.values()})
    lines += [
        "",
        f"Trained {', '.join(map(str, epochs))} epochs; {', '.join(map(str, trials))} trials per "
        "bag state. From `data/sample/ablation/*.json`; rebuild with "
        "`python -m zipdpl reproduce --tables-only`.",
    ]
    return "\n".join(lines)


def plot_chart(rows: list[dict], path=None, ax=None):
    """Bar chart: overall success per model, simulated (mean, std over seeds) beside the paper."""
    from matplotlib.figure import Figure

    agg = aggregate(rows)
    names = list(agg)
    fig = None
    if ax is None:
        fig = Figure(figsize=(6.4, 3.2), dpi=110)
        ax = fig.add_subplot()
    x = np.arange(len(names))
    sim = [100 * agg[n]["success"]["all"][0] for n in names]
    err = [100 * agg[n]["success"]["all"][1] for n in names]
    paper = [PAPER_SUCCESS.get(n, {}).get("all", np.nan) for n in names]
    ax.bar(x - 0.2, paper, 0.4, label="paper (real robot)", color="0.7")
    ax.bar(x + 0.2, sim, 0.4, yerr=err, capsize=3, label="simulation (this repository)")
    ax.set_xticks(x, names)
    ax.set_ylabel("success, all bag states (%)")
    ax.set_ylim(0, 100)
    ax.legend(loc="upper left", fontsize=8)
    if path is not None and fig is not None:
        from zipdpl.atomic import atomic_path

        fig.tight_layout()
        with atomic_path(path, ".png") as tmp:
            fig.savefig(tmp, format="png")
    return ax


def write_tables(rows: list[dict], doc=DEFAULT_DOC, chart=DEFAULT_CHART):
    """Write the tables into ``doc`` between BEGIN and END (appended as a new section if the
    markers are missing) and the chart to ``chart``."""
    if chart is not None:
        plot_chart(rows, chart)
    if doc is None:
        return
    doc = Path(doc)
    text = doc.read_text() if doc.exists() else "# Results\n"
    block = f"{BEGIN}\n{tables_markdown(rows)}\n{END}"
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        text = head + block + tail
    else:
        text = text.rstrip("\n") + "\n\n## The ablation: models A-E\n\n" + block + "\n"
    write_text(doc, text)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m zipdpl reproduce", description=__doc__.split("\n")[0]
    )
    p.add_argument("--models", default=MODELS, help="which of A-E (default ABCDE)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds")
    p.add_argument(
        "--setting",
        choices=sorted(SETTINGS),
        default=None,
        help="default: paper; another setting writes its rows under --out, not to the docs",
    )
    p.add_argument("--workers", type=int, default=2, help="evaluation processes")
    add_run_arguments(p, "each (model, seed) as a task")
    p.add_argument("--data", default="data/demos")
    p.add_argument("--out", default="out/reproduce")
    p.add_argument("--tables-only", action="store_true", help="rewrite the tables from the rows")
    a = p.parse_args(argv)
    try:
        if a.tables_only:
            rows = load_rows()
            write_tables(rows)
            print(tables_markdown(rows))
        else:
            setting = flag_or_pick(a.setting, "paper", "fast", "--setting", "the setting {!r}")
            rows = reproduce(
                a.models,
                a.seeds,
                setting,
                a.workers,
                a.data,
                a.out,
                cluster=a.cluster,
                jobs=a.jobs,
                threads="auto" if a.threads is None else a.threads,
            )
            where = destinations(setting, a.out)
            if where["doc"] is None:  # another setting: the tables here, the docs left alone
                print(tables_markdown(rows))
                print(f"rows in {where['rows_dir']} (data/sample and docs/results.md left alone)")
    except ValueError as e:
        print(f"reproduce: {as_flag(str(e), parser_flags(p))}", file=sys.stderr)
        return 2
    except JobsFailed as e:
        print(f"reproduce: {e}", file=sys.stderr)
        return 1
    return 0
