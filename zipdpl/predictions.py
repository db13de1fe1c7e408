"""The predictions, measured: one-tick-ahead errors of the image, tactility and attention points.

Paper, Sec. III: the model predicts i_{t+1}, p_{t+1} and the attention points f_{t+1} from the
data at t (Fig. "snapshots" (b) shows its predicted images). Its losses g_i, g_p and g_f say how
well in scaled units; this module says it in the units of the robot, each beside the trivial
predictions a model must beat to predict at all:

- **image**: mean |error| per pixel and channel, in grey levels (0-255), beside *copying* the
  present frame (i_{t+1} ~ i_t) and the sequence's *mean frame* (one constant picture);
- **tactility**: mean |error| per taxel and axis, in N, beside copying the present reading and
  each taxel's mean over the sequence;
- **attention points**: mean distance between the predicted points for t+1 and the encoder's
  points at t+1, in pixels of the camera image, beside copying the present points.

Where a second head predicts (``ModelConfig.image_step_head``, ``points_step_head``; not in the
paper), the prediction is its (``ModelOutput.step_image``, ``step_points``), and the paper's
decoder's image and head's points are measured beside, as ``paper_image`` and ``paper_points``.

Copying and the mean are oracles of a kind: the mean frame is computed from the very frames it
is compared with. A model that errs more than a constant picture has not learnt to predict
images, whatever its loss says.

Teacher-forced: the model sees the recorded data at every t (``model(image, tactile, joints)``
over whole sequences, or ``Policy.act`` tick by tick on the expert's trial in zipdpl/fit.py).
``prediction_errors`` takes the sequences and the model's outputs and returns, per sequence, the
mean errors and the number of pairs (t, t+1) they cover; ``pool`` averages sequences, weighting
each by its pairs. The training log reports them on the held-out demos (zipdpl/train.py),
``python -m zipdpl fit`` on fresh expert trials per bag state.
"""

import numpy as np
import torch

#: what each modality is compared with, and its unit
PREDICTORS = {
    "image": ("model", "copy", "mean"),
    "tactile": ("model", "copy", "mean"),
    "points": ("model", "copy"),
}
UNITS = {"image": "grey levels", "tactile": "N", "points": "px"}
SHORT = {"image": "grey", "tactile": "N", "points": "px"}  # the units in the log's field names
SECOND_HEADS = ("image", "points")
"""Not in the paper: what a second head may predict; the paper's own is then measured beside it,
as ``paper_image`` and ``paper_points``, in the same units against the same baselines."""
PREDICTORS |= {f"paper_{m}": PREDICTORS[m] for m in SECOND_HEADS}
UNITS |= {f"paper_{m}": UNITS[m] for m in SECOND_HEADS}
SHORT |= {f"paper_{m}": SHORT[m] for m in SECOND_HEADS}


