"""The deep predictive learning model: vision, tactility and joints at t -> their prediction at t+1.

Paper, Section III (Fig. "model architecture"). At time t the model takes the camera image i_t,
the tactility p_t and the joint angles a_t, all scaled to [0, 1], and predicts i_{t+1}, p_{t+1}
and the joints at t+1 (through the softmax transformation S, or as values without it):

    image (3,64,64) --CNN--> trunk --conv--> attention maps --soft argmax--> attention points f_t
                                    \\--conv--> image feature maps ...............................
    tactility (6,4,4) --tactile CNN (or FC)--> tactile features                                 :
    [f_t, a_t, tactile features] --LSTM--> h_t --FC--> predicted attention points f^_{t+1}      :
                                                 \\-FC--> joint logits (M x J, SMT) or joints      :
                                                 \\-FC--> tactile features --decoder--> p^_{t+1}  :
    heatmaps(f^_{t+1}) x image feature maps <..................................................:
        --transposed CNN--> i^_{t+1}

The five models of the paper's Evaluation are ``VARIANTS["A"]`` .. ``VARIANTS["E"]``: configs that
switch SMT and tactility (and the tactile encoder) on and off. ``docs/model.md`` explains the sizes
chosen for the CPU and gives the measured speed (``python -m zipdpl bench model``).

Two entry points that agree (a test checks it to 1e-5):
- ``model(image, tactile, joints)`` over whole sequences (B, T, ...), for training: the CNNs run
  over all B*T frames at once and only the LSTM steps through time;
- ``model.step(image_t, tactile_t, joints_t, state)`` for one time step with a carried state,
  for closed-loop control at 20 Hz.
"""

from dataclasses import dataclass, fields, replace

import torch
from torch import nn

from zipdpl.attention import SpatialSoftArgmax, grid_sums, heatmap
from zipdpl.checks import check_int, check_positive_float, check_positive_int, check_tensor
from zipdpl.smt import SoftmaxTransform
from zipdpl.tactile import CHANNELS, COLS, ROWS, make_tactile_decoder, make_tactile_encoder


