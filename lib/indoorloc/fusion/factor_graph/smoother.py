"""The methods: ``smoother`` (batch, Gauss-Newton over the whole log) and
``isam2`` (the same graph grown and updated as the robot drives)."""

from __future__ import annotations

import math
import time

import numpy as np
import pandas as pd

from ..base import COV_COLUMNS, Estimator, method_class, register_method
from ..ekf import process_noise, unicycle_step
from ..noise import landmark_variances
from ..recommended import FIDUCIAL_COLUMNS
from .graph import _F, _G, _L, _O, _S, _X, GraphParams, _GraphBuilder, _gtsam, _pose, _poses
from .motion import (
    _carry,
    _compose,
    _Motion,
    _rot3,
    _standstill_runs,
    _step_arrays,
    calibration_update,
    keyframes,
)
from .readings import _landmark_std, _target, frame_chain, noise_scales, sensor_update

_LINEAR_SOLVER = "SEQUENTIAL_CHOLESKY"
"""GTSAM's linear solver of each iteration: eliminating into a Bayes net, not a Bayes tree.
On this graph, nearly a chain, it takes half the time of the default multifrontal
Cholesky for the same step (measured on the bench's 72k factors: 0.66 s against 1.34 s
per iteration, the solutions equal to 1e-12)."""


class _Recorder:
    """Records a filter's prediction steps, standstill gyro samples and readings.

    The filter still runs: its pose is the initial estimate, its heading variance
    decides Northstar's flips. ``listener(kind)`` is called after each record.
    """

    def __init__(self, ekf, listener=None):
        self.ekf = ekf
        self.steps: list[tuple] = []  # t_end, dt, dP, w, gyro, q_th, x, y, theta
        self.still: list[tuple] = []  # t, w (gyro at standstill)
        self.readings: list[tuple] = []  # t, stream, data, ekf pose, ekf theta var
        self.listener = listener
        predict, zru = ekf._predict, ekf._zero_rate_update
        on_beacon, on_landmark = ekf.on_beacon, ekf.on_landmark_obs

        def _predict(dt, dP, w, gyro, q_th):
            predict(dt, dP, w, gyro, q_th)
            x = ekf._x
            self.steps.append((ekf._t_pred, dt, dP, w, gyro, q_th, x[0], x[1], x[2]))

        def _zero_rate(t_s, w):
            self.still.append((t_s, w))
            zru(t_s, w)

        def _reading(handler, stream):
            def on(t_s, d):
                ekf._advance(t_s)
                self.readings.append((t_s, stream, dict(d), tuple(ekf._x[:3]), ekf._theta_var()))
                used = handler(t_s, d)
                if self.listener is not None:
                    self.listener("reading")
                return used

            return on

        ekf._predict, ekf._zero_rate_update = _predict, _zero_rate
        ekf.on_beacon = _reading(on_beacon, "beacon")
        ekf.on_landmark_obs = _reading(on_landmark, "landmark_obs")


