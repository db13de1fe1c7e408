"""Tactile encoders and decoders: a CNN (the paper's model D) and the fully connected
alternative (the paper's model E).

Paper, Section III-B, "Tactility Data Processing using CNNs". Each finger carries one 4x4 sensor
(XELA XR1944) with 3 axes per element: the pressure (normal) direction and two shear directions.
The two fingers' readings are stacked as C_p = 6 channels of H_p x W_p = 4 x 4, channel
``finger * 3 + axis``, so that the sensor output "can be treated in the same way as an image".
A CNN's weights are shared over taxel positions, which makes its features robust to the puller
shifting between the fingers; the paper notes that a smaller stride raises the sensitivity to such
shifts. Notebook 03 measures both encoders' feature change under a one-taxel shift.

Both encoders end in a linear layer to the same number of ``features`` (then a tanh), so models D
and E differ only in the front end that the paper compares. Decoders mirror them and end in a
sigmoid, for the prediction of the tactility at t+1 in [0, 1].
"""

import torch
from torch import nn

from zipdpl.checks import check_tensor

FINGERS, ROWS, COLS, AXES = 2, 4, 4, 3  # the sensors: 2 fingers x 4 x 4 taxels x (normal, 2 shear)
CHANNELS = FINGERS * AXES  # C_p = 6


def to_channels(readings: torch.Tensor) -> torch.Tensor:
    """Sensor layout (..., finger, row, col, axis) = (..., 2, 4, 4, 3) -> (..., 6, 4, 4).

    Channel ``finger * 3 + axis``: channels 0-2 are finger 0's normal, shear_1, shear_2.
    """
    check_tensor("readings", readings)
    if readings.shape[-4:] != (FINGERS, ROWS, COLS, AXES):
        raise ValueError(
            f"readings: expected trailing shape (2, 4, 4, 3) = (finger, row, col, axis), "
            f"got {tuple(readings.shape)}"
        )
    lead = readings.shape[:-4]
    x = readings.movedim(-1, -3)  # (..., finger, axis, row, col)
    return x.reshape(*lead, CHANNELS, ROWS, COLS)  # (..., 6, 4, 4)


def from_channels(channels: torch.Tensor) -> torch.Tensor:
    """The inverse of ``to_channels``: (..., 6, 4, 4) -> (..., 2, 4, 4, 3)."""
    check_tensor("channels", channels)
    if channels.shape[-3:] != (CHANNELS, ROWS, COLS):
        raise ValueError(
            f"channels: expected trailing shape (6, 4, 4), got {tuple(channels.shape)}"
        )
    lead = channels.shape[:-3]
    x = channels.reshape(*lead, FINGERS, AXES, ROWS, COLS)
    return x.movedim(-3, -1)  # (..., finger, row, col, axis)


class TactileCNNEncoder(nn.Module):
    """(N, 6, 4, 4) -> (N, features): two 3x3 convolutions (the second with ``stride``) + linear.

    ``stride`` 2 (the default) pools the 4x4 taxels to 2x2 cells; 1 keeps all 16 positions, the
    paper's way to raise the sensitivity to where the contact is.
    """

    def __init__(self, features: int = 16, channels: int = 16, stride: int = 2):
        super().__init__()
        if stride not in (1, 2):
            raise ValueError(f"stride: expected 1 or 2, got {stride!r}")
        cells = (ROWS // stride) * (COLS // stride)  # 4 cells at stride 2, 16 at stride 1
        self.conv = nn.Sequential(
            nn.Conv2d(CHANNELS, channels, 3, stride=1, padding=1),  # (N, c, 4, 4)
            nn.ReLU(),
            nn.Conv2d(channels, 2 * channels, 3, stride=stride, padding=1),  # (N, 2c, 2, 2) at 2
            nn.ReLU(),
        )
        self.fc = nn.Linear(2 * channels * cells, features)

    def forward(self, p: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.fc(self.conv(p).flatten(1)))  # (N, features)


class TactileCNNDecoder(nn.Module):
    """(N, features) -> (N, 6, 4, 4) in [0, 1]: linear + transposed convolution + convolution."""

    def __init__(self, features: int = 16, channels: int = 16):
        super().__init__()
        self.channels = channels
        self.fc = nn.Linear(features, 2 * channels * 2 * 2)
        self.deconv = nn.Sequential(
            nn.ReLU(),
            nn.ConvTranspose2d(2 * channels, channels, 4, stride=2, padding=1),  # (N, c, 4, 4)
            nn.ReLU(),
            nn.Conv2d(channels, CHANNELS, 3, padding=1),  # (N, 6, 4, 4)
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        x = self.fc(z).reshape(-1, 2 * self.channels, 2, 2)  # (N, 2c, 2, 2)
        return torch.sigmoid(self.deconv(x))


class TactileFCEncoder(nn.Module):
    """(N, 6, 4, 4) -> (N, features): the flattened 96 readings through two linear layers."""

    def __init__(self, features: int = 16, hidden: int = 64):
        super().__init__()
        self.net = nn.Sequential(
            nn.Flatten(),  # (N, 96)
            nn.Linear(CHANNELS * ROWS * COLS, hidden),
            nn.ReLU(),
            nn.Linear(hidden, features),
        )

    def forward(self, p: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(p))


class TactileFCDecoder(nn.Module):
    """(N, features) -> (N, 6, 4, 4) in [0, 1] through two linear layers."""

    def __init__(self, features: int = 16, hidden: int = 64):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(features, hidden), nn.ReLU(), nn.Linear(hidden, CHANNELS * ROWS * COLS)
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.net(z)).reshape(-1, CHANNELS, ROWS, COLS)


def make_tactile_encoder(kind: str, features: int) -> nn.Module:
    """``kind`` "cnn" (model D) or "fc" (model E)."""
    if kind == "cnn":
        return TactileCNNEncoder(features)
    if kind == "fc":
        return TactileFCEncoder(features)
    raise ValueError(f"tactile_encoder: expected 'cnn' or 'fc', got {kind!r}")


def make_tactile_decoder(kind: str, features: int) -> nn.Module:
    """The decoder matching ``make_tactile_encoder(kind, features)``."""
    if kind == "cnn":
        return TactileCNNDecoder(features)
    if kind == "fc":
        return TactileFCDecoder(features)
    raise ValueError(f"tactile_encoder: expected 'cnn' or 'fc', got {kind!r}")