@dataclass(frozen=True)
class ModelConfig:
    """Sizes and switches of ``DeepPredictiveModel``; defaults are model D as this project trains
    it: the paper's model D with its joints predicted as a step (``joint_output``), eight attention
    points (``num_points``), the change of the reading beside the reading (``tactile_output``), the
    attention maps' weight on a 2 x 2 grid beside the points (``map_grid``), and second heads that
    predict the points' motion and the image's change (``points_step_head``, ``image_step_head``).
    The paper's own form is ``ModelConfig(**PAPER_FORM)``, named
    "D+joint_output=angle+map_grid=0+num_points=4+..." (its fields one by one: ``PAPER_FORM``)."""

    image_size: int = 64
    """H_i = W_i: the camera image is image_size x image_size x 3 (the paper: 64)."""
    num_points: int = 8
    """Number of attention points (the paper: four points, K = 2 x 4 coordinates; this project's
    recipe: eight, which draw the predicted image below the trial's mean frame where four do not,
    and make the training seeds agree: 84-90 of 90 on five seeds against four points' 74-89;
    docs/research-log.md, "Eight attention points on five training seeds")."""
    joints: int = 8
    """M, joint angles: 7 arm joints + the gripper (the paper: M = 8)."""
    hidden: int = 100
    """Size of the LSTM's state (the recurrent block)."""
    conv_channels: tuple = (8, 16)
    """Channels of the image CNN's two stride-2 convolutions (64 -> 32 -> 16); docs/model.md."""
    encoder_padding: str = "zeros"
    """How the image CNN's three convolutions (the two above and the maps') pad the frame's
    border: "zeros" (PyTorch's default) or "replicate" (not in the paper: the border repeats the
    edge's pixels). With zeros a map can find the border itself, and the trained D's attention
    maps do: of its eight points, two peak on the map's border in every frame of a (iii) trial
    and hardly move (docs/research-log.md, "What the commands read in (iii)"). Measured with
    replicate, not adopted (docs/research-log.md, "Replicated padding in the image CNN")."""
    map_grid: int = 2
    """Not in the paper (0: off, the paper's model; the recipe: 2): the LSTM also takes each
    attention map's softmax weights summed over a map_grid x map_grid grid of cells (K x
    map_grid^2 values beside the K points; map_grid must divide the maps' 16 cells a side). A
    point is the map's centre of mass only, and the shape of what the map finds (the teeth's
    line, how it bends ahead) is lost in it: on unseen trials a linear probe reads the bend of
    the path over the next 4 cm from the eight points of the D shipped before the grid at R^2
    0.02, from the same maps' weights summed over a 4 x 4 grid at 0.42 (``python -m zipdpl
    probe``). The grid reads the maps without their gradient, so that the maps learn from the
    paper's terms alone; passing it (the first form measured) cost (ii) 19 of 150 selection
    trials (docs/research-log.md, "The attention maps on a grid beside the points"). With
    map_grid=2 five training seeds of D open 448 of the 450 evaluation trials (88-90 each;
    without it 438, 84-90) and 441 of the 450 selection trials (without it 432); without SMT
    (models A and C) it costs (ii) (docs/research-log.md, "The grid read without its gradient",
    "The ablation with the grid")."""
    temperature: float = 0.05
    """Soft argmax temperature: smaller is closer to a hard argmax."""
    heatmap_width: float = 0.05
    """Standard deviation of the heatmaps around predicted points, in image units."""
    heatmap_weighting: bool = True
    """Weight the image feature maps by heatmaps of the predicted points (False: use them as is)."""
    feature_encoder: str = "shared"
    """Where the K image feature maps come from. "shared" (this project's reading of the paper's
    figure): one convolution on the image CNN gives the K attention maps and the K feature maps,
    so the image error (g_i) shapes the attention's CNN through the feature maps. "separate" (not
    in the paper's text; the authors' lab library, EIPL's SARNN, builds it so): the feature maps
    come from a CNN of their own (the same layers), and g_i reaches the attention's CNN only
    through the predicted points' heatmaps. Measured with decoder_features, not adopted: the
    image as with the shared CNN, the closed loop no better (docs/research-log.md, "The feature
    maps from a CNN of their own, beside the weighted ones")."""
    decoder_features: bool = False
    """Not in the paper: give the image decoder the K feature maps as they are beside the K
    heatmap-weighted ones (2K channels), so that it can draw the scene away from the points while
    the points still shape the image (with heatmap_weighting). The paper's decoder sees the
    weighted maps only, which leaves it four discs to draw from (docs/research-log.md,
    "What bounds the image")."""
    decoder_features_detached: bool = False
    """Not in the paper; with decoder_features: the maps as they are reach the decoder without
    their gradient, so the image error (g_i) shapes the shared CNN only through the weighted maps,
    as in the paper, while the decoder still draws the scene from them. It asks whether
    decoder_features costs the closed loop through the shared layers (docs/research-log.md, "The
    feature maps beside the weighted ones, detached")."""
    decoder_features_pool: int = 0
    """Not in the paper; with decoder_features: 0 passes the maps as they are at their 16 x 16
    cells; P > 0 averages them over P x P blocks of cells first (P divides 16), so that the
    decoder sees the scene's coarse layout (the bag, the table) from them, and the detail (the
    teeth, the gripper) only through the heatmap-weighted maps at the predicted points. It asks
    whether the decoder can draw the scene and still need the points. Measured, not adopted:
    with P = 4 the image errs by a third less than the recipe's on four seeds, and one of them
    loses (ii) (77 of 90 against 89); P = 2 loses (ii) on one of two (docs/research-log.md, "The
    decoder's own maps, coarse")."""
    points_output: str = "points"
    """What the points head predicts. "points" (the paper): the attention points at t+1
    themselves, f^_{t+1} = sigmoid(y). "step" (not in the paper; as ``joint_output``): their
    motion from the encoder's present points, f^_{t+1} = f_t + points_step_range x (sigmoid(y) -
    0.5), with f_t taken without its gradient (the start of the step, as the joints' and the
    reading's are inputs). The points move about 0.004 of the image per tick (copying f_t errs by
    0.6 px), which the paper's form must rebuild from the LSTM's state every tick
    (docs/research-log.md, "A wider image CNN and the motion of the attention points":
    measured, it errs by as much and draws a worse image)."""
    points_step_range: float = 1.0
    """With points_output="step": the width of the motion the head can express, in image units:
    1 covers +-0.5, the largest jumps of a trained model's points between ticks (an earlier
    shipped D's on nine demos: 0.69 of the image at most, 0.04 at the 99th percentile)."""
    points_step_head: bool = True
    """Not in the paper (the recipe); with points_output="points": a second points head, on the
    LSTM's output without its gradient, predicts the points' motion from the encoder's present
    points, f^_{t+1} = f_t + points_step_range x (sigmoid(y) - 0.5), against the encoder's next
    points without their gradient (``losses.combined_loss``: g_f,step). Its points are the
    prediction that ``python -m zipdpl fit`` measures (``ModelOutput.step_points``); the paper's
    head's (``predicted_points``) keep their place in the heatmaps and in g_f, and the shared layers
    learn exactly as without it. The paper's points do two things at once, the image's heatmaps and
    the prediction of where the attention goes, and the image term pulls them toward where the
    decoder draws best, so they err 6-9x copying the present points (docs/research-log.md, "The
    predictions from heads of their own")."""
    image_step_head: bool = True
    """Not in the paper (the recipe): a second image decoder, on the paper's decoder's input and
    the feature maps as they are, both without their gradient, predicts the change of the image
    from the present frame: i^_{t+1} = clip(i_t + 2 sigmoid(y) - 1, 0, 1), y drawn at half the
    image's size (a 3 x 3 convolution on the 16 x 16 cells, then a transposed one to 32 x 32; each
    2 x 2 block of pixels one change), its last layer zero at the start (copying the frame). Its
    image is the prediction that ``python -m zipdpl fit`` measures (``ModelOutput.step_image``);
    the paper's decoder's (``image``) stays in g_i as the paper has it, and the shared layers
    learn exactly as without it (the same reason and entry as ``points_step_head``)."""
    use_smt: bool = True
    """Predict joints through the softmax transformation (else as values with an MSE loss)."""
    bins: int = 1000
    """J, SMT neurons per joint (the paper: 1000)."""
    sigma: float = 0.1
    """SMT's sigma, which divides the squared distance (the paper: 0.1)."""
    use_tactile: bool = True
    """Take and predict tactility (without it the model neither takes nor predicts it)."""
    tactile_encoder: str = "cnn"
    """"cnn" (model D) or "fc" (model E): how tactile features are extracted."""
    tactile_features: int = 16
    """Size of the tactile feature vector fed to the LSTM."""
    tactile_output: str = "step"
    """What the tactile decoder predicts. "reading" (the paper): the tactility at t+1 itself, the
    decoder's sigmoid y in [0, 1]. "step" (this project's recipe, not in the paper; as
    ``joint_output``): the change from the present reading, p^_{t+1} = p_t + tactile_step_range x
    (y - 0.5), with the reading head and detached (the two fields below). The readings change
    little from tick to tick (copying p_t errs by about 0.015 N per taxel and axis, where a
    scaled unit of the normal axis is 8.6 N), which the reading form must rebuild through the
    tactile features and the LSTM every tick; docs/training.md measures both."""
    tactile_step_range: float = 1.0
    """With tactile_output="step": the width of the changes the decoder can express, in scaled
    units: 1 covers changes of +-0.5 (the demos' largest per tick and taxel: 0.6 at the 99th
    percentile, onsets of contact)."""
    tactile_reading_head: bool = True
    """Not in the paper (the recipe); with tactile_output="step": a second tactile decoder, on the
    same tactile code of the LSTM, predicts the reading at t+1 itself (the paper's form), and its
    error joins the loss beside the step's (``losses.combined_loss``: g_p + g_p,reading). The
    prediction stays the step's. The reading asks the shared layers to carry where the contact
    is, which the step, a nudge of the present reading, does not (docs/research-log.md, "The
    change of the reading with the recipe's heatmaps")."""
    tactile_step_detached: bool = True
    """Not in the paper (the recipe); with tactile_reading_head: the step's decoder reads the
    tactile code without its gradient, so the shared layers learn from the reading's error alone,
    as the paper's model does, and the change of the reading is predicted from what they learn
    for it. With it the predicted tactility errs 1.03-1.08x copying the present reading, where the
    paper's form errs 12-15x, and the closed loop keeps the reading form's (docs/research-log.md,
    "The change of the reading, detached"; the paper's form: ``PAPER_TACTILE``)."""
    joint_output: str = "step"
    """What the joint head predicts. "step" (this project's recipe, not in the paper): the step
    from the present joints, a^_{t+1} = a_t + step_range x (y - 0.5), where y in [0, 1] is what
    the head gives (SMT-decoded, or a sigmoid without SMT). "angle" (the paper): the joints at
    t+1 themselves. A model that predicts the angle must rebuild the present pose from its inputs
    every tick; the step form tracks the arm by construction (docs/training.md measures both).
    The same switch serves all five models."""
    step_range: float = 0.1
    """With joint_output="step": the width of the steps the head can express, in scaled units
    ([0, 1] over the demos' span): 0.1 covers steps of +-0.05, above the demos' largest step
    per tick (0.045 of the span, joint 5) and room to pull a noisy input back."""

    def __post_init__(self):
        for f in fields(self):  # a switch is True or False: "foo" from a --set would read as True
            value = getattr(self, f.name)
            if f.type in (bool, "bool") and not isinstance(value, bool):
                raise ValueError(f"{f.name}: expected True or False, got {value!r}")
        for name in ("image_size", "num_points", "joints", "hidden", "bins", "tactile_features"):
            check_positive_int(name, getattr(self, name))
        check_int("bins", self.bins, 2)
        if self.image_size % 4:
            raise ValueError(f"image_size: expected a multiple of 4, got {self.image_size!r}")
        if not isinstance(self.conv_channels, tuple | list) or len(self.conv_channels) != 2:
            raise ValueError(f"conv_channels: expected two ints, got {self.conv_channels!r}")
        for c in self.conv_channels:
            check_positive_int("conv_channels", c)
        check_int("map_grid", self.map_grid, 0)
        if self.map_grid and (self.image_size // 4) % self.map_grid:
            raise ValueError(
                f"map_grid: the attention maps are {self.image_size // 4} x "
                f"{self.image_size // 4} cells; expected 0 or a divisor of {self.image_size // 4}, "
                f"got {self.map_grid!r}"
            )
        for name in ("temperature", "heatmap_width", "sigma"):
            check_positive_float(name, getattr(self, name))
        if self.encoder_padding not in ("zeros", "replicate"):
            raise ValueError(
                f"encoder_padding: expected 'zeros' or 'replicate', got {self.encoder_padding!r}"
            )
        if self.tactile_encoder not in ("cnn", "fc"):
            raise ValueError(
                f"tactile_encoder: expected 'cnn' or 'fc', got {self.tactile_encoder!r}"
            )
        if self.joint_output not in ("angle", "step"):
            raise ValueError(f"joint_output: expected 'angle' or 'step', got {self.joint_output!r}")
        check_positive_float("step_range", self.step_range)
        if self.tactile_output not in ("reading", "step"):
            raise ValueError(
                f"tactile_output: expected 'reading' or 'step', got {self.tactile_output!r}"
            )
        check_positive_float("tactile_step_range", self.tactile_step_range)
        if self.points_output not in ("points", "step"):
            raise ValueError(
                f"points_output: expected 'points' or 'step', got {self.points_output!r}"
            )
        check_positive_float("points_step_range", self.points_step_range)
        if self.points_step_head and self.points_output != "points":
            raise ValueError(
                "points_step_head: the second head predicts the motion beside the paper's points; "
                f"expected points_output='points', got {self.points_output!r} (pass "
                "points_step_head=False with it)"
            )
        if self.tactile_reading_head and not (self.use_tactile and self.tactile_output == "step"):
            raise ValueError(
                "tactile_reading_head: the second decoder predicts the reading beside the step; "
                "expected use_tactile=True and tactile_output='step'"
            )
        if self.tactile_step_detached and not self.tactile_reading_head:
            raise ValueError(
                "tactile_step_detached: the shared layers then learn from the second decoder's "
                "reading alone; expected tactile_reading_head=True"
            )
        if self.feature_encoder not in ("shared", "separate"):
            raise ValueError(
                f"feature_encoder: expected 'shared' or 'separate', got {self.feature_encoder!r}"
            )
        if self.decoder_features and not self.heatmap_weighting:
            raise ValueError(
                "decoder_features: the unweighted feature maps beside the weighted ones need "
                "heatmap_weighting=True (without it the decoder already sees them as they are)"
            )
        check_int("decoder_features_pool", self.decoder_features_pool, 0)
        if self.decoder_features_pool:
            if not self.decoder_features:
                raise ValueError(
                    "decoder_features_pool: pools the maps as they are beside the weighted ones; "
                    "expected decoder_features=True"
                )
            if (self.image_size // 4) % self.decoder_features_pool:
                raise ValueError(
                    f"decoder_features_pool: the maps are {self.image_size // 4} cells a side; "
                    f"expected 0 or a divisor of {self.image_size // 4}, got "
                    f"{self.decoder_features_pool!r}"
                )
        if self.decoder_features_detached and not self.decoder_features:
            raise ValueError(
                "decoder_features_detached: detaches the maps as they are beside the weighted "
                "ones; expected decoder_features=True"
            )

    @property
    def grid_inputs(self) -> int:
        """K G^2: the LSTM's input columns for the grid (``map_grid``; 0 without it), which come
        after the paper's 2K + M [+ D_p]."""
        return self.num_points * self.map_grid**2

    def differences(self, base: "ModelConfig | None" = None) -> dict:
        """The fields that differ from ``base`` (default: the defaults, model D), for printing a
        variant."""
        base = ModelConfig() if base is None else base
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if getattr(self, f.name) != getattr(base, f.name)
        }


PAPER_TACTILE = dict(
    tactile_output="reading", tactile_reading_head=False, tactile_step_detached=False
)
"""The paper's tactile decoder: the reading at t+1 itself, one decoder (what a model without
tactility has too, where the three fields mean nothing)."""
PAPER_HEADS = dict(points_step_head=False, image_step_head=False)
"""The paper's prediction heads alone: without the second heads of the points' motion and the
image's change."""
PAPER_FORM = dict(joint_output="angle", num_points=4, map_grid=0, **PAPER_TACTILE, **PAPER_HEADS)
"""The fields in which this project's recipe departs from the paper's model (``ModelConfig``)."""
UNNAMED = tuple(PAPER_HEADS)
"""Fields that ``model_name`` leaves out: each adds a prediction from the shared layers without
their gradient, so a run with or without it trains the same model bit for bit and acts alike
(tests/test_train.py); the committed A-E of before the second heads keep their names. A
checkpoint's config says which heads it has."""

# The paper's Evaluation, models (A)-(E), each with the recipe's fields of ``ModelConfig``'s
# defaults (the tactile decoder's where it has tactility).
VARIANTS: dict[str, ModelConfig] = {
    "A": ModelConfig(use_smt=False, use_tactile=False, **PAPER_TACTILE),  # base: the 2021 model
    "B": ModelConfig(use_smt=True, use_tactile=False, **PAPER_TACTILE),  # SMT, no tactility
    "C": ModelConfig(use_smt=False, use_tactile=True),  # with tactility (CNN), without SMT
    "D": ModelConfig(use_smt=True, use_tactile=True, tactile_encoder="cnn"),  # ours
    "E": ModelConfig(use_smt=True, use_tactile=True, tactile_encoder="fc"),  # tactility via FC
}


def nearest_variant(cfg: "ModelConfig | str") -> tuple[str, dict]:
    """A model given as "A".."E" or as a ``ModelConfig`` -> (the nearest of the paper's models, the
    fields ``cfg`` changes in it). The paper's models are told apart by SMT and tactility
    (``use_smt``, ``use_tactile``): the nearest is one with the same two, with the fewest differing
    fields (ties go to D, then A-E), the fields of ``UNNAMED`` left out. So
    ``ModelConfig(num_points=4)`` is ("D", {"num_points": 4}) and the paper's form of D,
    ``ModelConfig(**PAPER_FORM)``, is D with the fields of ``PAPER_FORM``."""
    if isinstance(cfg, str):
        get_variant(cfg)  # checks the name
        return cfg, {}
    if not isinstance(cfg, ModelConfig):
        raise ValueError(f"cfg: expected a model name 'A'..'E' or a ModelConfig, got {cfg!r}")
    best = None
    for name in ["D", *sorted(set(VARIANTS) - {"D"})]:
        v = VARIANTS[name]
        if (v.use_smt, v.use_tactile) != (cfg.use_smt, cfg.use_tactile):
            continue
        diff = {k: x for k, x in cfg.differences(v).items() if k not in UNNAMED}
        if best is None or len(diff) < len(best[1]):
            best = (name, diff)
    return best


def model_name(cfg: "ModelConfig | str") -> str:
    """The one name of a model, for checkpoints, training runs and table rows: the nearest of
    the paper's models and what ``cfg`` changes in it (``nearest_variant``), e.g. "D",
    "D+num_points=4" (the paper's four points), "D+joint_output=angle" (the paper's own joint
    output)."""
    variant, overrides = nearest_variant(cfg)
    return variant + "".join(f"+{k}={v}" for k, v in sorted(overrides.items()))


def get_variant(name: str, **overrides) -> ModelConfig:
    """``VARIANTS[name]`` with any field overridden, e.g. ``get_variant("D", num_points=4)``."""
    if name not in VARIANTS:
        raise ValueError(f"variant: expected one of {sorted(VARIANTS)}, got {name!r}")
    return replace(VARIANTS[name], **overrides)


@dataclass
class ModelOutput:
    """Predictions for t+1 from inputs at t. Shapes for ``forward``; ``step`` drops the T axis."""

    image: torch.Tensor
    """(B, T, 3, H, W) predicted image at t+1, in [0, 1]: the paper's decoder's (g_i's)."""
    tactile: torch.Tensor | None
    """(B, T, 6, 4, 4) predicted tactility at t+1, in [0, 1]; None without tactility."""
    joints: torch.Tensor
    """(B, T, M) predicted joints at t+1 in [0, 1] (SMT-decoded where SMT is on)."""
    joint_logits: torch.Tensor | None
    """(B, T, M, J) logits over SMT bins where SMT is on, else None."""
    joint_code: torch.Tensor
    """(B, T, M) the joint head's own value in [0, 1], what its loss compares: the joints
    themselves (joint_output="angle"), or 0.5 + step / step_range ("step")."""
    step_origin: torch.Tensor | None
    """(B, T, M) the joints a_t the step starts from (joint_output="step"), else None."""
    step_range: float | None
    """``ModelConfig.step_range`` with joint_output="step", else None."""
    points: torch.Tensor
    """(B, T, K, 2) attention points of the encoder at t, (x, y) in image units."""
    predicted_points: torch.Tensor
    """(B, T, K, 2) predicted attention points for t+1: the paper's points head's, where the
    image's heatmaps are drawn (g_f's)."""
    state: tuple
    """The LSTM state (h, c), each (1, B, hidden), after the last step."""
    tactile_reading: torch.Tensor | None = None
    """(B, T, 6, 4, 4) with ``ModelConfig.tactile_reading_head`` (not in the paper): the second
    decoder's reading at t+1, in [0, 1], a training target only; else None."""
    step_points: torch.Tensor | None = None
    """(B, T, K, 2) with ``ModelConfig.points_step_head`` (not in the paper): the attention points
    for t+1 as the second head predicts them, the encoder's present points plus their motion;
    else None. Where it is, it is the model's prediction of the points (``prediction``)."""
    step_image: torch.Tensor | None = None
    """(B, T, 3, H, W) with ``ModelConfig.image_step_head`` (not in the paper): the image at t+1 as
    the second decoder predicts it, the present frame plus its change, in [0, 1]; else None.
    Where it is, it is the model's prediction of the image (``prediction``)."""

    #: the fields with a time axis (``step`` drops it; zipdpl/bench.py stacks steps along it)
    PER_TICK = (
        "image", "tactile", "joints", "joint_logits", "joint_code", "step_origin", "points",
        "predicted_points", "tactile_reading", "step_points", "step_image",
    )  # fmt: skip

    def to(self, device) -> "ModelOutput":
        """These outputs with every tensor (the LSTM state's too) on ``device``: a model's on a
        GPU brought back to the CPU (zipdpl/train.py's validation)."""
        moved = {f: getattr(self, f) for f in self.PER_TICK}
        moved = {f: None if v is None else v.to(device) for f, v in moved.items()}
        state = tuple(s.to(device) for s in self.state)
        return ModelOutput(**moved, step_range=self.step_range, state=state)

    def prediction(self, name: str) -> torch.Tensor:
        """The model's prediction of the image ("image") or of the attention points ("points"):
        the second head's where the model has one (``step_image``, ``step_points``), else the
        paper's (``image``, ``predicted_points``)."""
        paper, step = {
            "image": ("image", "step_image"),
            "points": ("predicted_points", "step_points"),
        }[name]
        return getattr(self, paper) if getattr(self, step) is None else getattr(self, step)


def image_cnn(cfg: ModelConfig, out_channels: int) -> tuple:
    """The image CNN's three convolutions, drawn in order: two 4x4 with stride 2 (64 -> 32 ->
    16, ``conv_channels``) and a 3x3 to ``out_channels`` maps of 16 x 16 cells, all padded by
    ``encoder_padding`` (docs/model.md)."""
    c1, c2, pad = *cfg.conv_channels, cfg.encoder_padding
    return (
        nn.Conv2d(3, c1, 4, stride=2, padding=1, padding_mode=pad),  # (N, c1, 32, 32)
        nn.Conv2d(c1, c2, 4, stride=2, padding=1, padding_mode=pad),  # (N, c2, 16, 16)
        nn.Conv2d(c2, out_channels, 3, padding=1, padding_mode=pad),  # (N, out, 16, 16)
    )


class DeepPredictiveModel(nn.Module):
    """The paper's model and its ablations, selected by ``ModelConfig`` (see ``VARIANTS``)."""

    def __init__(self, cfg: ModelConfig | None = None):
        super().__init__()
        cfg = ModelConfig() if cfg is None else cfg
        if not isinstance(cfg, ModelConfig):
            raise ValueError(f"cfg: expected a ModelConfig, got {type(cfg).__name__}")
        self.cfg = cfg
        k, c2 = cfg.num_points, cfg.conv_channels[1]
        self.feature_size = cfg.image_size // 4  # 64 -> 16 after two stride-2 convolutions

        # --- image feature extraction + attention point extraction (paper: CNN + soft argmax) ---
        # One convolution gives both the K attention maps (for soft argmax) and the K image
        # feature maps (weighted by heatmaps for the image prediction): (N, 2K, 16, 16).
        conv1, conv2, maps = image_cnn(cfg, 2 * k)
        # plumbing: the trunk registered before the maps, the order of the parameters that the
        # optimizer states of runs hold
        self.trunk = nn.Sequential(conv1, nn.ReLU(inplace=True), conv2, nn.ReLU(inplace=True))
        self.maps = maps
        self.soft_argmax = SpatialSoftArgmax(
            cfg.temperature,
            image_size=(cfg.image_size, cfg.image_size),
            layers=[conv1, conv2, self.maps],
        )

        # Plumbing: the modules that are not in the paper draw their initial weights after all of
        # the paper's (``_draw_extras``), so that one training seed starts the paper's modules
        # from the same weights whatever the settings: two settings then compare seed by seed.
        # --- tactility data processing (paper: CNN; model E: FC) ---
        if cfg.use_tactile:
            self.tactile_encoder = make_tactile_encoder(cfg.tactile_encoder, cfg.tactile_features)
            if cfg.tactile_reading_head:
                # not in the paper: the reading's decoder takes the paper's decoder's draws (it
                # predicts what the paper's predicts); the step's beside it is drawn last
                self.register_module("tactile_decoder", None)  # keeps the parameters' order
                reading_decoder = make_tactile_decoder(cfg.tactile_encoder, cfg.tactile_features)
            else:
                self.tactile_decoder = make_tactile_decoder(
                    cfg.tactile_encoder, cfg.tactile_features
                )
            self.tactile_head = nn.Linear(cfg.hidden, cfg.tactile_features)
            if cfg.tactile_reading_head:
                self.tactile_reading_decoder = reading_decoder

        # --- recurrent block (LSTM) and prediction heads ---
        n_in = 2 * k + cfg.joints + (cfg.tactile_features if cfg.use_tactile else 0)
        self.lstm = nn.LSTM(n_in, cfg.hidden, batch_first=True)
        self.points_head = nn.Linear(cfg.hidden, 2 * k)
        if cfg.use_smt:
            self.smt = SoftmaxTransform(cfg.bins, cfg.sigma)
            self.joint_head = nn.Linear(cfg.hidden, cfg.joints * cfg.bins)  # J logits per joint
        else:
            self.joint_head = nn.Linear(cfg.hidden, cfg.joints)

        # --- image prediction (paper: heatmaps x feature maps -> transposed CNN) ---
        first = nn.ConvTranspose2d(k, c2, 4, stride=2, padding=1)  # (N, c2, 32, 32)
        if cfg.decoder_features:  # not in the paper: 2K input channels, the maps as is second
            weighted = first
            first = nn.utils.skip_init(nn.ConvTranspose2d, 2 * k, c2, 4, stride=2, padding=1)
            with torch.no_grad():  # the weighted maps' rows: the paper's draws
                first.weight[:k] = weighted.weight
                first.bias.copy_(weighted.bias)
        self.image_decoder = nn.Sequential(
            first,
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c2, 3, 4, stride=2, padding=1),  # (N, 3, 64, 64)
            nn.Sigmoid(),
        )
        self._draw_extras()
        # Plumbing: NHWC ("channels last") layout makes these small-channel convolutions about
        # 1.5-2x faster on CPU (docs/model.md); the layout changes no result.
        self.to(memory_format=torch.channels_last)

    def _draw_extras(self) -> None:
        """Plumbing: draw the initial weights of what is not in the paper, after the paper's."""
        cfg, k = self.cfg, self.cfg.num_points
        if cfg.use_tactile and cfg.tactile_reading_head:  # the step's decoder
            self.tactile_decoder = make_tactile_decoder(cfg.tactile_encoder, cfg.tactile_features)
        if cfg.decoder_features:  # the decoder's rows for the maps as they are
            first = self.image_decoder[0]
            # a layer of their own, initialised as torch initialises any (its fan-in, c2 x 4 x 4,
            # is the whole layer's)
            as_is = nn.ConvTranspose2d(k, first.out_channels, 4, stride=2, padding=1, bias=False)
            with torch.no_grad():
                first.weight[k:] = as_is.weight  # (K, c2, 4, 4)
        if cfg.map_grid:  # the LSTM's input columns for the grid, after the paper's columns
            paper, extra = self.lstm, cfg.grid_inputs
            with torch.random.fork_rng():  # its own draws are all overwritten below
                lstm = nn.LSTM(paper.input_size + extra, cfg.hidden, batch_first=True)
            bound = 1.0 / cfg.hidden**0.5  # torch's own initialisation of an LSTM's weights
            with torch.no_grad():
                for name, w in paper.named_parameters():
                    if name != "weight_ih_l0":
                        getattr(lstm, name).copy_(w)
                lstm.weight_ih_l0[:, : paper.input_size] = paper.weight_ih_l0
                lstm.weight_ih_l0[:, paper.input_size :].uniform_(-bound, bound)
            self.lstm = lstm
        if cfg.feature_encoder == "separate":  # the feature maps' own CNN, drawn last of all
            f1, f2, f3 = image_cnn(cfg, k)  # the same layers, K maps: (N, K, 16, 16)
            relu = nn.ReLU(inplace=True)
            self.feature_cnn = nn.Sequential(f1, relu, f2, relu, f3)
            # the shared convolution keeps the attention maps only: its first K rows, the
            # paper's draws
            c2, pad = cfg.conv_channels[1], cfg.encoder_padding
            maps = nn.utils.skip_init(nn.Conv2d, c2, k, 3, padding=1, padding_mode=pad)
            with torch.no_grad():
                maps.weight.copy_(self.maps.weight[:k])
                maps.bias.copy_(self.maps.bias[:k])
            self.maps = maps
        if cfg.points_step_head:  # the points' motion, from h without its gradient
            self.points_step = nn.Linear(cfg.hidden, 2 * k)
        if cfg.image_step_head:  # the image's change, from the decoder's input without gradient
            c2 = cfg.conv_channels[1]
            first = self.image_decoder[0]
            last = nn.ConvTranspose2d(c2, 3, 4, stride=2, padding=1)  # 16 -> 32 cells
            nn.init.zeros_(last.weight)  # a change of nothing at the start: copying the frame
            nn.init.zeros_(last.bias)
            # plumbing: the change is drawn at half the image's size, so that the head's work
            # over every frame of a batch stays small (docs/performance.md)
            self.image_step_decoder = nn.Sequential(
                nn.Conv2d(first.in_channels + k, c2, 3, padding=1),  # (N, c2, 16, 16)
                nn.ReLU(inplace=True),
                last,  # (N, 3, 32, 32)
            )

    # ------------------------------------------------------------------------------------------
    def attention_maps(self, image: torch.Tensor) -> torch.Tensor:
        """Where the attention points look: frames (N, 3, H, W) -> softmax weights (N, K, 16, 16).

        Each map sums to 1; its expectation over the cells' image positions is the attention point
        (``forward``'s ``points``). For plots; the heatmap's grid is ``soft_argmax.grid(16, 16)``.
        """
        s = self.cfg.image_size
        check_tensor("image", image, shape=(None, 3, s, s), unit_range=True)
        maps = self._image_maps(image)  # (N, 2K, 16, 16)
        return self.soft_argmax.weights(maps[:, : self.cfg.num_points])  # (N, K, 16, 16)

    def forward(self, image, tactile, joints, state=None) -> ModelOutput:
        """Whole sequences: image (B,T,3,H,W), tactile (B,T,6,4,4) or None, joints (B,T,M).

        The joints taken at every t are the data's (teacher forcing, as the paper). Training on
        the model's own joint predictions instead was measured and not adopted:
        zipdpl/research/feedback.py.
        """
        b, t = self.check_inputs(image, tactile, joints, sequence=True)
        return self._run(image, tactile, joints, state, b, t)

    def step(self, image, tactile, joints, state=None, predict: bool = True) -> ModelOutput:
        """One time step: image (B,3,H,W), tactile (B,6,4,4) or None, joints (B,M); carried state.

        Returns the same fields as ``forward`` without the T axis; pass ``out.state`` back in
        (``state=None`` starts from a zero state). ``predict=False``: the joints, the attention
        points and the state alone, the image's, tactility's and points' predictions None (what
        a controller acts on, without the decoders' work; the same joints and state).
        """
        b, _ = self.check_inputs(image, tactile, joints, sequence=False)
        tactile = tactile.unsqueeze(1) if tactile is not None else None
        out = self._run(image.unsqueeze(1), tactile, joints.unsqueeze(1), state, b, 1, predict)
        for f in ModelOutput.PER_TICK:
            v = getattr(out, f)
            setattr(out, f, None if v is None else v.squeeze(1))
        return out

    # --- the paper's method, over (B, T) at once ----------------------------------------------
    def _image_maps(self, frames):
        """Frames (N, 3, H, W) -> the CNN's K attention maps and K feature maps (N, 2K, 16, 16)."""
        frames = frames.contiguous(memory_format=torch.channels_last)
        maps = self.maps(self.trunk(frames))  # (N, 2K, 16, 16); (N, K, 16, 16) with "separate"
        if self.cfg.feature_encoder == "separate":  # not in the paper's text: their own CNN
            maps = torch.cat([maps, self.feature_cnn(frames)], 1)  # (N, 2K, 16, 16)
        # .contiguous(): default layout from here to the decoder (see the note on layouts below).
        return maps.contiguous()

    def _run(self, image, tactile, joints, state, b, t, predict=True) -> ModelOutput:
        x, points, features = self.encode(image, tactile, joints)
        # plumbing: the LSTM in float32 under bfloat16 autocast too (oneDNN has no bfloat16 LSTM
        # on CPUs without native bfloat16; TrainConfig.precision); a no-op otherwise
        with torch.autocast(x.device.type, enabled=False):
            h, state = self.lstm(x.float(), state)  # h: (B, T, hidden), over all T at once
        return self.decode(h, state, points, features, joints, tactile, image, predict)

    # ``encode`` and ``decode`` are the two halves of ``forward`` around the LSTM, public so that
    # a study can step the LSTM between them itself (zipdpl/research/feedback.py).
    def encode(self, image, tactile, joints):
        """Inputs at t, image (B, T, 3, H, W), tactile (B, T, 6, 4, 4) or None, joints (B, T, M)
        -> the LSTM's input x (B, T, 2K + M [+ D_p] [+ K G^2]), the attention points (N, K, 2)
        and the image feature maps (N, K, 16, 16), N = B*T."""
        cfg, k = self.cfg, self.cfg.num_points
        b, t = joints.shape[:2]
        n, s = b * t, cfg.image_size

        # Point-based attention: CNN feature maps -> soft argmax -> attention points.
        maps = self._image_maps(image.reshape(n, 3, s, s))  # (N, 2K, 16, 16), N = B*T
        attention_maps, features = maps[:, :k], maps[:, k:]  # (N, K, 16, 16) each
        # points (N, K, 2); with the grid (below) the softmax weights too, computed once
        points, w = self.soft_argmax(attention_maps, return_weights=True)

        # Recurrent block: [points, joints, tactile features] at t -> hidden state h_t.
        lstm_in = [points.reshape(b, t, 2 * k), joints]  # (B, T, 2K), (B, T, M)
        if cfg.use_tactile:
            tac = self.tactile_encoder(tactile.reshape(n, CHANNELS, ROWS, COLS))  # (N, D_p)
            lstm_in.append(tac.reshape(b, t, -1))  # (B, T, D_p)
        if cfg.map_grid:  # not in the paper: the maps' weight on a G x G grid, G = map_grid
            # read without their gradient: the maps learn from the paper's terms only, as in the
            # paper
            grid = grid_sums(w.detach(), cfg.map_grid)  # (N, K, G, G); w sums to 1 per map
            lstm_in.append(grid.reshape(b, t, cfg.grid_inputs))  # (B, T, K G^2)
        x = torch.cat(lstm_in, dim=-1)  # (B, T, 2K + M [+ D_p] [+ K G^2])
        return x, points, features

    def decode(
        self, h, state, points, features, joints, tactile=None, image=None, predict=True
    ) -> ModelOutput:
        """The LSTM's output h (B, T, hidden) and final ``state``, with ``encode``'s points and
        feature maps -> the predictions for t+1 (``ModelOutput``). ``joints``: the input joints
        (B, T, M), where the step starts (joint_output="step"); ``tactile``: the input tactility
        (B, T, 6, 4, 4), where its change starts (tactile_output="step"; else unused);
        ``image``: the input frames (B, T, 3, H, W), where the image's change starts
        (image_step_head; else unused); ``predict=False``: the joints alone (``step``)."""
        b, t = h.shape[:2]
        cfg, n, k = self.cfg, b * t, self.cfg.num_points
        s = cfg.image_size
        # Heads: predicted joints (M values, or M x J logits with SMT), attention points and
        # tactile features for t+1.
        code, joint_logits = self.joint_code(h)
        pred_joints = self.joints_from_code(code, joints)  # (B, T, M)
        origin = joints if cfg.joint_output == "step" else None
        points = points.reshape(b, t, k, 2)  # (B, T, K, 2)
        if not predict:  # plumbing: a controller's tick, the joints alone
            return ModelOutput(
                image=None, tactile=None, joints=pred_joints, joint_logits=joint_logits,
                joint_code=code, step_origin=origin,
                step_range=cfg.step_range if origin is not None else None, points=points,
                predicted_points=None, state=state,
            )  # fmt: skip
        predicted_points = torch.sigmoid(self.points_head(h)).reshape(b, t, k, 2)  # (B, T, K, 2)
        if cfg.points_output == "step":  # not in the paper: the motion from the present points
            predicted_points = self.points_from_step(points, predicted_points)
        step_points = None
        if cfg.points_step_head:  # not in the paper: the motion, from h without its gradient
            y = torch.sigmoid(self.points_step(h.detach())).reshape(b, t, k, 2)
            step_points = self.points_from_step(points, y)  # (B, T, K, 2)
        pred_tactile = reading = None
        if cfg.use_tactile:
            z = torch.tanh(self.tactile_head(h)).reshape(n, -1)  # (N, D_p)
            # not in the paper (tactile_step_detached): the step's decoder without z's gradient
            z_step = z.detach() if cfg.tactile_step_detached else z
            y = self.tactile_decoder(z_step).reshape(b, t, CHANNELS, ROWS, COLS)  # in [0, 1]
            pred_tactile = self.tactile_from_code(y, tactile)  # (B, T, 6, 4, 4)
            if cfg.tactile_reading_head:  # not in the paper: the reading itself, (B, T, 6, 4, 4)
                reading = self.tactile_reading_decoder(z).reshape(b, t, CHANNELS, ROWS, COLS)

        # Image prediction: heatmaps of the predicted points weight the encoder's feature maps.
        maps_as_they_are = features  # (N, K, 16, 16), for the image's change (image_step_head)
        if cfg.heatmap_weighting:
            maps = heatmap(predicted_points.reshape(n, k, 2), self.feature_size, cfg.heatmap_width)
            weighted = features * maps  # (N, K, 16, 16)
            # not in the paper (decoder_features): the maps as they are beside: (N, 2K, 16, 16),
            # without their gradient with decoder_features_detached
            if cfg.decoder_features:
                as_is = features.detach() if cfg.decoder_features_detached else features
                if cfg.decoder_features_pool:  # each P x P block of cells its mean
                    p = cfg.decoder_features_pool
                    coarse = nn.functional.avg_pool2d(as_is, p)  # (N, K, 16/P, 16/P)
                    as_is = coarse.repeat_interleave(p, 2).repeat_interleave(p, 3)  # 16 x 16
                features = torch.cat([weighted, as_is], 1)
            else:
                features = weighted
        features = features.contiguous(memory_format=torch.channels_last)
        pred_image = self.image_decoder(features).contiguous()  # (N, 3, H, W)
        pred_image = pred_image.reshape(b, t, 3, s, s)  # (B, T, 3, H, W)
        step_image = None
        if cfg.image_step_head:  # not in the paper: the change, from inputs without gradient
            if image is None:
                raise ValueError(
                    "image: image_step_head predicts the change from the present frame; "
                    "expected the input frames (B, T, 3, H, W), got None"
                )
            step_in = torch.cat([features.detach(), maps_as_they_are.detach()], 1)
            step_in = step_in.contiguous(memory_format=torch.channels_last)  # (N, C + K, 16, 16)
            y = self.image_step_decoder(step_in).contiguous()  # (N, 3, H/2, W/2)
            change = 2 * torch.sigmoid(y) - 1  # in (-1, 1); exactly 0 where y is 0
            # each 2 x 2 block of pixels one change (nearest: its backward is a cheap sum)
            change = nn.functional.interpolate(change, size=(s, s), mode="nearest")
            step_image = (image + change.reshape(b, t, 3, s, s)).clamp(0.0, 1.0)  # (B, T, 3, H, W)
        # A note on layouts (plumbing): the convolutions run on channels-last tensors, everything
        # else on the default layout. Each switch is an explicit .contiguous(...), whose backward
        # converts the gradient too, so that no convolution meets a gradient in the other layout
        # (which costs it 2-3x). docs/model.md has the measurements.

        return ModelOutput(
            image=pred_image,
            tactile=pred_tactile,
            joints=pred_joints,
            joint_logits=joint_logits,
            joint_code=code,
            step_origin=origin,
            step_range=cfg.step_range if origin is not None else None,
            points=points,
            predicted_points=predicted_points,
            state=state,
            tactile_reading=reading,
            step_points=step_points,
            step_image=step_image,
        )

    def points_from_step(self, points, y):
        """Not in the paper: the head's value y (B, T, K, 2) in [0, 1] -> the points at t+1 as a
        motion from the encoder's present ``points`` f_t (taken without their gradient):
        f^_{t+1} = f_t + points_step_range x (y - 0.5) (points_output="step", points_step_head)."""
        return points.detach() + self.cfg.points_step_range * (y - 0.5)

    def joints_from_code(self, code, joints):
        """The head's value y (..., M) -> the predicted joints at t+1: y itself
        (joint_output="angle", the paper), or, not in the paper, the step from the present
        ``joints`` a_t: a^_{t+1} = a_t + step_range x (y - 0.5) (joint_output="step")."""
        if self.cfg.joint_output == "step":
            return joints + self.cfg.step_range * (code - 0.5)
        return code

    def tactile_from_code(self, y, tactile):
        """The decoder's value y (B, T, 6, 4, 4) in [0, 1] -> the predicted tactility at t+1: y
        itself (tactile_output="reading", the paper), or, not in the paper, the change from the
        present reading p_t: p^_{t+1} = p_t + tactile_step_range x (y - 0.5)
        (tactile_output="step")."""
        if self.cfg.tactile_output == "step":
            if tactile is None:
                raise ValueError(
                    "tactile: tactile_output='step' predicts the change from the present reading;"
                    " expected the input tactility, got None"
                )
            return tactile + self.cfg.tactile_step_range * (y - 0.5)
        return y

    def joint_code(self, h):
        """LSTM output (B, T, hidden) -> the head's value y (B, T, M) in [0, 1] (the predicted
        joints, or the coded step with joint_output="step") and, with SMT, the logits over the
        bins (B, T, M, J) (else None)."""
        cfg = self.cfg
        b, t = h.shape[:2]
        if cfg.use_smt:
            # .float(): in float32 under bfloat16 autocast too (TrainConfig.precision; a no-op
            # otherwise): the softmax over 1000 bins and its decode need float32's resolution
            logits = self.joint_head(h).float().reshape(b, t, cfg.joints, cfg.bins)  # (B,T,M,J)
            return self.smt.decode(torch.softmax(logits, dim=-1)), logits  # (B, T, M)
        return torch.sigmoid(self.joint_head(h)), None  # (B, T, M)

    # --- plumbing: input checks ---------------------------------------------------------------
    def check_inputs(self, image, tactile, joints, sequence: bool):
        """Refuse inputs of the wrong shape or outside [0, 1], naming the input; returns (B, T)
        (T = 1 where not ``sequence``)."""
        cfg, s = self.cfg, self.cfg.image_size
        lead = (None, None) if sequence else (None,)
        check_tensor("image", image, shape=(*lead, 3, s, s), unit_range=True)
        bt = tuple(image.shape[: len(lead)])
        check_tensor("joints", joints, shape=(*bt, cfg.joints), unit_range=True)
        if cfg.use_tactile:
            if tactile is None:
                raise ValueError(
                    "tactile: this variant uses tactility (use_tactile=True); expected a tensor "
                    f"of shape {(*bt, CHANNELS, ROWS, COLS)}, got None"
                )
            check_tensor("tactile", tactile, shape=(*bt, CHANNELS, ROWS, COLS), unit_range=True)
        return bt if sequence else (bt[0], 1)


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