@register_method("smoother")
class BatchSmoother(Estimator):
    """Factor-graph smoother over the whole log (GTSAM, batch); offline.

    Runs :attr:`GraphParams.front_end` (the EKF) over the log, then builds the graph of
    the module docstring and solves it from the filter's estimate. ``localize`` returns
    the smoothed poses with marginal covariances at the instants the filter reports.
    """

    uses_landmark_map = True

    def __init__(self, robot=None, meta=None, params: GraphParams | None = None, landmarks=None):
        super().__init__(robot, meta)
        self.graph_params = params or GraphParams()
        gp = self.graph_params
        kw = dict(gp.front_end_kwargs)
        if gp.ekf_params is not None:
            kw["params"] = gp.ekf_params
        self.front = method_class(gp.front_end)(self.robot, self.meta, landmarks=landmarks, **kw)
        self.front.landmark_std = _landmark_std(landmarks)
        self.stream_order = self.front.stream_order
        self.recorder = _Recorder(self.front)
        self.calibration_estimate: np.ndarray | None = None
        """(gyro bias rad/s, speed scale, turn scale) solved with the poses."""
        self.calibration_cov: np.ndarray | None = None
        """Its covariance given the poses (3, 3)."""
        self.sensor_estimate: np.ndarray | None = None
        """The landmark sensor's mount (x m, y m, yaw rad), the graph's estimate where the
        log does not state it, else the stated one; and its range offset (m)."""
        self.sensor_cov: np.ndarray | None = None
        """Its covariance given the poses (4, 4)."""
        self.landmark_noise_scale: np.ndarray | None = None
        """Multipliers of the landmark sensor's stated (range, bearing) variances that the
        sightings' residuals gave (:attr:`GraphParams.landmark_noise_from_residuals`)."""
        self.iterations = 0
        self.rounds = 0
        self.factors = 0
        self.solve_s = math.nan
        """Seconds to build and solve the graph (the filter's run excluded)."""
        self.marginals_s = math.nan
        """Seconds to compute the keyframes' marginal covariances and carry the output."""

    def start(self, t_s, pose0, cov0=None):
        _gtsam()  # imported when a graph is to be built, not within the timed solve
        self.front.start(t_s, pose0, cov0)
        self._t0, self._pose0 = float(t_s), np.asarray(pose0, dtype=float)
        self.t_s = float(t_s)

    @property
    def pose(self):
        return self.front.pose

    @property
    def cov(self):
        return self.front.cov

    def process(self, msg):
        used = self.front.process(msg)
        self.t_s = self.front.t_s
        return used

    def result(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Solve the graph and return the smoothed estimate at ``frame``'s instants."""
        return self.solve(frame["t"].to_numpy(dtype=float))

    def solve(self, t_out: np.ndarray) -> pd.DataFrame:
        tic = time.perf_counter()
        g, gp = _gtsam(), self.graph_params
        rec = self.recorder
        if not rec.steps:
            raise ValueError("smoother: the log has no motion step to build a graph on")
        s = _step_arrays(rec.steps)
        builder = _GraphBuilder(self.front, gp)
        builder.heading_source(s)
        t_pose = np.concatenate([[self._t0], s["t"]])
        ekf_pose = np.vstack([self._pose0, s["ekf"]])
        keys = keyframes(s, gp)
        # each reading on the keyframe before it (a beacon's time stamp less its latency),
        # through the dead-reckoned motion since that keyframe
        stream = np.array([r[1] for r in rec.readings], dtype=object)
        lat = np.where(stream == "beacon", builder.latency_s, 0.0)
        t_read = np.array([r[0] for r in rec.readings], dtype=float) - lat
        i_read = np.maximum(np.searchsorted(t_pose, t_read + 1e-9, side="right") - 1, 0)
        k_read = np.searchsorted(keys, i_read, side="right") - 1
        kept = self._kept(k_read, stream)
        motion = _Motion(s, builder.cal0, self.front.params)
        lm_ids = [int(r[2].get("landmark_id", -1)) for r in rec.readings]
        fix = np.flatnonzero(kept & (stream == "beacon"))
        mapped = np.isin(lm_ids, list(builder.landmarks_map))
        obs = np.flatnonzero(kept & (stream == "landmark_obs") & mapped)

        def offset(sel):
            a, b = keys[k_read[sel]], i_read[sel]
            return motion.relative(a, b), motion.covariance(a, b)

        graph = g.NonlinearFactorGraph()
        values = g.Values()
        for f in builder.priors(self._pose0):
            graph.add(f)
        rows = zip(_X(np.arange(len(keys))).tolist(), ekf_pose[keys].tolist(), strict=True)
        for key, row in rows:
            values.insert(key, g.Pose2(*row))
        if len(fix):
            fx = builder.fix_arrays([rec.readings[n] for n in fix])
            chain = None
            # Northstar's fixes (no marker named) share its frame's slow error; a
            # fiducial's fixes err by marker (the filter's rule, choose_blocks)
            northstar = not any(c in rec.readings[fix[0]][2] for c in FIDUCIAL_COLUMNS)
            if gp.beacon_errors is not None and northstar:
                travel = np.concatenate([[0.0], np.cumsum(np.abs(s["dP"]))])[i_read[fix]]
                chain = self._frame_chain(builder, fx, travel, graph, values)
            for f in builder.fixes(k_read[fix], *offset(fix), fx, chain):
                graph.add(f)
        sight = {
            "landmark_id": np.array([lm_ids[n] for n in obs], dtype=int),
            "range": np.array([float(rec.readings[n][2]["range"]) for n in obs]),
            "bearing": np.array([float(rec.readings[n][2]["bearing"]) for n in obs]),
        }
        off_obs, oc_obs = offset(obs)
        one = np.ones(len(obs))
        for j in np.unique(sight["landmark_id"]).tolist():
            values.insert(_L(j), np.array(self.front.landmarks[j], dtype=float))
        # where the log does not state the mount, its yaw and the range offset are a
        # variable of the graph: the poses' headings and the yaw trade, and solved in turn
        # they crawl to their joint solution (MRCLAM's ran into the round cap)
        joint = builder.mount_unknown and len(obs) > 0
        if joint:
            for f in builder.sensor_prior():
                graph.add(f)
            values.insert(_S(), builder.sensor[2:].copy())
        still = _standstill_runs(rec.still, self.front.params.gyro_timeout_s)
        cal, tol = builder.cal0.copy(), np.array(gp.calibration_tolerance)
        sensor0 = builder.sensor.copy()
        # the mount's yaw where the log does not state it; its x, y as stated: for a sensor
        # that sees ahead, x trades against the range offset and y against the yaw
        ssd = np.array([0.0, 0.0, gp.mount_yaw_std_rad if builder.mount_unknown else 0.0,
                        gp.range_offset_std_m])  # fmt: skip
        scale = np.concatenate([builder.cal_prior_std, np.where(ssd > 0, ssd, 1.0)])
        # the unknowns solved in closed form between the rounds (extrapolated), not in the graph
        between = np.concatenate([np.ones(3, dtype=bool), np.full(4, not joint)])
        last, last_gain = None, 0.0
        n_k = len(keys)
        kposes = ekf_pose[keys]
        odometry = sightings = cov = built = reading_sd = None
        floor = np.array([gp.motion_floor_std[0]] * 2 + [gp.motion_floor_std[1]])
        n_fixed = graph.size()  # then the odometry, then the sightings
        for r in range(max(gp.calibration_rounds, 1)):
            self.rounds += 1
            # factors rebuilt only where the round's calibration moves them by more than
            # a hundredth of their std (a rebuild costs as much as the solve), in place
            if odometry is None or _moves(motion, keys, cal, cov, floor) > 0.01:
                motion = _Motion(s, cal, self.front.params)
                rel, cov, _ = motion.links(keys)
                odometry = builder.odometry(np.arange(n_k - 1), np.arange(1, n_k), rel, cov)
                _put(graph, n_fixed, odometry)
            state = np.concatenate([builder.sensor, np.log(builder.noise_scale)])
            if joint or sightings is None or (np.abs(state - built) / reading_sd).max() > 0.01:
                builder.landmarks_added = set()
                at = (values, kposes) if joint else ()
                sightings = builder.sightings(k_read[obs], off_obs, oc_obs, sight, *at)
                _put(graph, n_fixed + n_k - 1, sightings)
                graph.resize(n_fixed + n_k - 1 + len(sightings))
                built = state
                lp = builder.landmark["params"]
                vr0, vb0 = landmark_variances(lp, sight["range"], lp.fix_var_factor)
                sd_r = float(np.sqrt(np.min(vr0 * builder.noise_scale[0]))) if len(obs) else 1.0
                sd_b = math.sqrt(vb0 * builder.noise_scale[1])
                reading_sd = np.array([sd_r, sd_r, sd_b, sd_r, 1.0, 1.0])
            if not r:  # one fill-reducing ordering: every round's graph has the same shape
                ordering = g.Ordering.ColamdNonlinearFactorGraph(graph)
            values, gain = self._iterate(graph, values, ordering)
            kposes = _poses(values, n_k)
            new, self.calibration_cov = calibration_update(
                motion, keys, kposes, builder.cal0, builder.cal_prior_std, still,
                self.front.params.gyro_sample_std_rad_s,
            )  # fmt: skip
            z = np.concatenate([cal, builder.sensor])
            if len(obs):
                lms = {j: values.atPoint2(_L(j)) for j in builder.landmarks_added}
                lp = builder.landmark["params"]
                vr, vb = landmark_variances(lp, sight["range"])
                stated = np.column_stack([sight["landmark_id"], sight["range"],
                                          sight["bearing"], vr * one, vb * one])  # fmt: skip
                used = stated.copy()
                used[:, 3:] *= lp.fix_var_factor * builder.noise_scale
                poses = _compose(kposes[k_read[obs]], off_obs)
                if joint:
                    m = builder.sensor.copy()
                    m[2:] = values.atVector(_S())
                else:
                    m, self.sensor_cov = sensor_update(
                        poses, lms, used, sensor0, ssd, builder.sensor, gp.huber_k
                    )
                if len(obs) >= gp.landmark_noise_from_residuals > 0:
                    builder.noise_scale = noise_scales(poses, lms, stated, m)
                new = np.concatenate([new, m])
            else:
                new = np.concatenate([new, builder.sensor])
            step = new - z
            if last is not None:
                # the poses absorb part of each change, so the rounds converge linearly;
                # Aitken's extrapolation along the step, at the rate the last two show
                u, v = (step / scale)[between], (last / scale)[between]
                rate = float(np.clip(u @ v / max(v @ v, 1e-300), 0.0, 0.9))
                new = new + between * rate / (1.0 - rate) * step
                last = None
            else:
                last = step
            cal, builder.sensor = new[:3], new[3:]
            change = np.abs(step)
            # the error the rounds have yet to remove: the rounds converge linearly, each
            # removing the fraction q of what the one before removed, so gain q / (1 - q)
            q = min(gain / last_gain, 0.99) if last_gain > 0 else 0.99
            last_gain = gain
            left = gain * q / (1.0 - q)
            if change[0] < tol[0] and change[1:].max() < tol[1] and left < gp.relative_tolerance:
                break
        self.calibration_estimate = cal
        self.sensor_estimate = builder.sensor
        self.landmark_noise_scale = builder.noise_scale
        self.factors = graph.size()
        self.solve_s = time.perf_counter() - tic
        tic = time.perf_counter()
        marg = g.Marginals(graph, values)
        if joint:
            self.sensor_cov = np.zeros((4, 4))
            self.sensor_cov[2:, 2:] = marg.marginalCovariance(_S())
        kcov = np.array([marg.marginalCovariance(_X(k)) for k in range(len(keys))])
        pose, P = _carry(motion, keys, kposes, kcov, t_pose, t_out)
        self.marginals_s = time.perf_counter() - tic
        return pd.DataFrame(
            np.column_stack([t_out, pose, P[:, 0, 0], P[:, 0, 1], P[:, 0, 2],
                             P[:, 1, 1], P[:, 1, 2], P[:, 2, 2]]),
            columns=["t", "x", "y", "theta", *COV_COLUMNS],
        )  # fmt: skip

    def _frame_chain(self, builder, fx, travel, graph, values):
        """Variables of Northstar's frame error along the log (one per
        :attr:`GraphParams.frame_node_travel_m` of travel, centred at the first fix on
        it), their factors added to ``graph`` and their start to ``values``; returns each
        fix's variable and centre, as :meth:`_GraphBuilder.fixes` takes them."""
        g, gp = _gtsam(), self.graph_params
        node = np.zeros(len(travel), dtype=int)
        first, last = [0], travel[0]
        for n in range(1, len(travel)):
            if travel[n] - last >= gp.frame_node_travel_m:
                first.append(n)
                last = travel[n]
            node[n] = len(first) - 1
        first = np.array(first)
        centre = fx["z"][first, :2]
        slow = (1.0 - gp.beacon_errors.white_frac) * fx["v"][first]
        for f in builder.frame_factors(centre, np.diff(travel[first]), slow):
            graph.add(f)
        for j, c in enumerate(centre.tolist()):
            values.insert(_F(j), g.Pose2(c[0], c[1], 0.0))
        values.insert(_O(), np.zeros(3))
        if gp.beacon_geometry is not None:
            values.insert(_G(), np.zeros(2))
        return node, centre[node]

    def _kept(self, k_read, stream) -> np.ndarray:
        """Which readings go into the graph: one of each target per keyframe (see
        :attr:`GraphParams.one_reading_per_keyframe`), the first."""
        readings = self.recorder.readings
        if not self.graph_params.one_reading_per_keyframe:
            return np.ones(len(readings), dtype=bool)
        target = np.array([_target(rd) for rd in readings], dtype=int).reshape(-1)
        rows = np.column_stack([k_read, stream == "beacon", target])
        keep = np.zeros(len(readings), dtype=bool)
        keep[np.unique(rows, axis=0, return_index=True)[1]] = True
        return keep

    def _iterate(self, graph, values, ordering):
        """One Gauss-Newton iteration (GTSAM's) from ``values``, the variables eliminated
        in ``ordering``, or, where that step raises the graph's error, one of
        Levenberg-Marquardt's (which damps the step until it lowers the error; a fifth
        dearer: it builds and solves the damped system); the new values and the
        fraction of the graph's error removed."""
        g = _gtsam()
        gn = g.GaussNewtonParams()
        gn.setMaxIterations(1)
        gn.setOrdering(ordering)
        gn.setLinearSolverType(_LINEAR_SOLVER)
        opt = g.GaussNewtonOptimizer(graph, values, gn)
        before = opt.error()
        out = opt.optimize()
        if opt.error() > before:
            lm = g.LevenbergMarquardtParams()
            lm.setMaxIterations(1)
            lm.setOrdering(ordering)
            lm.setLinearSolverType(_LINEAR_SOLVER)
            opt = g.LevenbergMarquardtOptimizer(graph, values, lm)
            out = opt.optimize()
        self.iterations += opt.iterations()
        return out, (before - opt.error()) / max(before, 1e-300)


@register_method("isam2")
class ISAM2Smoother(BatchSmoother):
    """The same factor graph grown as the robot drives and updated by iSAM2 (online).

    At every reading, the motion since the last keyframe becomes a new keyframe when it
    passes the keyframe thresholds; the reading's factors go in, and iSAM2 updates the
    affected part of the solution. The pose reported between readings is the latest
    keyframe's estimate carried by the dead-reckoned motion since. Online, the motion's
    calibration is the filter's as it goes (its bias estimate, unit scales): the
    alternation of the batch needs the whole log. Northstar's fixes hang on the frame's
    chain as in the batch, the chain grown a variable at a time (:meth:`_frame_node`).
    """

    def result(self, frame: pd.DataFrame) -> pd.DataFrame:
        return frame  # online: the rows as they were reported

    def start(self, t_s, pose0, cov0=None):
        super().start(t_s, pose0, cov0)
        g = _gtsam()
        self.recorder.steps.clear()
        self.recorder.still.clear()
        self.recorder.readings.clear()
        self.recorder.listener = self._on_reading
        self.builder = _GraphBuilder(self.front, self.graph_params)
        self.isam = g.ISAM2()
        graph, values = g.NonlinearFactorGraph(), g.Values()
        for f in self.builder.priors(self._pose0):
            graph.add(f)
        values.insert(_X(0), _pose(g, self._pose0))
        self.isam.update(graph, values)
        self._key, self._key_step = 0, 0
        self._seen: set = set()
        self._kpose = self._pose0.copy()
        self._kcov = np.diag(np.square([self.front.params.initial_xy_std_m] * 2
                                       + [self.front.params.initial_theta_std_rad]))  # fmt: skip
        self._cal = self.builder.cal0.copy()
        self._cache = None
        self._now = None
        self.updates = 0
        self.factors = graph.size()
        self._travel_key = 0.0  # m travelled to the last keyframe
        self._chain: dict = {"n": 0, "end": None}
        """The frame chain so far: its number of variables, the last one's travel, centre,
        slow variance and gradient, and the iSAM2 index of the last one's end term."""

    def _frame_node(self, rd, travel: float, graph, values):
        """The frame variable of Northstar fix ``rd`` taken at ``travel`` (m): the last
        one, or a new one after :attr:`GraphParams.frame_node_travel_m` (the batch's rule,
        :meth:`BatchSmoother._frame_chain`), its factors into ``graph`` and its start into
        ``values``. None for a beacon whose fixes err independently (or by marker).

        The factors are the batch's (:meth:`_GraphBuilder.frame_factors`) for the chain
        so far: a link and half a prior on each end per link, and half a prior at each end
        of the chain (the Gauss-Markov density, exactly); the last variable's end term goes
        when the next variable comes (returned as ``(variable, centre), end``, ``end`` the
        factor's position in ``graph``, or None)."""
        gp, b, ch = self.graph_params, self.builder, self._chain
        if gp.beacon_errors is None or any(c in rd[2] for c in FIDUCIAL_COLUMNS):
            return None, None
        if ch["n"] and travel - ch["travel"] < gp.frame_node_travel_m:
            return (ch["n"] - 1, ch["centre"]), None
        g, j = _gtsam(), ch["n"]
        fx = b.fix_arrays([rd])
        centre = fx["z"][0, :2]
        slow = (1.0 - gp.beacon_errors.white_frac) * fx["v"][0]
        B = b._frame_gradient(centre[None])[0]
        values.insert(_F(j), g.Pose2(centre[0], centre[1], 0.0))
        # the batch's linearisation point: each variable at its start
        lin = g.Values()
        lin.insert(_F(j), g.Pose2(centre[0], centre[1], 0.0))
        constants = [(_O(), np.zeros(3))] + [(_G(), np.zeros(2))] * (gp.beacon_geometry is not None)
        for key, v0 in constants:
            lin.insert(key, v0)
        if j == 0:
            for f in b.frame_constants():
                graph.add(f)
            for key, v0 in constants:
                values.insert(key, v0)
            graph.add(b.frame_prior(0, B, 2.0 * slow, lin))  # the chain's start
        else:
            lin.insert(_F(j - 1), g.Pose2(ch["centre"][0], ch["centre"][1], 0.0))
            d = np.array([travel - ch["travel"]])
            both = np.vstack([ch["slow"], slow])
            prior, link = frame_chain(d, both, np.zeros(3), gp.beacon_errors.corr_length_m)
            half = 1.0 / (1.0 / prior - 0.5 / both)  # the link's share of each prior
            graph.add(b.frame_link(j - 1, B - ch["B"], link[0], lin))
            graph.add(b.frame_prior(j - 1, ch["B"], half[0], lin))
            graph.add(b.frame_prior(j, B, half[1], lin))
        end = graph.size()
        graph.add(b.frame_prior(j, B, 2.0 * slow, lin))  # the chain's end, for now
        ch.update(n=j + 1, travel=travel, centre=centre, slow=slow, B=B)
        return (j, centre), end

    def _since_key(self):
        """The steps since the last keyframe and their motion model at the current C."""
        n = len(self.recorder.steps)
        if self._cache is not None and self._cache[0] == n:
            return self._cache[1]
        s = _step_arrays(self.recorder.steps, self._key_step)
        motion = _Motion(s, self._cal, self.front.params)
        self._cache = (n, (s, motion))
        return s, motion

    def _on_reading(self, _kind):
        g, gp = _gtsam(), self.graph_params
        rd = self.recorder.readings[-1]
        s, motion = self._since_key()
        n = len(s["t"])
        graph, values = g.NonlinearFactorGraph(), g.Values()
        travel = float(np.abs(s["dP"]).sum())
        turn = float(np.abs(s["w"] * s["dt"]).sum())
        if n and (travel >= gp.keyframe_travel_m or turn >= gp.keyframe_turn_rad):
            r, cov = motion.relative(0, n), motion.covariance(0, n)
            for f in self.builder.odometry([self._key], [self._key + 1], r, cov):
                graph.add(f)
            values.insert(_X(self._key + 1), _pose(g, self.front.pose))
            self._key += 1
            self._key_step += n
            self._travel_key += travel
            self._seen = set()
            n = 0
            s, motion = self._since_key()
        t = rd[0] - (self.builder.latency_s if rd[1] == "beacon" else 0.0)
        t_steps = s["t"]
        i = int(np.searchsorted(t_steps, t + 1e-9, side="right")) if n else 0
        off = _pose(g, motion.relative(0, i)[0]) if n else g.Pose2()
        off_cov = motion.covariance(0, i)[0] if n else None
        target = (rd[1], _target(rd))
        end = None
        if not (gp.one_reading_per_keyframe and target in self._seen):
            self._seen.add(target)
            chain = None
            if rd[1] == "beacon":
                at = self._travel_key + float(np.abs(s["dP"][:i]).sum())
                chain, end = self._frame_node(rd, at, graph, values)
            for f in self.builder.reading(self._key, off, rd, off_cov, chain):
                graph.add(f)
        for j in self.builder.landmarks_added:
            if not self.isam.valueExists(_L(j)) and not values.exists(_L(j)):
                values.insert(_L(j), np.array(self.front.landmarks[j], dtype=float))
        if graph.size() == 0:
            return  # a reading thinned out at this keyframe: nothing new to solve
        old_end = [] if end is None or self._chain["end"] is None else [self._chain["end"]]
        out = self.isam.update(graph, values, old_end)
        if end is not None:
            self._chain["end"] = int(out.getNewFactorsIndices()[end])
        self.updates += 1
        self.factors += graph.size()
        est = self.isam.calculateEstimatePose2(_X(self._key))
        self._kpose = np.array([est.x(), est.y(), est.theta()])
        self._kcov = self.isam.marginalCovariance(_X(self._key))
        self._cal = np.array([self.front.gyro_bias_rad_s, 1.0, 1.0])
        self._cache = None

    def _current(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose and room-frame covariance now: the last reported ones (or, after an
        update, the keyframe's) carried by the steps since, one at a time, so a message
        costs its own steps, not all those since the keyframe (the same propagation as
        :class:`_Motion`'s sums, step by step)."""
        n, now = len(self.recorder.steps), self._now
        if now is not None and now[:2] == (n, self.updates):
            return now[2], now[3]
        if now is None or now[1] != self.updates:
            R = _rot3(self._kpose[2])[0]
            base, pose, P = self._key_step, self._kpose, R @ self._kcov @ R.T
        else:
            base, pose, P = now[0], now[2], now[3]
        b, kv, kw = self._cal
        x = np.array([*pose, b])
        for _t, dt, dP, w, gyro, q_th, *_ in self.recorder.steps[base:n]:
            # one step at a time, P <- F P F^T + Q (the filter's own step and noise)
            w = w if gyro else kw * w
            x_new, F, g = unicycle_step(x, dt, kv * dP, w, bool(gyro))
            Q = process_noise(self.front.params, x, x_new, dt, kv * dP, q_th, g)
            F3 = F[:3, :3]
            P = F3 @ P @ F3.T + Q[:3, :3]
            x = x_new
        pose = x[:3]
        self._now = (n, self.updates, pose, P)
        return pose, P

    @property
    def pose(self):
        return self._current()[0].copy()

    @property
    def cov(self):
        return self._current()[1].copy()


def _put(graph, start: int, factors: list) -> None:
    """Factors into ``graph`` from index ``start`` on: added at its end, or replacing
    the factors there (the same factors rebuilt)."""
    for i, f in enumerate(factors, start):
        if i < graph.size():
            graph.replace(i, f)
        else:
            graph.add(f)


def _moves(motion: _Motion, keys, cal, cov, floor_std) -> float:
    """By how many of their std (at least ``floor_std``: m, m, rad) the odometry factors'
    measurements would move if rebuilt at calibration ``cal`` (first order, the largest
    over the factors)."""
    d = motion.links(keys)[2] @ (np.asarray(cal) - motion.cal)
    var = np.maximum(np.diagonal(cov, axis1=1, axis2=2), np.square(floor_std))
    return float((np.abs(d) / np.sqrt(var)).max())
