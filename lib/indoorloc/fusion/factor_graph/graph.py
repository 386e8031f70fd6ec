"""The graph's settings and its GTSAM factors (:class:`_GraphBuilder`), shared by the batch
and the incremental smoother. GTSAM is imported here, on first use."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...geometry import wrap_angle
from ...logs.sensors import sensor_mount
from ..base import Estimator
from ..ekf import (
    BeaconErrorParams,
    BeaconGeometryParams,
    EKFParams,
    GyroScaleParams,
    OdometryScaleParams,
)
from ..noise import beacon_variances, landmark_variances, resolve
from .motion import _compose, gyro_turn_share
from .readings import (
    _resolve_heading,
    beacon_rows,
    frame_chain,
    landmark_rows,
    position_fix_rows,
)

_GTSAM = []


def _gtsam():
    """The gtsam module, imported on first use (kept out of ``import indoorloc``)."""
    if not _GTSAM:
        import gtsam

        _GTSAM.append(gtsam)
    return _GTSAM[0]


def _key(c: str, j):
    """GTSAM's key of variable ``c`` ``j`` (``gtsam.symbol``'s bits, without its call;
    ``j`` an int or an integer array)."""
    return (ord(c) << 56) | j


def _X(k):
    return _key("x", k)


def _L(j):
    return _key("l", j)


def _F(j):
    return _key("f", j)


def _G():
    return _key("g", 0)


def _O():
    return _key("o", 0)


def _S():
    return _key("s", 0)


@dataclass(frozen=True)
class GraphParams:
    """Every tunable of the factor graph, with units and the reason for its default."""

    keyframe_travel_m: float = 0.05
    """A new pose variable after this much travel (mean of the wheels, turning counts):
    a tenth of a landmark's range error, so the keyframing costs nothing in accuracy."""
    keyframe_turn_rad: float = math.radians(3.0)
    """... or after this much turn: a tenth of a typical heading std between fixes."""
    one_reading_per_keyframe: bool = True
    """Keep one reading of each landmark or marker per keyframe (the readings hang on
    the keyframe before them). A sensor that repeats one
    error while the robot stands or creeps (a fiducial seen from one viewpoint,
    Northstar's averaged and ceiling-biased fix) gives one reading's worth of news per
    viewpoint, not one per frame; a graph that took them all as independent would be
    sure of that one error."""
    huber_k: float = 1.345
    """Huber threshold in standard deviations (95 % efficiency on Gaussian data)."""
    landmark_map_std_m: float = 0.001
    """Prior std of a landmark whose map states none (a surveyed map: 1 mm)."""
    scale_std: float = OdometryScaleParams().std
    """Prior std of the odometry's speed and turn scales around 1: the coloured filter's
    ``odometry_scales`` prior (10 %). UMBmark calibrates the wheels' ratio and the
    wheelbase, not their mean size (the simulated lab robot's is 4.5 % small), and
    velocity commands overstate the motion by about that much (Leung et al. 2011)."""
    gyro_scale: GyroScaleParams = field(default_factory=GyroScaleParams)
    """Prior std of the turn scale around 1 where the gyro gives the heading: the gyro's
    scale-factor error (the log's ``[sensors.gyro.noise] scale_std`` where it states
    it; else 2 %, a MEMS gyro's spec). A gyro that reads a turn half a per cent long
    puts its error into every heading after it; the turns and the fixes after them
    measure it. Only the std is used: the scale is one constant over the log (the time
    constant is the filter's, whose state forgets)."""
    mount_yaw_std_rad: float = math.radians(3.0)
    """Prior std of the yaw of a mount the log does not state, around the one it assumes:
    a camera mounted by eye points within a few degrees of ahead."""
    range_offset_std_m: float = 0.05
    """Prior std of the landmark sensor's range offset around 0, solved from every log with
    sightings: a camera that ranges to a cylinder's face reads its radius short (MRCLAM's
    barcoded tubes, about 5 cm); a laser's offset is its calibration residual."""
    beacon_errors: BeaconErrorParams | None = field(default_factory=BeaconErrorParams)
    """Northstar's slowly varying frame error as a chain of graph variables, with the
    coloured filter's own settings (``beacon_error``: correlation length, white share,
    offset priors), for a beacon whose fixes name no marker (the recommended filter's
    rule); None takes every fix as independent (and leaves out the geometry too)."""
    beacon_geometry: BeaconGeometryParams | None = field(default_factory=BeaconGeometryParams)
    """The frame's errors that grow with distance from the projector (scale and heading
    gradient, thesis-appendix Eq. B1-B2, the coloured filter's ``beacon_geometry``) as
    one more variable, entering every variable of the chain; None leaves them out."""
    frame_node_travel_m: float = 0.125
    """Travel between two variables of that chain: a quarter of its correlation length,
    so the error held constant between them moves by at most a few per cent of its std."""
    landmark_noise_from_residuals: int = 200
    """With at least this many sightings, scale the landmark sensor's stated range and
    bearing variances by what the sightings' residuals show
    (:func:`~.readings.noise_scales`), re-estimated every round; the configuration's
    ``fix_var_factor`` (readings that share their error) stays on top. A stated noise
    is a datasheet's or a guess; a few hundred residuals measure it. 0: as stated."""
    motion_floor_std: tuple[float, float] = (1e-4, 1e-4)
    """Smallest std (m, rad) of an odometry factor: a stop's zero motion is exact in
    the filter's model; the floor keeps the graph well conditioned."""
    relative_tolerance: float = 1e-5
    """Stop once the rounds to come would lower the graph's error by less than this
    fraction (and the calibration has settled): the last round's decrease times
    ``q / (1 - q)``, ``q`` the ratio of the last two rounds' decreases (the rounds
    converge linearly)."""
    calibration_rounds: int = 15
    """Rounds at most. A round is one Gauss-Newton iteration of the graph at the current
    calibration (Levenberg-Marquardt's where that raises the error), then the
    calibration ``C`` and (where the log states the mount) the landmark sensor's range
    offset given the poses: the two converge together, each round costing one linear
    solve. An unstated mount's yaw and offset are variables of the graph (``S``)."""
    calibration_tolerance: tuple[float, float] = (math.radians(0.001), 1e-4)
    """Stop the rounds once the bias (rad/s) and both scales change by less than this."""
    front_end: str = "ekf"
    """The filter that supplies the motion inputs, the initial estimate and the
    heading-flip decisions."""
    ekf_params: EKFParams | None = None
    """Noise of the motion and of the readings (None: :class:`EKFParams`' defaults)."""
    front_end_kwargs: dict = field(default_factory=dict)


