"""The prediction errors (zipdpl/predictions.py), against loops written out here in numpy: the
prediction at t against the data at t+1, in grey levels, N and pixels, beside copying and the
sequence's mean; and where they are reported (fit on an expert trial stepped by hand, the
training log's validation rows)."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from zipdpl.predictions import log_fields, pool, prediction_errors


def _by_hand(pred_img, img, pred_tac, tac, span, pts, pred_pts, n):
    """The errors of one sequence over its first ``n`` ticks, one loop per pair (t, t+1)."""
    e = {k: [] for k in ("i", "ic", "im", "p", "pc", "pm", "f", "fc")}
    mean_img = img[1:n].mean(0)
    mean_tac = tac[1:n].mean(0)
    for t in range(n - 1):
        e["i"].append(np.abs(pred_img[t] - img[t + 1]).mean() * 255)
        e["ic"].append(np.abs(img[t] - img[t + 1]).mean() * 255)
        e["im"].append(np.abs(mean_img - img[t + 1]).mean() * 255)
        newtons = span[:, None, None]  # N per scaled unit of each channel
        e["p"].append((np.abs(pred_tac[t] - tac[t + 1]) * newtons).mean())
        e["pc"].append((np.abs(tac[t] - tac[t + 1]) * newtons).mean())
        e["pm"].append((np.abs(mean_tac - tac[t + 1]) * newtons).mean())
        size = img.shape[-1]
        e["f"].append(np.mean([np.hypot(*(pred_pts[t, k] - pts[t + 1, k])) for k in range(4)]))
        e["fc"].append(np.mean([np.hypot(*(pts[t, k] - pts[t + 1, k])) for k in range(4)]))
        e["f"][-1] *= size
        e["fc"][-1] *= size
    return {k: float(np.mean(v)) for k, v in e.items()}


def _random(b=3, t=9, seed=0):
    g = np.random.default_rng(seed)
    img, pred_img = g.random((b, t, 3, 8, 8)), g.random((b, t, 3, 8, 8))
    tac, pred_tac = g.random((b, t, 6, 4, 4)), g.random((b, t, 6, 4, 4))
    pts, pred_pts = g.random((b, t, 4, 2)), g.random((b, t, 4, 2))
    span = g.uniform(0.5, 9.0, 6)
    return img, pred_img, tac, pred_tac, pts, pred_pts, span


def _out(pred_img, pred_tac, pts, pred_pts):
    as_t = lambda x: torch.tensor(x, dtype=torch.float32)  # noqa: E731
    return SimpleNamespace(
        image=as_t(pred_img),
        tactile=None if pred_tac is None else as_t(pred_tac),
        points=as_t(pts),
        predicted_points=as_t(pred_pts),
    )


def test_errors_equal_a_loop_over_the_pairs_with_lengths():
    img, pred_img, tac, pred_tac, pts, pred_pts, span = _random()
    lengths = [9, 5, 2]  # the second sequence holds its last frame after tick 5
    got = prediction_errors(
        _out(pred_img, pred_tac, pts, pred_pts),
        torch.tensor(img, dtype=torch.float32),
        torch.tensor(tac, dtype=torch.float32),
        torch.tensor(span, dtype=torch.float32),
        lengths,
    )
    assert got["pairs"].tolist() == [8, 4, 1]
    names = {
        ("image", "model"): "i", ("image", "copy"): "ic", ("image", "mean"): "im",
        ("tactile", "model"): "p", ("tactile", "copy"): "pc", ("tactile", "mean"): "pm",
        ("points", "model"): "f", ("points", "copy"): "fc",
    }  # fmt: skip
    for i, n in enumerate(lengths):
        want = _by_hand(pred_img[i], img[i], pred_tac[i], tac[i], span, pts[i], pred_pts[i], n)
        for (m, p), k in names.items():
            assert float(got[m][p][i]) == pytest.approx(want[k], rel=1e-5), (i, m, p)
    # a sequence of one pair: its mean frame is its only target, which it matches exactly
    assert float(got["image"]["mean"][2]) == pytest.approx(0.0, abs=1e-4)


def test_pool_weights_each_sequence_by_its_pairs_and_names_the_log_fields():
    img, pred_img, tac, pred_tac, pts, pred_pts, span = _random(b=2, t=7, seed=1)
    args = (torch.tensor(img).float(), torch.tensor(tac).float(), torch.tensor(span).float())
    out = _out(pred_img, pred_tac, pts, pred_pts)
    r = prediction_errors(out, *args, [7, 3])
    pooled = pool([r])
    want = (6 * float(r["image"]["model"][0]) + 2 * float(r["image"]["model"][1])) / 8
    assert pooled["image"]["model"] == pytest.approx(want, rel=1e-9)
    # two results pooled equal one result holding both sequences
    halves = [prediction_errors(_out(*(x[i : i + 1] for x in (pred_img, pred_tac, pts, pred_pts))),
                                *(a[i : i + 1] for a in args[:2]), args[2], [(7, 3)[i]])
              for i in range(2)]  # fmt: skip
    for m, v in pool(halves).items():
        for p, x in v.items():
            assert x == pytest.approx(pooled[m][p], rel=1e-6)
    fields = log_fields(pooled)
    assert fields["val_image_copy_grey"] == pytest.approx(pooled["image"]["copy"], abs=1e-5)
    assert set(fields) == {
        "val_image_grey", "val_image_copy_grey", "val_image_mean_grey", "val_tactile_N",
        "val_tactile_copy_N", "val_tactile_mean_N", "val_points_px", "val_points_copy_px",
    }  # fmt: skip


def test_without_tactility_there_is_no_tactile_entry_and_bad_lengths_are_refused():
    img, pred_img, _, _, pts, pred_pts, span = _random(b=2)
    out = _out(pred_img, None, pts, pred_pts)
    r = prediction_errors(out, torch.tensor(img).float(), None, span)
    assert "tactile" not in r and "tactile" not in pool([r])
    with pytest.raises(ValueError, match="lengths: expected 2 ints in \\[2, 9\\]"):
        prediction_errors(out, torch.tensor(img).float(), None, span, [9, 1])


def test_a_model_that_copies_errs_as_copying():
    """Predictions equal to the present data: model and copy agree to float precision."""
    img, _, tac, _, pts, _, span = _random(b=2, seed=3)
    out = _out(img, tac, pts, pts)
    r = pool([prediction_errors(out, torch.tensor(img).float(), torch.tensor(tac).float(), span)])
    for m in ("image", "tactile", "points"):
        assert r[m]["model"] == pytest.approx(r[m]["copy"], rel=1e-6)
