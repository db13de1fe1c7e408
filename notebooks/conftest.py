"""Under ``make test`` (nbval), a notebook cell fails when its output says an exercise check
failed ("[FAIL]", zipdpl/exercises/__init__.py) or holds an error, even where nbval compares no
output: the checks print instead of raising, so that a learner's notebook runs top to bottom, and
the test run must not take a printed failure for a pass."""

import pytest

FAIL_MARK = "[FAIL]"


def _texts(outputs):
    for out in outputs or ():
        if out.get("output_type") == "error":
            yield f"{out.get('ename')}: {out.get('evalue')}"
        text = out.get("text")
        if text:
            yield "".join(text) if isinstance(text, list) else text
        plain = (out.get("data") or {}).get("text/plain")
        if plain:
            yield "".join(plain) if isinstance(plain, list) else plain


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    result = yield
    for text in _texts(getattr(item, "test_outputs", None)):
        if FAIL_MARK in text:
            line = next(x for x in text.splitlines() if FAIL_MARK in x)
            raise AssertionError(f"a check in this cell printed a failure: {line.strip()}")
    return result