def sensor_model(meta: dict, stream: str, params: EKFParams) -> dict:
    """Mount and noise settings of the sensor behind ``stream``: the resolvers every
    estimator uses, :func:`~indoorloc.logs.sensors.sensor_mount` and
    :func:`~indoorloc.fusion.noise.resolve` (the log's stated noise over ``params``).

    Returns ``{"mount": (x_m, y_m, theta_rad), "params": EKFParams, "mount_stated":
    bool}``; the variances of each reading then come from
    :func:`~indoorloc.fusion.noise.beacon_variances` and
    :func:`~indoorloc.fusion.noise.landmark_variances`, as in the filters.
    """
    src = (meta or {}).get("source") or {}
    flag = "beacon_mount_stated" if stream == "beacon" else "landmark_mount_stated"
    return {
        "mount": sensor_mount(meta, stream),
        "params": resolve(meta, params),
        "mount_stated": bool(src.get(flag, True)),
    }


def _gaussian(cov):
    return _gtsam().noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=float))


def _sqrt_information(cov) -> np.ndarray:
    """The square-root information matrices ``R`` (n, d, d) of covariances ``cov``
    (n, d, d): upper triangular, ``R^T R = cov^-1``, in one NumPy call."""
    return np.linalg.cholesky(np.linalg.inv(np.asarray(cov, dtype=float))).transpose(0, 2, 1)


