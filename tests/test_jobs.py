"""The job interface's local back end (zipdpl/jobs.py) and what the commands refuse, without Ray:
the local path never imports Ray, a failed job is named and the others go on, a worker killed
mid-job loses no job and doubles none, and a bad --cluster is refused before any work. The Ray
back end's tests are in tests/test_ray.py."""

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from jobs_helpers import die_always, die_once, refuse, square

from zipdpl.jobs import JobsFailed, LocalPool, check_reachable, import_ray, parse_cluster

TESTS = Path(__file__).resolve().parent

_LOCAL_PATH = """
import sys
sys.path.insert(0, sys.argv[1])
import zipdpl, zipdpl.evaluate, zipdpl.experiment, zipdpl.jobs, zipdpl.reproduce, zipdpl.sweep
import zipdpl.bench_cluster, zipdpl.sim.report, zipdpl.__main__
from jobs_helpers import square
from zipdpl.evaluate import evaluate
from zipdpl.sim.expert import StandStill

if __name__ == "__main__":
    assert list(zipdpl.jobs.LocalPool(2).map(square, [1, 2, 3])) == [1, 4, 9]
    evaluate(StandStill(), trials=1, states=["i"], max_ticks=2, workers=2, progress_bar=False)
    print("ray imported:", "ray" in sys.modules)
"""


