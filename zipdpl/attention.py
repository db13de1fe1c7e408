"""Point-based attention: spatial soft argmax (feature maps -> attention points) and heatmaps
(points -> maps).

Paper, Section III-A, "Point-Based Attention Mechanism": a CNN gives feature maps of the camera
image, and soft argmax takes the high-intensity position of each map as an *attention point*.
The image prediction block turns the *predicted attention points* back into heatmaps that weight
the encoder's feature maps.

The coordinate convention, the same everywhere in zipdpl (encoder points, predicted points,
heatmaps, plots):

    a point is (x, y) in [0, 1], x along image columns, y along image rows, in units of the
    *input image*: the centre of pixel (row v, column u) of a W x H image is
    ((u + 0.5) / W, (v + 0.5) / H).

So a point drawn on the camera image at (x * W - 0.5, y * H - 0.5) in matplotlib's pixel
coordinates lands where the model looks. A feature map is smaller than the image after strided or
unpadded convolutions; ``SpatialSoftArgmax`` therefore places each feature cell at the image
position of its receptive field's centre, computed from the convolutions' kernel, stride and
padding (``receptive_field_centres``), not at the map's own (u + 0.5) / W_map grid. For 4x4 kernels
with stride 2 and padding 1 (our encoder) the two grids coincide; for an unpadded 3x3 stack
(64 -> 58) they differ by up to 3 pixels near the edges, the pitfall this convention avoids.

Run ``python -m zipdpl.attention`` for a one-line demonstration on a blob.
"""

from collections.abc import Sequence

import torch
from torch import nn

from zipdpl.checks import check_positive_float, check_positive_int, check_tensor


def receptive_field_centres(size: int, image_size: int, layers: Sequence = ()) -> torch.Tensor:
    """Image-normalised positions of the ``size`` cells of a feature map along one axis.

    Each layer is an ``nn.Conv2d`` or a ``(kernel, stride, padding)`` tuple, applied in order to the
    image. Output cell o of a layer sits over input position o * stride - padding + (kernel - 1) / 2
    (in input cells, centre of cell 0 at 0); composing the layers and normalising with the image
    size gives (position + 0.5) / image_size. With no layers the map is the image grid itself,
    rescaled: (o + 0.5) / size.
    """
    check_positive_int("size", size)
    check_positive_int("image_size", image_size)
    o = torch.arange(size, dtype=torch.float64)
    if not layers:
        return ((o + 0.5) / size).float()
    scale, offset = 1.0, 0.0  # position in image pixels = scale * o + offset
    for layer in reversed(list(layers)):
        k, s, p = _geometry(layer)
        # o_in = o_out * s - p + (k - 1) / 2, composed from the last layer back to the image.
        scale, offset = scale * s, offset * s - p + (k - 1) / 2
    return ((scale * o + offset + 0.5) / image_size).float()


def _geometry(layer) -> tuple[float, float, float]:
    if isinstance(layer, nn.Conv2d):
        if layer.kernel_size[0] != layer.kernel_size[1] or layer.stride[0] != layer.stride[1]:
            raise ValueError(f"layers: expected square kernels and strides, got {layer}")
        if isinstance(layer.padding, str):
            raise ValueError(f"layers: expected numeric padding, got {layer.padding!r}")
        return float(layer.kernel_size[0]), float(layer.stride[0]), float(layer.padding[0])
    if isinstance(layer, tuple | list) and len(layer) == 3:
        return tuple(float(v) for v in layer)
    raise ValueError(f"layers: expected nn.Conv2d or (kernel, stride, padding), got {layer!r}")