def _models(cov, huber_k: float | None = None) -> list:
    """GTSAM noise models of the covariances ``cov`` (n, d, d), built in bulk: their
    :func:`_sqrt_information`, each handed to GTSAM as it is (its ``Covariance`` factors
    every matrix again, at three times the cost per model); with ``huber_k``, each inside
    one shared Huber kernel."""
    g = _gtsam()
    R = _sqrt_information(cov)
    S = g.noiseModel.Gaussian.SqrtInformation
    if huber_k is None:
        return [S(r, False) for r in R]
    rob, robust = g.noiseModel.mEstimator.Huber.Create(huber_k), g.noiseModel.Robust.Create
    return [robust(rob, S(r, False)) for r in R]


class _GraphBuilder:
    """Turns recorded inputs into factors; shared by the batch and the iSAM2 smoother."""

    def __init__(self, est: Estimator, params: GraphParams):
        self.p = params
        self.ekf_params: EKFParams = est.params
        self.meta = est.meta
        self.beacon = sensor_model(est.meta, "beacon", est.params)
        self.landmark = sensor_model(est.meta, "landmark_obs", est.params)
        self.landmarks_map = est.landmarks
        self.std_map = getattr(est, "landmark_std", {})
        self.latency_s = est.beacon_latency_s
        self.cal0 = np.array([est.calibration["gyro_bias_rad_s"], 1.0, 1.0])
        k_sd = params.scale_std
        self.cal_prior_std = np.array([self.ekf_params.initial_bias_std_rad_s, k_sd, k_sd])
        self.gyro_scale_std = resolve(est.meta, params.gyro_scale).std
        self.mount_unknown = not self.landmark["mount_stated"]
        self.sensor = np.array([*self.landmark["mount"], 0.0], dtype=float)
        """The landmark sensor's mount (x m, y m, yaw rad) and range offset (m, read less
        true): the stated mount, or the graph's estimate of it, and the estimated offset."""
        self.landmarks_added: set[int] = set()
        self.noise_scale = np.ones(2)
        """Multipliers of the landmark sensor's stated (range, bearing) variances."""

    def heading_source(self, steps: dict) -> None:
        """The turn scale's prior std from the source that turned the robot: the gyro's
        scale error where the gyro gave most of the turn (:func:`gyro_turn_share` of the
        recorded ``steps``), else the wheels' turn scale's."""
        if gyro_turn_share(steps) > 0.5:
            self.cal_prior_std[2] = self.gyro_scale_std

    def priors(self, pose0) -> list:
        g, ep = _gtsam(), self.ekf_params
        sd = [ep.initial_xy_std_m, ep.initial_xy_std_m, ep.initial_theta_std_rad]
        return [g.PriorFactorPose2(_X(0), g.Pose2(*pose0), _gaussian(np.diag(np.square(sd))))]

    def odometry(self, ki, kj, rel, cov) -> list:
        """The motions from keyframes ``ki`` to ``kj`` (arrays), measured ``rel`` (n, 3:
        x, y, theta in ki's frame) with covariances ``cov`` (n, 3, 3): GTSAM's
        between-factors."""
        g = _gtsam()
        fl = np.square([*self.p.motion_floor_std[:1]] * 2 + [self.p.motion_floor_std[1]])
        cov = cov + np.diag(fl)
        B, P = g.BetweenFactorPose2, g.Pose2
        return [
            B(a, b, P(*r), m)
            for a, b, r, m in zip(_X(np.asarray(ki)).tolist(), _X(np.asarray(kj)).tolist(),
                                  rel.tolist(), _models(cov), strict=True)
        ]  # fmt: skip

    def sensor_prior(self) -> list:
        """The prior of the landmark sensor's unknowns solved with the poses where the log
        does not state its mount, the variable ``S`` = (mount yaw rad, range offset m): the
        yaw the log assumes (:attr:`GraphParams.mount_yaw_std_rad`) and no offset
        (:attr:`GraphParams.range_offset_std_m`)."""
        g, p = _gtsam(), self.p
        mean = np.array([self.landmark["mount"][2], 0.0])
        sd = np.array([p.mount_yaw_std_rad, p.range_offset_std_m])
        return [g.PriorFactorVector(_S(), mean, g.noiseModel.Diagonal.Sigmas(sd))]

    def sightings(self, k, off, off_cov, d, values=None, kposes=None) -> list:
        """Factors of sightings (``d``: arrays ``landmark_id``, ``range``, ``bearing``) from
        keyframes ``k`` (:func:`landmark_rows`), and a prior on each landmark the first
        time it is seen: GTSAM's bearing-range factors through the sensor's mount as it
        stands, or, with ``values`` (which hold ``S``, :meth:`sensor_prior`) and the
        keyframe poses ``kposes`` (n_k, 3) in them, factors of the keyframe, the landmark
        and ``S``, linearised at ``values`` (:func:`_linear_sightings`)."""
        g, lm = _gtsam(), self.landmark
        vr, vb = landmark_variances(lm["params"], d["range"], lm["params"].fix_var_factor)
        vr, vb = vr * self.noise_scale[0], vb * self.noise_scale[1]
        if values is not None:
            self.sensor[2:] = values.atVector(_S())
        rows = landmark_rows(self.sensor, off, off_cov, d["range"], d["bearing"], vr, vb)
        ok = rows[3]
        k, ids = np.asarray(k)[ok], d["landmark_id"][ok]
        if values is None:
            bearing, rng, cov = (a[ok] for a in rows[:3])
            R2, B = g.Rot2, g.BearingRangeFactor2D
            factors = [B(x, lj, R2(be), ra, m) for x, lj, be, ra, m in zip(
                _X(k).tolist(), _L(ids).tolist(), bearing.tolist(), rng.tolist(),
                _models(cov, self.p.huber_k), strict=True)]  # fmt: skip
        else:
            # how the sightings move with S: by finite differences of the same geometry
            dz = np.empty((len(ok), 2, 2))
            for col, (i, h) in enumerate(((2, 1e-6), (3, 1e-6))):
                moved = self.sensor.copy()
                moved[i] += h
                b2, r2, *_ = landmark_rows(moved, off, off_cov, d["range"], d["bearing"], vr, vb)
                dz[:, 0, col] = wrap_angle(b2 - rows[0]) / h
                dz[:, 1, col] = (r2 - rows[1]) / h
            lms = {j: values.atPoint2(_L(j)) for j in np.unique(ids).tolist()}
            L = np.array([lms[j] for j in ids.tolist()]).reshape(-1, 2)
            factors = _linear_sightings(
                k, ids, np.asarray(kposes)[k], L, *(a[ok] for a in rows[:3]), dz[ok],
                self.p.huber_k, values,
            )  # fmt: skip
        out = []
        for f, j in zip(factors, ids.tolist(), strict=True):
            out.append(f)
            if j not in self.landmarks_added:
                self.landmarks_added.add(j)
                sd = self.std_map.get(j, (self.p.landmark_map_std_m,) * 2)
                xy = np.array(self.landmarks_map[j], dtype=float)
                out.append(g.PriorFactorPoint2(_L(j), xy, _gaussian(np.diag(np.square(sd)))))
        return out

    def fix_arrays(self, readings) -> dict:
        """Beacon fixes (the recorder's rows) as arrays: ``z`` (n, 3: x, y and the heading
        hypothesis the filter would take), room-frame variances ``v`` (n, 3), the filter's
        heading ``pred_th`` and whether the heading is left ``free`` (ambiguous)."""
        bp = self.beacon["params"]
        M = np.asarray(self.beacon["mount"], dtype=float)
        E = np.array([r[3] for r in readings], dtype=float).reshape(-1, 3)
        th_var = np.array([r[4] for r in readings], dtype=float)
        rows = [r[2] for r in readings]
        col = lambda k: np.array([float(d[k]) for d in rows])  # noqa: E731
        # the sensor where the filter has it: its variances there, as the filter does (at
        # the measured place, fixes that err towards the projector would count more)
        S = _compose(E, np.broadcast_to(M, E.shape))
        stated = {k: col(k) for k in ("var_x", "var_y", "var_theta")} if all(
            "var_x" in d for d in rows) else None  # fmt: skip
        v = np.column_stack(np.broadcast_arrays(*beacon_variances(
            bp.beacon, S[:, 0], S[:, 1], stated, bp.fix_var_factor)))  # fmt: skip
        z_th, ambiguous = _resolve_heading(col("theta"), S[:, 2], th_var, v[:, 2], bp)
        z = np.column_stack([col("x"), col("y"), z_th])
        pred_th = E[:, 2]
        free = ambiguous | (not bp.use_beacon_heading)
        return {"z": z, "v": v, "pred_th": pred_th, "free": free}

    def fixes(self, k, off, off_cov, fx, chain=None) -> list:
        """Factors of beacon fixes (``fx``: :meth:`fix_arrays`) from keyframes ``k``: a
        pose prior each (:func:`beacon_rows`), or, with ``chain`` (the frame variable of
        each fix, and its centre (n, 2)), a between-factor from that variable (the
        fix's slow error is the variable's, its white share the factor's); a
        known-landmark factor where the heading is ambiguous."""
        g = _gtsam()
        M = np.asarray(self.beacon["mount"], dtype=float)
        z, v, pred_th, free = fx["z"], fx["v"], fx["pred_th"], fx["free"]
        be = self.p.beacon_errors
        white = be.white_frac if (chain is not None and be is not None) else 1.0
        hk, P = self.p.huber_k, g.Pose2
        out = []
        k = np.asarray(k)
        if free.any():  # heading free: the fix's whole variance, on its own
            t, cov = position_fix_rows(M, off[free], off_cov[free], z[free], v[free], pred_th[free])
            rows = zip(_X(k[free]).tolist(), t, z[free, :2], _models(cov, hk), strict=True)
            for x, tt, zz, m in rows:
                out.append(g.KnownLandmarkFactorPose2(x, zz, tt, m))
        hd = ~free  # heading resolved
        Xz, cov = beacon_rows(M, off[hd], off_cov[hd], z[hd], white * v[hd])
        if chain is None:
            for x, xz, m in zip(_X(k[hd]).tolist(), Xz.tolist(), _models(cov, hk), strict=True):
                out.append(g.PriorFactorPose2(x, P(*xz), m))
            return out
        node, centre = chain[0][hd], chain[1][hd]
        Xz[:, :2] -= centre  # the pose seen from the frame variable, T(c) E
        rows = zip(_F(node).tolist(), _X(k[hd]).tolist(), Xz.tolist(), _models(cov, hk),
                   strict=True)  # fmt: skip
        for f, x, xz, m in rows:
            out.append(g.BetweenFactorPose2(f, x, P(*xz), m))
        return out

    def frame_factors(self, centre, d, slow) -> list:
        """Northstar's frame error at the chain's variables: variable j is ``T(c_j) E_j``,
        ``E_j`` (x, y, heading; turning about ``c_j`` (n, 2), where its fixes are) the
        error of the fixes on it, with the sign that makes ``E_j T(-c_j) Xz`` the robot's
        pose for a fix that implies ``Xz``. As the coloured filter's blocks have it,

            -E_j = o + s_j + B_j (s, g),

        ``o`` the frame's constant offsets (a variable; prior ``offset_xy_std_m``,
        ``theta_offset_std_rad``), ``s_j`` the slow error (Gauss-Markov in travel ``d``
        (n - 1,) between variables, variance ``slow`` (n, 3): :func:`frame_chain`), and,
        with :attr:`GraphParams.beacon_geometry`, the error that the frame's scale ``s``
        and heading gradient ``g`` (a variable, prior Eq. B2) put at ``p = c_j``, Eq. B1
        to first order: ``B_j = [[p_x, -p_y^2 - D^2/4], [p_y, p_x p_y], [0, p_y]]``.
        Every one of these factors is linear in the variables' local coordinates, so
        each is a linear factor in GTSAM's linear container: priors on ``s_j`` and on its
        change over each link.
        """
        g, be = _gtsam(), self.p.beacon_errors
        prior, link = frame_chain(d, slow, np.zeros(3), be.corr_length_m)
        out = self.frame_constants()
        n = len(centre)
        B = self._frame_gradient(centre)
        # one linearisation point for them all: each factor keeps its own variables'
        lin = g.Values()
        for key, c in zip(_F(np.arange(n)).tolist(), centre.tolist(), strict=True):
            lin.insert(key, g.Pose2(c[0], c[1], 0.0))
        lin.insert(_O(), np.zeros(3))
        if self.p.beacon_geometry is not None:
            lin.insert(_G(), np.zeros(2))
        for j in range(n):
            out.append(self.frame_prior(j, B[j], prior[j], lin))
        for j in range(n - 1):
            out.append(self.frame_link(j, B[j + 1] - B[j], link[j], lin))
        return out

    def frame_constants(self) -> list:
        """Priors of the frame's constant offsets ``O`` and (with
        :attr:`GraphParams.beacon_geometry`) its scale and heading gradient ``G``."""
        g, be, geo = _gtsam(), self.p.beacon_errors, self.p.beacon_geometry
        V = g.noiseModel.Diagonal.Variances
        off = np.array([be.offset_xy_std_m**2] * 2 + [be.theta_offset_std_rad**2])
        out = [g.PriorFactorVector(_O(), np.zeros(3), V(off))]
        if geo is not None:
            out.append(g.PriorFactorVector(_G(), np.zeros(2), V(np.square(geo.priors(self.meta)))))
        return out

    def _frame_gradient(self, centre) -> np.ndarray:
        """``B_j`` (n, 3, 2) of :meth:`frame_factors` at the centres (n, 2); zeros without
        the geometry."""
        B = np.zeros((len(centre), 3, 2))
        geo = self.p.beacon_geometry
        if geo is not None:
            _, spacing = geo.geometry(self.meta)
            px, py = centre[:, 0], centre[:, 1]
            B[:, 0, 0], B[:, 0, 1] = px, -py * py - 0.25 * spacing**2
            B[:, 1, 0], B[:, 1, 1], B[:, 2, 1] = py, px * py, py
        return B

    def frame_prior(self, j: int, B, var, lin):
        """The prior (variances ``var`` (3,)) on the slow error ``s_j`` of chain variable
        j, ``-E_j - o - B_j (s, g)``: a linear factor at ``lin``."""
        eye = np.eye(3)
        return self._frame_linear([_F(j), eye, _O(), eye], B, var, lin)

    def frame_link(self, j: int, dB, var, lin):
        """The change of the slow error from chain variable j to j + 1 (variances ``var``;
        ``dB`` = ``B_{j+1} - B_j``): a linear factor at ``lin``."""
        eye = np.eye(3)
        return self._frame_linear([_F(j), -eye, _F(j + 1), eye], dB, var, lin)

    def _frame_linear(self, terms: list, B, var, lin):
        """A zero-mean linear factor at ``lin`` of the chain's ``terms`` (key, matrix,
        ...), with the gradient ``G`` entering through ``B`` where the geometry is on."""
        g = _gtsam()
        geo = [_G(), B] if self.p.beacon_geometry is not None else []
        J = g.JacobianFactor(*terms, *geo, np.zeros(3), g.noiseModel.Diagonal.Variances(var))
        return g.LinearContainerFactor(J, lin)

    def reading(self, key: int, offset, reading, offset_cov=None, chain=None) -> list:
        """Factors of one reading seen from pose ``key`` through ``offset`` (the dead-
        reckoned motion from the keyframe to the reading, as a Pose2), with the
        offset's covariance (zero if None); a beacon fix as a pose prior of its own, or,
        with ``chain`` = (frame variable, its centre (2,)), as :meth:`fixes` has it."""
        off = np.array([[offset.x(), offset.y(), offset.theta()]])
        oc = np.zeros((1, 3, 3)) if offset_cov is None else np.asarray(offset_cov)[None]
        d = reading[2]
        if reading[1] == "landmark_obs":
            j = int(d["landmark_id"])
            if j not in self.landmarks_map:
                return []
            arrays = {"landmark_id": np.array([j]), "range": np.array([float(d["range"])]),
                      "bearing": np.array([float(d["bearing"])])}  # fmt: skip
            return self.sightings([key], off, oc, arrays)
        ch = None if chain is None else (np.array([chain[0]]), np.reshape(chain[1], (1, 2)))
        return self.fixes([key], off, oc, self.fix_arrays([reading]), ch)


