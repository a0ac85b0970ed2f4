"""Tracker settings: one frozen dataclass, the paper's method and ours as presets."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

METHODS = ("default", "paper")
REFINE = ("all", "poor", "off")


@dataclass(frozen=True)
class TrackSettings:
    """How ``track`` runs. Noise levels are per-frame standard deviations at 10 fps and are
    scaled with sqrt(frame period / 0.1 s) for other frame rates.

    method: "paper" = the published method (eq 16 silhouette term, eq 13-15 accelerometer
    term with the second difference of the sensor position, eq 18 MAP estimate);
    "default" = taichitrack's method (adds the coverage term that penalises observed
    silhouette pixels no body part explains; see docs/method.md).

    refine: "all" refines the whole trajectory against the recording afterwards
    (``--refine``), "poor" only the windows the filter fits poorly, "off" none; None =
    the method's own ("poor" for taichitrack's with the camera, else "off"; "all" instead
    of "poor" for a subject who starts turned by refine_turned_deg or more:
    filter.run.track_session).
    """

    particles: int = 500
    seed: int = 0
    method: str = "default"
    use_accel: bool = True
    use_video: bool = True
    estimate: str = ""              # "map" | "mean"; "" = the method's own
    sigma_accel: float = 0.4        # m/s^2
    accel_robust: float | None = None  # sigma grows by this x | |f| - g |; None: the method's
    sigma_silhouette: float = 0.15  # fraction of predicted pixels outside the silhouette
    sigma_coverage: float = 0.2     # fraction of claimable pixels left unexplained
    coverage: bool | None = None    # None = the method's own
    lookahead: bool | None = None   # None = the method's own (default: on)
    smooth_frames: float | None = None  # batch smoothing sigma in frames; None = method's
    stance: bool | None = None      # the lower foot stands on the floor; None = method's own
    sigma_stance_m: float = 0.015   # the stance ankle's height above its standing height
    extent: bool | None = None      # head top and soles against the silhouette's edges
    sigma_extent_px: float = 2.0    # an edge's standard deviation, px
    robust_extent_px: float = 4.0   # Cauchy scale of the edges' misfit, px
    torso_drift: float | None = None  # share of the last frame's pelvis motion carried on
    accel_dynamics: bool | None = None  # eq 14 body-motion term; None = the method's own
    censor_border: bool | None = None  # eq 16 reads the mask as going on past the border
    silhouette_rows: int = 120      # eq 16 counts this many evenly spaced image rows
    #: a pixel at most this share of the background's brightness, its colour kept, is the
    #: subject, not a shadow; None: the method's own (default: chosen per session from its
    #: frames, likelihoods.shadow; paper: the background model's, BackgroundSettings)
    shadow_threshold: float | None = None
    #: the feet's radius in the silhouette model, m; None: the method's own (default:
    #: fitted to the first frame at the start, filter.init.fit_foot_radius, and filled in;
    #: paper: the subject file's foot_radius)
    foot_radius_m: float | None = None
    init_iterations: int = 4
    passes: int | None = None       # most passes over a frame; None = the method's own
    retry_fit: float = 0.6          # pass again while the torso's best log-lik. < -this
    mirror_share: float | None = None  # torso hypotheses mirrored in heading per pass
    mirror_cost: float | None = None  # nats a big mirror jump pays (on every pass)
    mirror_cost_deg: float = 15.0   # the jump (deg) at which it pays 63 % of that
    mount_calibration: bool | None = None  # sensors' tilts from the reference hold
    reference_hold_s: float = 1.0   # the hold at the start the calibration reads, s
    noise_torso_pos_m: float = 0.012
    noise_torso_rot_deg: float = 2.5
    noise_upper_deg: float = 5.0
    noise_lower_deg: float = 7.0
    noise_param_m: float = 0.0015
    param_prior: float = 0.05       # sd of the subject parameters around the subject file
    refine: str | None = None       # "all" | "poor" | "off" windows refined; None = own
    starts: int = 1                 # with refine "all": filter runs (seeds seed, seed + 1..)
    #: refine None with taichitrack's method: every window is refined, as refine "all",
    #: when the first frame's estimate stands turned at least this far from facing the
    #: camera, deg (the filter alone breaks there: docs/method.md); 180: never
    refine_turned_deg: float = 25.0
    #: fit the subject's six hard-to-measure measurements to the recording before tracking
    #: (filter.run._fit_subject; needs the camera): a filter pass over the session whose
    #: subject parameters may stray subject_fit_sd from the file's, their median over its
    #: frames then the measurements the tracking starts from. The reference pose, arms by
    #: the sides, barely tells the arms' lengths; the motion does. Off by default: it mends
    #: a rough file, but under a black shadow or with the feet out of the picture the pass
    #: fits the wrong body (docs/method.md, "Fitting the subject to the recording")
    subject_fit: bool = False
    #: the fitting pass's param_prior: how far its subject parameters may stray from the
    #: subject file's (a standard deviation, as param_prior)
    subject_fit_sd: float = 0.2
    #: the fitting pass tracks frames about this far apart, s (every 2nd at 10 fps: the
    #: median of its parameters needs the whole motion, not every frame of it)
    subject_fit_step_s: float = 0.2

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.particles < 2:
            raise ValueError(f"particles must be at least 2, got {self.particles}")
        if not (self.use_accel or self.use_video):
            raise ValueError("--no-accel and --no-video together leave nothing to track with")
        if self.refine not in (None, *REFINE):
            raise ValueError(f"refine must be one of {REFINE} or None, got {self.refine!r}")
        if self.starts < 1 or (self.starts > 1 and self.refine != "all"):
            raise ValueError(f"starts must be at least 1, and more than 1 only with refine "
                             f"'all'; got {self.starts}")
        if self.refine in ("all", "poor") and not self.use_video:
            raise ValueError("--refine needs the camera (it cannot be used with --no-video)")
        if self.torso_drift is not None and not 0 <= self.torso_drift < 1:
            raise ValueError(f"torso_drift must be in [0, 1), got {self.torso_drift!r}")
        if self.robust_extent_px <= 0 or self.sigma_extent_px <= 0:
            raise ValueError("sigma_extent_px and robust_extent_px must be positive")
        if self.mirror_share is not None and not 0 <= self.mirror_share <= 1:
            raise ValueError(f"mirror_share must be in [0, 1], got {self.mirror_share!r}")
        if self.mirror_cost_deg <= 0:
            raise ValueError(f"mirror_cost_deg must be positive, got {self.mirror_cost_deg!r}")
        if self.passes is not None and self.passes < 1:
            raise ValueError(f"passes must be at least 1, got {self.passes}")
        if self.shadow_threshold is not None and not 0 < self.shadow_threshold < 1:
            raise ValueError(f"shadow_threshold must be between 0 and 1, got "
                             f"{self.shadow_threshold!r}")
        if self.foot_radius_m is not None and not 0 < self.foot_radius_m <= 0.5:
            raise ValueError(f"foot_radius_m must be between 0 and 0.5 m, got "
                             f"{self.foot_radius_m!r}")
        if not 0 < self.subject_fit_sd <= 0.5:
            raise ValueError(f"subject_fit_sd must be in (0, 0.5], got {self.subject_fit_sd!r}")
        if self.subject_fit and not self.use_video:
            raise ValueError("fitting the subject needs the camera (it cannot be used with "
                             "--no-video)")
        if self.silhouette_rows < 1:
            raise ValueError(f"silhouette_rows must be at least 1, got {self.silhouette_rows}")
        if self.estimate not in ("", "map", "mean"):
            raise ValueError(f"estimate must be 'map' or 'mean', got {self.estimate!r}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{f.name} must be a non-negative number, got {v!r}")

    def row_step(self, height: int) -> int:
        """Image rows between those eq 16 counts, for images ``height`` px tall."""
        return max(1, round(height / self.silhouette_rows))

    def _own(self, value, default, paper):
        """A field left at None means the method's own value: ``default`` for
        taichitrack's method, ``paper`` for the paper's."""
        if value is not None:
            return type(default)(value)
        return default if self.method == "default" else paper

    @property
    def refine_windows(self) -> str:
        """Which windows the refinement takes: "all", "poor" or "off" (``refine``)."""
        return self.refine or ("poor" if self.method == "default" and self.use_video
                               else "off")

    def refine_windows_after_start(self, start_turn_deg: float) -> str:
        """``refine_windows`` once the first frame is tracked: "all" instead of the
        method's own "poor" when the subject stood turned ``start_turn_deg`` (deg) by
        refine_turned_deg or more from facing the camera (filter.run.turn_from_camera)."""
        mode = self.refine_windows
        if self.refine is None and mode == "poor" and \
                abs(start_turn_deg) >= self.refine_turned_deg:
            return "all"
        return mode

    @property
    def estimator(self) -> str:
        return self.estimate or ("map" if self.method == "paper" else "mean")

    @property
    def smoothing(self) -> float:
        """Sigma of the batch smoothing, frames."""
        return self._own(self.smooth_frames, 2.0, 0.0)

    @property
    def use_coverage(self) -> bool:
        return self._own(self.coverage, True, False)

    @property
    def use_lookahead(self) -> bool:
        return self._own(self.lookahead, True, False)

    @property
    def use_stance(self) -> bool:
        return self._own(self.stance, True, False)

    @property
    def use_censor(self) -> bool:
        """Eq 16 treats the image's border as censoring the silhouette, not ending it
        (likelihoods.silhouette._span_score)."""
        return self._own(self.censor_border, True, False)

    @property
    def use_extent(self) -> bool:
        return self._own(self.extent, True, False)

    @property
    def drift(self) -> float:
        """Share of the pelvis's last displacement added to every torso hypothesis before
        the random walk (a damped constant velocity)."""
        return self._own(self.torso_drift, 0.7, 0.0)

    @property
    def n_passes(self) -> int:
        """Most passes over one frame (Tracker.step): the paper's method makes one."""
        return self._own(self.passes, 5, 1)

    @property
    def mirror(self) -> float:
        """Share of the torso hypotheses turned to their mirror heading before each pass
        over a frame (Tracker._mirror_headings)."""
        return self._own(self.mirror_share, 0.1, 0.0)

    @property
    def mirror_jump_cost(self) -> float:
        """Log-weight a torso hypothesis mirrored before a pass pays, times
        1 - exp(-(jump / mirror_cost_deg)^2) (Tracker._mirror_headings)."""
        return self._own(self.mirror_cost, 3.5, 0.0)

    @property
    def calibrate_mounting(self) -> bool:
        """Correct each sensor's mounting from the reference hold (filter.init)."""
        return self._own(self.mount_calibration, True, False)

    @property
    def robust_accel(self) -> float:
        """How fast sigma_accel grows with a reading's departure from |g| (gravity-only
        accelerometer term)."""
        return self._own(self.accel_robust, 0.5, 0.0)

    @property
    def use_dynamics(self) -> bool:
        return self._own(self.accel_dynamics, False, True)

    @property
    def choose_shadow_threshold(self) -> bool:
        """Whether the shadow threshold is chosen from the session's frames (by
        filter.run.track_session, which then fills it in)."""
        return self.shadow_threshold is None and self.method == "default" and self.use_video

    @property
    def fit_foot(self) -> bool:
        """Whether the feet's radius is fitted at the start (by filter.run.track_session,
        which then fills it in)."""
        return self.foot_radius_m is None and self.method == "default" and self.use_video

    def background(self):
        """The BackgroundSettings the observed silhouettes are made with (or, with
        ``choose_shadow_threshold``, start from): the background model's own, its
        dark_threshold the shadow_threshold unless that is None."""
        from ..likelihoods.background import BackgroundSettings

        if self.shadow_threshold is None:
            return BackgroundSettings()
        return BackgroundSettings(dark_threshold=float(self.shadow_threshold))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)
