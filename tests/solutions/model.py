"""Solutions to the exercises of notebooks/05_the_model_assembled.ipynb (out of the notebook)."""

import torch

from zipdpl.attention import heatmap


def my_lstm_input(points, joints, tactile_features):
    """[f_t (2K: x_1, y_1, x_2, ...), a_t (M), tactile features (D_p)] at every t."""
    b, t = joints.shape[:2]
    parts = [points.reshape(b, t, -1), joints]  # (B, T, 2K), (B, T, M)
    if tactile_features is not None:
        parts.append(tactile_features)  # (B, T, D_p)
    return torch.cat(parts, dim=-1)


def my_decode_image(model, features, predicted_points):
    """Heatmaps of the predicted points (in image units) x the feature maps -> the decoder."""
    maps = heatmap(predicted_points, model.feature_size, model.cfg.heatmap_width)  # (N, K, 16, 16)
    return model.image_decoder(features * maps)  # (N, 3, H, W)