def test_the_local_path_never_imports_ray(tmp_path):
    """``make demo``, a learner's laptop and the rest of ``make test``: importing zipdpl and
    running jobs on the local pool (a trial included) leave Ray unimported."""
    script = tmp_path / "local_path.py"
    script.write_text(_LOCAL_PATH)
    out = subprocess.run(
        [sys.executable, str(script), str(TESTS)], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert "ray imported: False" in out.stdout


@pytest.mark.parametrize("workers", [1, 2])
def test_a_job_that_raises_is_named_and_the_others_go_on(workers):
    jobs = [(i, 2) for i in range(5)]
    done = list(LocalPool(workers).run(refuse, jobs, labels=[f"job {i}" for i in range(5)]))
    assert sorted(d.index for d in done) == [0, 1, 2, 3, 4]  # each once
    (bad,) = [d for d in done if d.error is not None]
    assert bad.index == 2 and bad.label == "job 2" and bad.value is None
    assert bad.error == "ValueError: job 2 refuses on purpose" and "Traceback" in bad.detail
    assert {d.index: d.value for d in done if d.error is None} == {0: 0, 1: 1, 3: 3, 4: 4}
    with pytest.raises(JobsFailed, match="job 2: ValueError: job 2 refuses"):
        list(LocalPool(workers).map(refuse, jobs))


def test_a_worker_killed_mid_job_is_retried_without_a_lost_or_doubled_job(tmp_path, capsys):
    jobs = [(i, str(tmp_path)) for i in range(4)]
    done = list(LocalPool(2).run(die_once, jobs))
    assert (tmp_path / "killed").exists()  # the first attempt at job 1 was killed (kill -9)
    assert sorted(d.index for d in done) == [0, 1, 2, 3]  # every job once
    assert all(d.error is None for d in done) and sorted(d.value for d in done) == [0, 1, 2, 3]
    assert len(list(tmp_path.glob("ran_1_*"))) == 2  # job 1: killed, then run again
    assert "a worker process died" in capsys.readouterr().err
    assert list(LocalPool(2).map(square, range(5))) == [0, 1, 4, 9, 16]  # in the jobs' order


def test_a_pool_whose_workers_keep_dying_names_the_jobs_it_could_not_finish():
    done = list(LocalPool(2, retries=1).run(die_always, [0, 1], labels=["job 0", "job 1"]))
    assert sorted(d.index for d in done) == [0, 1]
    assert all(d.error.startswith("WorkerDied: a worker process died, 2 times") for d in done)


@pytest.mark.parametrize(
    "value, named",
    [
        ("", "expected 'auto'"),
        ("local", "expected 'auto'"),
        ("ray://", "expected 'auto'"),
        ("ray://host", "expected 'auto'"),
        ("host:port", "expected 'auto'"),
        ("host:99999", "expected 'auto'"),
        ("http://host:8265", "expected 'auto'"),
    ],
)
def test_a_bad_cluster_value_is_refused_naming_what_is_expected(value, named, monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    with pytest.raises(ValueError, match=named) as e:
        parse_cluster(value)
    assert "ray://HOST:PORT" in str(e.value) and "HOST:PORT" in str(e.value)


def test_cluster_values_and_the_ray_address_convention(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert parse_cluster("auto") == ("local", None)
    assert parse_cluster("ray://10.0.0.1:10001") == ("client", "ray://10.0.0.1:10001")
    assert parse_cluster("10.0.0.1:6379") == ("head", "10.0.0.1:6379")
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.2:6379")  # a running cluster, Ray's convention
    assert parse_cluster("auto") == ("head", "10.0.0.2:6379")
    monkeypatch.setenv("RAY_ADDRESS", "nonsense")
    with pytest.raises(ValueError, match="RAY_ADDRESS='nonsense': expected 'auto'"):
        parse_cluster("auto")


def _closed_port() -> int:
    s = socket.socket()  # a port of 127.0.0.1 where nothing listens: bound, then closed
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_an_unreachable_address_is_refused_in_seconds():
    port = _closed_port()
    with pytest.raises(ValueError, match=rf"nothing answers at 127.0.0.1:{port}.*ray start"):
        check_reachable(f"ray://127.0.0.1:{port}", timeout=2)


def test_an_unreachable_cluster_is_refused_before_reproduce_collects(monkeypatch, tmp_path, capsys):
    """``reproduce --cluster HOST:PORT`` with no demos: the address is tried first, so a wrong
    one costs seconds, not the 36 demos' collection (Ray would connect at the first run)."""
    import importlib.util

    import zipdpl.reproduce as rep
    import zipdpl.sim.collect

    if importlib.util.find_spec("ray") is None:  # (found, not imported: an import here would
        pytest.skip("Ray is not installed")  # come before zipdpl's loopback setting, test_ray)
    port = _closed_port()
    monkeypatch.setattr(zipdpl.sim.collect, "collect", _never)
    monkeypatch.setattr(rep, "train_and_evaluate", _never)
    argv = ["--models", "A", "--seeds", "0", "--setting", "fast", "--cluster", f"127.0.0.1:{port}"]
    assert rep.main([*argv, "--data", str(tmp_path / "MISSING"), "--out", str(tmp_path)]) == 2
    assert f"nothing answers at 127.0.0.1:{port}" in capsys.readouterr().err
    assert not (tmp_path / "MISSING").exists()


def test_without_ray_the_cluster_flag_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    """Refused with the install command before any work: no demos collected, nothing trained
    (the demos' folder is missing, so the command would collect them first)."""
    import zipdpl.reproduce as rep
    import zipdpl.sim.collect

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails, as if not installed
    with pytest.raises(ValueError, match=r"pip install -r requirements-cluster\.txt"):
        import_ray(local=True)
    monkeypatch.setattr(zipdpl.sim.collect, "collect", _never)
    monkeypatch.setattr(rep, "train_and_evaluate", _never)
    argv = ["--models", "A", "--seeds", "0", "--setting", "fast", "--cluster", "auto"]
    assert rep.main([*argv, "--data", str(tmp_path / "MISSING"), "--out", str(tmp_path)]) == 2
    assert "pip install -r requirements-cluster.txt" in capsys.readouterr().err
    assert not (tmp_path / "MISSING").exists()


def _never(*args, **kw):
    raise AssertionError("a run started, but the input should have been refused before")


def test_the_commands_refuse_a_bad_cluster_before_any_work(tmp_path, capsys, monkeypatch):
    import zipdpl.evaluate as ev
    import zipdpl.reproduce as rep
    import zipdpl.sim.collect
    from zipdpl.sweep import main as sweep_main

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(zipdpl.sim.collect, "collect", _never)
    monkeypatch.setattr(rep, "train_and_evaluate", _never)
    missing = str(tmp_path / "MISSING")
    assert rep.main(["--cluster", "nowhere", "--data", missing, "--out", str(tmp_path)]) == 2
    assert "--cluster 'nowhere': expected 'auto'" in capsys.readouterr().err
    assert ev.main(["--stand-still", "--cluster", "ray://x", "--trials", "1"]) == 2
    assert "--cluster 'ray://x': expected 'auto'" in capsys.readouterr().err
    args = ["--variant", "D+num_points=2", "--cluster", "h:0", "--table", str(tmp_path / "t.md")]
    assert sweep_main(args) == 2
    assert "expected 'auto'" in capsys.readouterr().err


def test_reproduce_names_a_failed_run_and_writes_the_others(tmp_path, monkeypatch, capsys):
    """A run that raises is named with its (model, seed) and its error; the other rows are
    written, and the next call makes only the missing one."""
    import zipdpl.reproduce as rep

    calls = []

    def fake(cfg, seed, **kw):
        calls.append((cfg, seed))
        if (cfg, seed) == ("B", 1) and len(calls) <= 4:  # fails at the first call only
            raise RuntimeError("out of memory, on purpose")
        return dict(_row(cfg, seed), run=kw["out"])

    monkeypatch.setattr(rep, "train_and_evaluate", fake)
    kw = dict(rows_dir=tmp_path / "rows", doc=None, chart=None, out=str(tmp_path / "runs"))
    data = _fake_demos(tmp_path)
    with pytest.raises(JobsFailed) as e:
        rep.reproduce("AB", (0, 1), "fast", data=data, progress_bar=False, **kw)
    assert "1 of the 4 runs failed" in str(e.value)
    assert "model B, training seed 1: RuntimeError: out of memory, on purpose" in str(e.value)
    assert sorted(p.name for p in (tmp_path / "rows").iterdir()) == [
        "A_s0.json",
        "A_s1.json",
        "B_s0.json",
    ]
    assert len(calls) == 4
    rows = rep.reproduce("AB", (0, 1), "fast", data=data, progress_bar=False, **kw)
    assert calls[4:] == [("B", 1)]  # only the missing run
    assert [(r["name"], r["seed"]) for r in rows] == [("A", 0), ("B", 0), ("A", 1), ("B", 1)]
    assert json.loads((tmp_path / "rows" / "B_s1.json").read_text())["seed"] == 1


def _fake_demos(tmp_path) -> str:
    """Demos reproduce reads before its runs (tests/tiny.py); the fake runs never train on them."""
    from tiny import make_tiny_demos

    return str(make_tiny_demos(tmp_path / "demos"))


def _row(name, seed):
    from zipdpl.sim.env import SCENE_VERSION

    states = ("i", "ii", "iii")
    return {
        "name": name,
        "variant": name,
        "seed": seed,
        "epochs": 1,
        "trials_per_state": 1,
        "success": {**dict.fromkeys(states, 0.0), "all": 0.0},
        "successes": {**dict.fromkeys(states, 0), "all": 0},
        "load": dict.fromkeys(states),
        "scene_version": SCENE_VERSION,
    }
