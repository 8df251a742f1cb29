"""Models: a batch's ``raster`` (B, C, S, S) and ``state`` (B, 3) in, a prediction dict out —
``traj`` (B, M, H, 2) actor frame at t (metres), ``logits`` (B, M) and, for MDN, ``cov`` (B, M, H, 3).

- :mod:`~mtp.models.backbones`: the timm-style registry (``create_backbone``, ``list_backbones``,
  ``register_backbone``).
- :mod:`~mtp.models.head`: the M-mode head; :mod:`~mtp.models.losses`: the paper's four losses
  (each declares the head outputs it needs).
- :mod:`~mtp.models.module`: the LightningModule that composes them (built by ``instantiate(cfg.model)``).
- :mod:`~mtp.models.baselines`: kinematic baselines (UKF = CTRA, constant velocity) with the same outputs.
- :mod:`~mtp.models.lane_following`: the lane-following predictor and its evaluation wrapper.
"""
from mtp.models.backbones import create_backbone, list_backbones, register_backbone  # noqa: F401
