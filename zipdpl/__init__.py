"""zipdpl: deep predictive learning with vision and tactility, for teaching.

A re-implementation of Ichiwara et al., "Contact-Rich Manipulation of a Flexible Object based on
Deep Predictive Learning using Vision and Tactility": point-based attention (CNN + soft argmax),
a tactile CNN, an LSTM, joint prediction through the softmax transformation (SMT) and a combined
loss with an annealed weight alpha; plus (in ``zipdpl.sim``) a MuJoCo simulation of the
unzipping task.

Start from the README's notebook map. The blocks:

- ``zipdpl.smt``        softmax transformation, Eqs. (SMT) and (iSMT)
- ``zipdpl.attention``  spatial soft argmax and heatmaps (point-based attention)
- ``zipdpl.tactile``    tactile encoders (CNN, and the FC alternative of model E) and decoders
- ``zipdpl.model``      ``ModelConfig``, ``VARIANTS`` A-E, ``DeepPredictiveModel``
- ``zipdpl.losses``     g_i, g_p, g_a, g_f, the total g and ``AlphaSchedule``
"""

from zipdpl.fastmode import fast_mode, pick

__version__ = "0.1.0"
__all__ = ["__version__", "fast_mode", "pick"]
