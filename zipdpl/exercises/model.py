"""Checks for the exercises of notebooks/05_the_model_assembled.ipynb: the recurrent block's input
and the heatmap-weighted image decoding.

``check_lstm_input(my_lstm_input, model)``: the LSTM's input at every t,

    x = my_lstm_input(points, joints, tactile_features)   # (B, T, 2K + M + D_p)

from the attention points (B, T, K, 2), the joints (B, T, M) and the tactile features (B, T, D_p)
(or None for a model without tactility), compared with the paper's columns of what
``model.encode`` feeds its LSTM (the recipe's grid, ``ModelConfig.map_grid``, comes after them),
on model D and on model B (no tactility). The slips named: the points' coordinates in another order,
the parts in another order, the tactile features left out.

``check_image_decoding(my_decode_image, model)``: the image prediction block,

    image = my_decode_image(model, features, predicted_points)   # (N, 3, H, W)

from the encoder's feature maps (N, K, 16, 16) and the predicted attention points (N, K, 2),
compared with ``model.decode``'s predicted image. The slips named: the heatmaps at the encoder's
current points instead of the predicted ones, no heatmaps at all, a heatmap width in pixels of the
feature map instead of image units.
"""

import torch

from zipdpl.exercises import CheckFailed, expect_close, run_check


def _inputs(model, seed):
    """One batch of sequences for ``model``: image, tactile (or None), joints, B = 2, T = 3."""
    g = torch.Generator().manual_seed(seed)
    cfg = model.cfg
    b, t, s = 2, 3, cfg.image_size
    image = torch.rand(b, t, 3, s, s, generator=g)
    tactile = torch.rand(b, t, 6, 4, 4, generator=g) if cfg.use_tactile else None
    joints = 0.1 + 0.8 * torch.rand(b, t, cfg.joints, generator=g)
    return image, tactile, joints


def _models(model):
    """The learner's notebook model (model D) and a model B of the same sizes beside it."""
    import dataclasses

    from zipdpl.model import PAPER_TACTILE, DeepPredictiveModel

    torch.manual_seed(11)
    b_cfg = dataclasses.replace(model.cfg, use_tactile=False, **PAPER_TACTILE)
    b = DeepPredictiveModel(b_cfg).eval()
    return [("model D", model.eval()), ("model B (no tactility)", b)]


# --- the recurrent block's input --------------------------------------------------------------


def _check_lstm_input(fn, model):
    for name, m in _models(model):
        image, tactile, joints = _inputs(m, seed=12)
        b, t = joints.shape[:2]
        k = m.cfg.num_points
        with torch.no_grad():
            want, points, _ = m.encode(image, tactile, joints)  # (B, T, n_in)
            want = want[..., : want.shape[-1] - m.cfg.grid_inputs]  # the paper's columns
            feats = None
            if m.cfg.use_tactile:
                feats = m.tactile_encoder(tactile.reshape(b * t, 6, 4, 4)).reshape(b, t, -1)
        pts = points.reshape(b, t, k, 2)
        got = fn(pts.clone(), joints.clone(), None if feats is None else feats.clone())
        if not isinstance(got, torch.Tensor):
            raise CheckFailed(f"{name}: expected a torch.Tensor, got {type(got).__name__}")
        try:
            expect_close(f"{name}: the LSTM's input x", got, want, atol=1e-6)
        except CheckFailed as e:
            flat, yx = pts.reshape(b, t, 2 * k), pts.flip(-1).reshape(b, t, 2 * k)
            xs_then_ys = pts.transpose(-1, -2).reshape(b, t, 2 * k)
            tail = [] if feats is None else [feats]
            slips = {
                "each point as (y, x); the points are (x, y)": torch.cat([yx, joints, *tail], -1),
                "all x then all y; the points go in as (x_1, y_1, x_2, y_2, ...)": torch.cat(
                    [xs_then_ys, joints, *tail], -1
                ),
                "the joints first; the order is [f_t, a_t, tactile features]": torch.cat(
                    [joints, flat, *tail], -1
                ),
                "the tactile features left out: model D takes them": torch.cat([flat, joints], -1),
            }
            for slip, x in slips.items():
                if tuple(x.shape) == tuple(got.shape) and (got - x).abs().max() < 1e-6:
                    raise CheckFailed(f"{e} Hint: this looks like {slip}.") from None
            raise


def check_lstm_input(fn, model) -> bool:
    """``fn(points, joints, tactile_features) -> x``: points (B, T, K, 2), joints (B, T, M),
    tactile features (B, T, D_p) or None; x (B, T, 2K + M [+ D_p]), the paper's columns of what
    the LSTM takes."""
    return run_check(
        "the recurrent block's input [f_t, a_t, tactile features]",
        fn,
        lambda f: _check_lstm_input(f, model),
    )


# --- the heatmap-weighted image decoding ------------------------------------------------------


def _check_image_decoding(fn, model):
    from zipdpl.attention import heatmap

    m = model.eval()
    cfg, k, fs = m.cfg, m.cfg.num_points, m.feature_size
    image, tactile, joints = _inputs(m, seed=13)
    b, t = joints.shape[:2]
    with torch.no_grad():
        x, points, features = m.encode(image, tactile, joints)
        h, state = m.lstm(x)
        out = m.decode(h, state, points, features, joints, tactile, image)
    want = out.image.reshape(b * t, 3, cfg.image_size, cfg.image_size)
    predicted = out.predicted_points.reshape(b * t, k, 2)
    with torch.no_grad():
        got = fn(m, features.clone(), predicted.clone())
    if not isinstance(got, torch.Tensor):
        raise CheckFailed(f"expected a torch.Tensor, got {type(got).__name__}")
    try:
        expect_close("the predicted image", got, want, atol=1e-5)
    except CheckFailed as e:

        def decoded(maps):
            with torch.no_grad():
                f = (features if maps is None else features * maps).contiguous(
                    memory_format=torch.channels_last
                )
                return m.image_decoder(f).contiguous()

        slips = {
            "heatmaps at the encoder's current points f_t; the decoder draws around the "
            "predicted points f^_{t+1}": decoded(heatmap(points, fs, cfg.heatmap_width)),
            "no heatmaps: the feature maps are weighted by heatmaps of the predicted points": (
                decoded(None)
            ),
            "the width in cells of the 16 x 16 feature map; it is in image units (a fraction of "
            "the image)": decoded(heatmap(predicted, fs, cfg.heatmap_width * fs)),
        }
        for slip, img in slips.items():
            if tuple(img.shape) == tuple(got.shape) and (got - img).abs().max() < 1e-5:
                raise CheckFailed(f"{e} Hint: this looks like {slip}.") from None
        raise


def check_image_decoding(fn, model) -> bool:
    """``fn(model, features, predicted_points) -> image``: the encoder's feature maps (N, K, 16,
    16) weighted by heatmaps of the predicted attention points (N, K, 2), through
    ``model.image_decoder``: the predicted image (N, 3, H, W)."""
    return run_check(
        "the image prediction from heatmaps x feature maps",
        fn,
        lambda f: _check_image_decoding(f, model),
    )