class SpatialSoftArgmax(nn.Module):
    """Feature maps (B, K, H, W) -> attention points (B, K, 2) as (x, y) in image units.

    The paper's soft argmax: a softmax over the H*W positions of each map, at ``temperature``,
    then the expected position under it::

        w_k(v, u) = softmax_{v,u}(F_k(v, u) / temperature)
        x_k = sum_{v,u} w_k(v, u) * X(u),   y_k = sum_{v,u} w_k(v, u) * Y(v)

    A temperature near 1 on small activations gives a near-uniform softmax (points collapse to the
    centre); a small one (1e-3) approaches a hard argmax.

    Args:
        temperature: the softmax temperature (> 0).
        image_size: the input image's (H, W); None means the feature map is the image grid.
        layers: the convolutions between image and feature map (see ``receptive_field_centres``).
    """

    def __init__(self, temperature: float = 1.0, image_size=None, layers: Sequence = ()):
        super().__init__()
        self.temperature = check_positive_float("temperature", temperature)
        self.image_size = None if image_size is None else tuple(image_size)
        self.layers = [_geometry(layer) for layer in layers]  # (kernel, stride, padding) tuples
        self._grid_cache: dict = {}

    def extra_repr(self) -> str:
        return f"temperature={self.temperature}, image_size={self.image_size}"

    def grid(self, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The image-normalised x (W,) and y (H,) of the feature map's cells."""
        key = (h, w)
        if key not in self._grid_cache:
            img_h, img_w = self.image_size if self.image_size is not None else (h, w)
            xs = receptive_field_centres(w, img_w, self.layers)
            ys = receptive_field_centres(h, img_h, self.layers)
            self._grid_cache[key] = (xs, ys)
        return self._grid_cache[key]

    def weights(self, features: torch.Tensor) -> torch.Tensor:
        """The softmax weights w_k(v, u) (B, K, H, W), each map summing to 1."""
        check_tensor("features", features, ndim=4)
        b, k, h, w = features.shape
        weights = torch.softmax(features.reshape(b, k, h * w) / self.temperature, dim=-1)
        return weights.reshape(b, k, h, w)  # (B, K, H, W)

    def forward(self, features: torch.Tensor, return_weights: bool = False):
        """The attention points (B, K, 2); with ``return_weights``, (points, the softmax weights
        (B, K, H, W)), so that a caller that needs both computes the softmax once."""
        weights = self.weights(features)  # (B, K, H, W), sums to 1 over (H, W)
        xs, ys = self.grid(*weights.shape[-2:])
        xs, ys = xs.to(weights), ys.to(weights)
        x = (weights.sum(dim=2) * xs).sum(-1)  # (B, K): marginal over rows, then columns
        y = (weights.sum(dim=3) * ys).sum(-1)  # (B, K)
        points = torch.stack([x, y], dim=-1)  # (B, K, 2)
        return (points, weights) if return_weights else points


def grid_sums(weights: torch.Tensor, grid: int) -> torch.Tensor:
    """Softmax weights (B, K, H, W) -> each map's weight summed over grid x grid cells of
    (H / grid) x (W / grid) positions, (B, K, grid, grid); ``grid`` must divide H and W. Not in
    the paper: what ``ModelConfig.map_grid`` gives the LSTM beside the points."""
    b, k, h, w = weights.shape
    if h % grid or w % grid:
        raise ValueError(f"grid: expected a divisor of the maps' {h} x {w} cells, got {grid}")
    return weights.reshape(b, k, grid, h // grid, grid, w // grid).sum((3, 5))


def heatmap(points: torch.Tensor, size, width: float) -> torch.Tensor:
    """Attention points (B, K, 2) -> heatmaps (B, K, H, W) that peak (value 1) at the points.

    An isotropic Gaussian exp(-d^2 / (2 * width^2)), with d the distance in image units (the
    convention above) and ``width`` its standard deviation in the same units (0.05 = 5 % of the
    image). The map's cells are placed on the image grid, cell (v, u) at ((u + 0.5) / W,
    (v + 0.5) / H), which is exactly where our encoder's cells sit.

    Args:
        points: (B, K, 2) in [0, 1].
        size: (H, W) of the maps, or an int for square maps.
        width: the Gaussian's standard deviation, in image units.
    """
    check_tensor("points", points, shape=(None, None, 2))
    h, w = (size, size) if isinstance(size, int) else tuple(size)
    check_positive_int("size[0]", h)
    check_positive_int("size[1]", w)
    width = check_positive_float("width", width)
    xs = (torch.arange(w, device=points.device, dtype=points.dtype) + 0.5) / w  # (W,)
    ys = (torch.arange(h, device=points.device, dtype=points.dtype) + 0.5) / h  # (H,)
    dx2 = (xs - points[..., 0:1]) ** 2  # (B, K, W)
    dy2 = (ys - points[..., 1:2]) ** 2  # (B, K, H)
    return torch.exp(-(dy2.unsqueeze(-1) + dx2.unsqueeze(-2)) / (2 * width**2))  # (B, K, H, W)


if __name__ == "__main__":
    img = torch.zeros(1, 1, 64, 64)
    img[0, 0, 10, 40] = 1.0  # a bright pixel at row 10, column 40
    pt = SpatialSoftArgmax(temperature=1e-3)(img)[0, 0]
    print(f"bright pixel at column 40, row 10 -> point {pt.tolist()}")
    print(f"expected ({(40 + 0.5) / 64:.4f}, {(10 + 0.5) / 64:.4f})")