@torch.no_grad()
def prediction_errors(out, image, tactile, tactile_span, lengths=None) -> dict:
    """One-tick-ahead errors of ``out`` (a ``ModelOutput`` over whole sequences (B, T, ...),
    teacher-forced on ``image`` (B, T, 3, H, W) and ``tactile`` (B, T, 6, 4, 4), both scaled to
    [0, 1] as the model takes them) -> {modality: {predictor: (B,) mean errors}, "pairs": (B,)}.

    ``tactile_span`` (6,): N per scaled unit of each tactile channel (``Bounds.tactile_hi -
    tactile_lo``). ``lengths`` (B,): the ticks of each sequence that count (a demo after an early
    success holds its last frame, where copying would be exact); default all T. The prediction at
    t is compared with the data at t+1 for t + 1 < length. Without tactility (``out.tactile``
    None) the "tactile" entry is left out."""
    b, t = image.shape[:2]
    lengths = torch.full((b,), t) if lengths is None else torch.as_tensor(lengths).long()
    if lengths.shape != (b,) or bool((lengths < 2).any() | (lengths > t).any()):
        raise ValueError(f"lengths: expected {b} ints in [2, {t}], got {lengths.tolist()}")
    mask = (torch.arange(1, t)[None] < lengths[:, None]).float()  # (B, T-1): pairs that count
    pairs = mask.sum(1)  # (B,)

    def mean_over_pairs(err):  # (B, T-1, ...) -> (B,): the mean over its other axes, then pairs
        per_tick = err.reshape(b, t - 1, -1).mean(-1)
        return (per_tick * mask).sum(1) / pairs

    def constant(x):  # (B, T, ...) -> (B, 1, ...): each sequence's mean over its targets t+1
        m = mask.reshape(b, t - 1, *([1] * (x.dim() - 2)))
        return (x[:, 1:] * m).sum(1, keepdim=True) / pairs.reshape(b, *([1] * (x.dim() - 1)))

    # not in the paper: a second head's image and points, where the model has them
    step_image, step_points = getattr(out, "step_image", None), getattr(out, "step_points", None)
    res = {"pairs": pairs.long()}
    target = image[:, 1:].float()
    predicted = out.image if step_image is None else step_image
    res["image"] = {
        "model": mean_over_pairs((predicted[:, :-1] - target).abs()) * 255,
        "copy": mean_over_pairs((image[:, :-1] - target).abs()) * 255,
        "mean": mean_over_pairs((constant(image) - target).abs()) * 255,
    }
    if step_image is not None:  # the paper's decoder's beside the second head's
        err = mean_over_pairs((out.image[:, :-1] - target).abs()) * 255
        res["paper_image"] = {**res["image"], "model": err}
    if out.tactile is not None:
        span = torch.as_tensor(tactile_span, dtype=torch.float32).reshape(1, 1, 6, 1, 1)
        target = tactile[:, 1:]
        res["tactile"] = {
            "model": mean_over_pairs((out.tactile[:, :-1] - target).abs() * span),
            "copy": mean_over_pairs((tactile[:, :-1] - target).abs() * span),
            "mean": mean_over_pairs((constant(tactile) - target).abs() * span),
        }
    px = image.shape[-1]  # points are in image units: x 64 for pixels
    nxt = out.points[:, 1:]  # (B, T-1, K, 2) the encoder's points at t+1
    predicted = out.predicted_points if step_points is None else step_points
    res["points"] = {
        "model": mean_over_pairs((predicted[:, :-1] - nxt).norm(dim=-1) * px),
        "copy": mean_over_pairs((out.points[:, :-1] - nxt).norm(dim=-1) * px),
    }
    if step_points is not None:  # the paper's points head's beside the second head's
        err = mean_over_pairs((out.predicted_points[:, :-1] - nxt).norm(dim=-1) * px)
        res["paper_points"] = {**res["points"], "model": err}
    return res


def pool(results: list[dict]) -> dict:
    """``prediction_errors``' results (one per batch or trial) -> {modality: {predictor: float}}:
    the mean over all their sequences, each weighted by its pairs (t, t+1)."""
    pairs = torch.cat([r["pairs"] for r in results]).double()
    out = {}
    for m, predictors in PREDICTORS.items():
        if m not in results[0]:
            continue
        out[m] = {
            p: float((torch.cat([r[m][p] for r in results]).double() * pairs).sum() / pairs.sum())
            for p in predictors
        }
    return out


def log_fields(pooled: dict, prefix: str = "val_") -> dict:
    """``pool``'s result as the training log's fields: ``val_image_grey``, ``val_image_copy_grey``,
    ``val_image_mean_grey``, ``val_tactile_N`` (likewise), ``val_points_px``,
    ``val_points_copy_px``."""
    return {
        f"{prefix}{m}_{'' if p == 'model' else p + '_'}{SHORT[m]}": round(x, 5)
        for m, v in pooled.items()
        for p, x in v.items()
    }


def format_predictions(pooled_by_state: dict) -> list[str]:
    """Markdown lines: per state (or "all"), each modality's error beside its baselines and the
    model's ratios to them."""
    lines = [
        "| state | modality (unit) | model | copy | mean | model / copy | model / mean |",
        "|---" * 7 + "|",
    ]
    for st, pooled in pooled_by_state.items():
        label = st if st == "all" else f"({st})"
        for m, v in pooled.items():
            mean = f"{v['mean']:.3g}" if "mean" in v else "-"
            over_mean = f"{v['model'] / v['mean']:.2f}" if "mean" in v else "-"
            lines.append(
                f"| {label} | {m} ({UNITS[m]}) | {v['model']:.3g} | {v['copy']:.3g} | {mean} | "
                f"{v['model'] / max(v['copy'], 1e-12):.2f} | {over_mean} |"
            )
    return lines


def as_numpy(pooled: dict) -> dict:
    """Rounded plain floats for JSON and logs."""
    return {m: {p: round(float(np.float64(x)), 5) for p, x in v.items()} for m, v in pooled.items()}
