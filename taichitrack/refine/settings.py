"""Settings of the batch refinement (``track --refine``); docs/method.md has the measurements
behind each default."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RefineSettings:
    """How the refinement weighs a trajectory (standard deviations of each residual).

    sigmas_px: the silhouette residuals' sd per stage, px; a wide first stage reaches a
        limb the filter left a few pixels away, the narrower one fits it.
    reseed_*: the global search for each limb over a window that follows the stages
        (refine.reseed): it finds what the stages cannot reach, a limb the filter lost.
    reseed_accel: how much the limb's accelerometers weigh in the reseeding's choice: 1 as
        in the objective; 0 (default) each frame's candidate chosen by its silhouette
        residuals and prior alone, the accelerometers left to the Levenberg-Marquardt
        steps that follow (docs/method.md, "Reseeding by the silhouette").
    poor_fit, poor_step: what ``track`` does by default (refine.run.refine with
        ``poorly_fit_only``): a window is refined only when the 90th percentile of its
        frames' silhouette residual sums (squared sds at the last stage's sd), the
        filter's estimate against every ``poor_step``-th frame, exceeds ``poor_fit``
        (docs/method.md, "Refining where the filter fits poorly").
    """

    sigmas_px: tuple = (6.0, 4.0)
    iterations: int = 5             # Gauss-Newton steps per stage
    hop_sweeps: int = 4             # sweeps of block moves from neighbouring frames per stage
    robust: float = 3.0             # Cauchy scale of a silhouette residual, in its sds
    sigma_accel: float = 0.5        # m/s^2, second-difference model against the readings
    sigma_extent_px: float = 2.0    # head top and soles against the silhouette's edges
    robust_extent_px: float = 4.0
    sigma_stance_m: float = 0.015   # the lower ankle at its standing height
    prior_pos_m: float = 0.1        # the pelvis around the filter's estimate
    prior_angle_rad: float = 0.5    # every angle around the filter's estimate
    reseed: bool = True             # reseed every limb after the stages (refine.reseed)
    reseed_rounds: int = 3          # rounds of reseeding, each with fresh draws
    reseed_uniform: int = 256       # candidates per limb and frame, uniform in the limits
    reseed_local: int = 256         # and around the best 16 of those
    reseed_local_deg: float = 12.0  # sd of the latter, degrees
    reseed_keep: int = 5            # candidates kept per limb and frame (and the current)
    reseed_distinct_m: float = 0.08  # a kept candidate's elbow or wrist this far from others
    reseed_fit: float = 10.0        # frames whose silhouette residuals sum to more are searched
    reseed_margin: int = 2          # and this many frames either side of them
    reseed_accel: float = 0.0       # weight of the limb's accelerometers in the choice (0-1)
    poor_fit: float = 85.0          # by default only windows fitted worse than this refine
    poor_step: int = 3              # every this many frames' fit decides it
    window: int = 120               # frames refined together (memory stays flat)
    overlap: int = 10               # frames shared with the neighbouring window, each side
    step: float = 1e-4              # finite-difference step, m or rad

    def __post_init__(self):
        if not self.sigmas_px or min(self.sigmas_px) <= 0:
            raise ValueError(f"sigmas_px must be positive, got {self.sigmas_px!r}")
        if self.iterations < 0 or self.hop_sweeps < 0:
            raise ValueError("iterations and hop_sweeps must be at least 0")
        if min(self.reseed_uniform, self.reseed_local, self.reseed_keep,
               self.reseed_rounds) < 1:
            raise ValueError("reseed_uniform, reseed_local, reseed_keep and reseed_rounds "
                             "must be at least 1")
        if self.poor_step < 1:
            raise ValueError(f"poor_step must be at least 1, got {self.poor_step}")
        if self.reseed_margin < 0:
            raise ValueError(f"reseed_margin must be at least 0, got {self.reseed_margin}")
        if self.window < 3 or not 0 <= self.overlap < self.window // 2:
            raise ValueError(f"window {self.window} must be at least 3 and overlap "
                             f"{self.overlap} under half of it")
        if not 0.0 <= self.reseed_accel <= 1.0:
            raise ValueError(f"reseed_accel must be in [0, 1], got {self.reseed_accel!r}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if (isinstance(v, float) and f.name != "reseed_accel"
                    and not (np.isfinite(v) and v > 0)):
                raise ValueError(f"{f.name} must be a positive number, got {v!r}")
