"""The registered EKF methods, each a preset of the one filter.

A preset names a configuration of :class:`~indoorloc.fusion.ekf.core.EKF`: settings
(:class:`~indoorloc.fusion.ekf.options.EKFParams`), state blocks and backend. Called
like an estimator class it builds the filter, so ``make("ekf_scale", log)`` and
``ScaleEKF(robot, meta)`` give the same object.
"""

from __future__ import annotations

from ..base import register_method
from .core import EKF
from .options import SCALE_EKF_PARAMS, THINNED_FIX_PARAMS, EKFParams

__all__ = ["ColouredBeaconEKF", "FilterpyEKF", "Preset", "ScaleEKF", "ThinnedColouredEKF"]


class Preset:
    """A named configuration of :class:`~indoorloc.fusion.ekf.core.EKF`.

    Parameters
    ----------
    doc : str
        What the configuration is for (its first line is the method's summary).
    params : EKFParams or None
        Settings when the caller gives none (None: :class:`EKFParams`' defaults).
    blocks : tuple
        State blocks, by name.
    dense : bool
        Run through filterpy even without blocks.
    """

    requires_streams = EKF.requires_streams
    uses_landmark_map = EKF.uses_landmark_map
    stream_order = EKF.stream_order

    def __init__(self, doc: str, params: EKFParams | None = None, blocks=(), dense=False):
        self.__doc__ = doc
        self.params = params
        self.blocks = tuple(blocks)
        self.dense = dense
        self.name = ""

    def __call__(self, robot=None, meta=None, params=None, landmarks=None, *,
                 scale=None, errors=None, odometry_scale=None) -> EKF:  # fmt: skip
        """The filter; ``scale``, ``errors``, ``odometry_scale`` give the settings of the
        ``gyro_scale``, ``beacon_error`` and ``odometry_scales`` blocks (and carry them)."""
        blocks = list(self.blocks)
        for name, given in (
            ("gyro_scale", scale),
            ("beacon_error", errors),
            ("odometry_scales", odometry_scale),
        ):
            if given is not None:
                blocks = [b for b in blocks if b != name] + [given]
        est = EKF(robot, meta, params or self.params, landmarks, blocks=blocks, dense=self.dense)
        est.name = self.name
        return est

    def __repr__(self) -> str:
        return f"Preset({self.name!r}, blocks={self.blocks}, dense={self.dense})"


register_method("ekf")(EKF)

FilterpyEKF = register_method("ekf_filterpy")(
    Preset(
        """:class:`EKF`'s equations through ``filterpy.kalman.ExtendedKalmanFilter``.

        The reference the fast filter is tested against and the baseline of the speed
        benchmark; ``scale=GyroScaleParams()`` adds the gyro scale-factor error of thesis
        Eq. 10 as a fifth state.
        """,
        dense=True,
    )
)

ColouredBeaconEKF = register_method("ekf_coloured")(
    Preset(
        """The EKF with Northstar's slow errors and frame offsets as states (coloured noise).

        The ``beacon_error`` block: six states, slow errors (ex, ey, etheta) that follow
        the sensor and constant offsets of the beacon's frame (ox, oy, otheta).
        """,
        blocks=("beacon_error",),
    )
)

ThinnedColouredEKF = register_method("ekf_coloured_thinned")(
    Preset(
        """``ekf_coloured`` applying one beacon fix per 5 cm of wheel travel.

        :data:`THINNED_FIX_PARAMS`: the bias as a state, and not hundreds of copies of it.
        """,
        params=THINNED_FIX_PARAMS,
        blocks=("beacon_error",),
    )
)

ScaleEKF = register_method("ekf_scale")(
    Preset(
        """The EKF with the odometry's and the range sensor's scales as states (real logs).

        The ``odometry_scales`` block (speed, yaw-rate and range scales) with real
        sensors' settings (:data:`SCALE_EKF_PARAMS`).
        """,
        params=SCALE_EKF_PARAMS,
        blocks=("odometry_scales",),
    )
)