def _linear_sightings(k, ids, X, L, bearing, rng, cov, dz, huber_k, values) -> list:
    """Sightings as factors of their keyframe ``X(k)``, landmark ``L(j)`` and the sensor's
    unknowns ``S``, each linearised at ``values``: GTSAM's bearing-range factor (the
    landmark at ``L`` (n, 2) seen from the keyframe pose ``X`` (n, 3) in polar form, less
    the measured ``bearing``, ``rng``, covariance ``cov`` (n, 2, 2)) with one more column,
    the measurement's change ``dz`` (n, 2, 2) with ``S``; Huber's weight on the whitened
    residual, as GTSAM's robust model has it. GTSAM's Python has no bearing-range factor
    through an unknown mount, and one written in Python is called back per factor per
    iteration; so the solve relinearises these, as Gauss-Newton would, once per round.

    The Jacobians are in GTSAM's local coordinates: a pose moves in its own frame."""
    g = _gtsam()
    c, s = np.cos(X[:, 2]), np.sin(X[:, 2])
    dx, dy = L[:, 0] - X[:, 0], L[:, 1] - X[:, 1]
    qx, qy = c * dx + s * dy, -s * dx + c * dy  # the landmark in the keyframe's frame
    q2 = qx * qx + qy * qy
    q = np.sqrt(q2)
    e = np.column_stack([wrap_angle(np.arctan2(qy, qx) - bearing), q - rng])
    n = len(q)
    dpol = np.empty((n, 2, 2))  # d (bearing, range) / d q
    dpol[:, 0, 0], dpol[:, 0, 1] = -qy / q2, qx / q2
    dpol[:, 1, 0], dpol[:, 1, 1] = qx / q, qy / q
    dq_x = np.zeros((n, 2, 3))  # d q / d (pose's x, y in its frame, heading)
    dq_x[:, 0, 0] = dq_x[:, 1, 1] = -1.0
    dq_x[:, 0, 2], dq_x[:, 1, 2] = qy, -qx
    dq_l = np.empty((n, 2, 2))  # d q / d landmark: R(theta)^T
    dq_l[:, 0, 0], dq_l[:, 0, 1], dq_l[:, 1, 0], dq_l[:, 1, 1] = c, s, -s, c
    W = _sqrt_information(cov)
    ew = np.einsum("nij,nj->ni", W, e)
    norm = np.linalg.norm(ew, axis=1)
    W = W * np.sqrt(np.minimum(1.0, huber_k / np.maximum(norm, 1e-300)))[:, None, None]
    Ax, Al, As = W @ dpol @ dq_x, W @ dpol @ dq_l, -W @ dz
    b = -np.einsum("nij,nj->ni", W, e)
    J, LC, key_s = g.JacobianFactor, g.LinearContainerFactor, _S()
    unit = g.noiseModel.Unit.Create(2)  # the whitening is in A and b: one model for all
    return [
        LC(J(x, ax, lj, al, key_s, as_, bb, unit), values)
        for x, lj, ax, al, as_, bb in zip(_X(k).tolist(), _L(ids).tolist(), Ax, Al, As, b,
                                          strict=True)
    ]  # fmt: skip


def _pose(g, row):
    return g.Pose2(float(row[0]), float(row[1]), float(row[2]))


def _poses(values, n: int) -> np.ndarray:
    """The n keyframe poses of ``values`` as rows (x, y, theta): GTSAM's every Pose2 in
    the order of their keys, of which the keyframes' (``x``) come last."""
    return _gtsam().utilities.extractPose2(values)[-n:]
