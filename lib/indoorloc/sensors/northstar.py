"""The Northstar IR beacon system: thesis Sec. 2.1.2.2 and 4.7, as a physical model.

A *projector* casts two infrared spots, modulated at two frequencies, onto the ceiling.
A *detector* on the robot looks up through a 120 deg field of view, finds each spot's
direction in its own coordinates (-32768..+32768 on each axis) and computes its pose
(x, y, theta) in the *room frame* fixed to that spot pair: origin under the midpoint
of the spots, +x from spot 1 to spot 2. Output frames carry the number of spots seen,
x, y, theta and the intensity of each spot.

Where the errors come from (each a parameter of :class:`NorthstarParams`):

* **Installation.** The projector stands untilted only nominally: a tilt moves both
  spots on the ceiling, so the room frame the detector reports is shifted from the
  frame the installer surveyed. The detector's image axes are rotated inside its
  housing by a small yaw. The first gives a constant position error, the second a
  constant heading error (the position is unaffected: it is computed in image axes).
* **A glossy, non-flat ceiling.** The spot's light returns in a specular lobe pointing
  back down to the origin plus a diffuse part: the brightness seen at off-axis angle
  ``alpha`` is ``cos^3(alpha) [(1 - rho) cos^k(alpha) + rho]`` (inverse square and
  obliquity give ``cos^3``). The diffuse part lights a patch of the uneven ceiling
  whose centroid, seen from the detector, is off the spot by a vector that depends on
  where the detector is (a smooth random field). The measured centroid moves toward
  it by the diffuse share ``D / (S + D)``, which rises steeply once the specular lobe
  is left behind: errors that stay small near the origin and grow past ~1.8 m.
  The ceiling's height at each spot also differs from the nominal height the detector
  assumes, a scale error that grows with distance.
* **Centroid noise**, white, in detector units, growing as the spot dims: as
  ``brightness^-1/2`` when photon shot noise limits the centroid, ``brightness^-1``
  when the background does; the exponent is fitted. It grows with the off-axis angle.
* **Heading-sign ambiguity.** When the weaker spot's specular-to-diffuse contrast is
  low, a frame's theta gets the wrong sign with a probability rising to 1/2. The
  N-point window averages the headings as numbers, so a few wrong signs pull the mean
  heading away while the position stays put: heading errors that grow faster than
  position errors, as the thesis found.

The detector reports frames at ``rate_hz`` with a latency; frames with fewer than two
spots of a room give no fix and are *left out* of the output (the beacon log has no
missing values). Several projectors widen coverage: each defines its own room, and the
detector hands off to another room with hysteresis. An N-point window averages the
last N frames of one room, as the thesis's Northstar software did (Fig. 34).

The defaults marked "Fitted" are the result of
:func:`indoorloc.experiments.northstar.fit` (32 installations, 250 evaluations, seed 0)
started from an earlier 12-installation fit, against the thesis's error figures
(shared/notes/facts.md); the chapter "Sensors" shows the residuals it left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..geometry import relative, wrap_angle

__all__ = [
    "COLUMNS",
    "Northstar",
    "NorthstarParams",
    "Projector",
    "room_frequencies_hz",
]

COLUMNS = (
    "t",
    "x",
    "y",
    "theta",
    "room",
    "var_x",
    "var_y",
    "var_theta",
    "n_spots",
    "intensity_1",
    "intensity_2",
)
"""Columns of :meth:`Northstar.measure`: beacon.csv's first, then the detector's extras."""

_HALO_FEATURES = 48
"""Random Fourier features per halo field: enough for a smooth, nearly Gaussian field."""


def room_frequencies_hz(room_id: int) -> tuple[float, float]:
    """Spot frequencies (Hz) of the standard room IDs (Rovio-era Northstar, facts.md).

    Room 0 uses 3040/2010 Hz; rooms 1-9 step up from 4050/3090 Hz to 5010/4050 Hz in
    120 Hz steps, the two spots 960 Hz apart.
    """
    if not 0 <= room_id <= 9:
        raise ValueError(f"standard Northstar room IDs are 0..9, got {room_id}")
    if room_id == 0:
        return (3040.0, 2010.0)
    f1 = 4050.0 + 120.0 * (room_id - 1)
    return (f1, f1 - 960.0)


@dataclass(frozen=True)
class Projector:
    """One projector: a room ID and where its room frame sits in the world.

    ``pose_xyt`` is the *nominal* (surveyed) pose of the room frame in the world:
    origin under the midpoint of the two spots, +x from spot 1 toward spot 2.
    """

    room_id: int = 0
    pose_xyt: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frequencies_hz: tuple[float, float] | None = None
    """Spot 1 and spot 2 modulation; None = the standard pair of ``room_id``."""

    def __post_init__(self):
        if self.frequencies_hz is None:
            object.__setattr__(self, "frequencies_hz", room_frequencies_hz(self.room_id))
        if len(self.pose_xyt) != 3:
            raise ValueError(f"Projector.pose_xyt must be (x, y, theta), got {self.pose_xyt}")


@dataclass(frozen=True)
class NorthstarParams:
    """Every parameter of the Northstar model, SI units (angles in radians)."""

    rate_hz: float = 10.0
    """Frame rate of the detector (product material: 10 Hz over serial)."""
    latency_s: float = 0.1
    """Delay from the frame to its time stamp ``t`` (product material: up to 100 ms)."""
    ceiling_height_m: float = 2.44
    """Nominal ceiling height above the floor (the product's reference 8 ft ceiling)."""
    detector_height_m: float = 0.30
    """Height of the detector's lens on the robot (on top of the P3-DX)."""
    fov_rad: float = math.radians(120.0)
    """Full field-of-view cone of the detector (product material)."""
    spot_separation_m: float = 1.0
    """Distance between the two spots on the ceiling (a typical installation)."""
    coordinate_range: int = 32768
    """Detector coordinates span +/- this at the edge of the field of view (thesis Fig. 7)."""
    centroid_noise_units: float = 40.9
    """Fitted. Std of a spot's centroid, detector units, for an on-axis spot."""
    centroid_noise_exponent: float = 0.655
    """Fitted. Noise grows as brightness^-this: 1/2 shot-noise, 1 background-limited."""
    specular_exponent: float = 8.74
    """Fitted. Exponent k of the ceiling's specular lobe cos^k(alpha)."""
    diffuse_fraction: float = 4.13e-4
    """Fitted. Share rho of the spot's light the ceiling scatters diffusely."""
    halo_offset_sigma_m: float = 0.537
    """Fitted. Std per axis of the diffuse patch's centroid offset on the ceiling."""
    halo_corr_length_m: float = 0.5
    """Detector travel over which the view of the ceiling's relief changes (chosen)."""
    ceiling_flatness_sigma_m: float = 0.02
    """Std of the ceiling height at a spot about the nominal (tiles, beams; chosen)."""
    projector_tilt_sigma_rad: float = 0.0193
    """Fitted. Std per axis of the projector's tilt (1.1 deg; shifts both spots: frame offset)."""
    detector_yaw_sigma_rad: float = 0.0481
    """Fitted. Std of the image axes' yaw in the housing (2.8 deg; heading offset)."""
    detection_threshold: float = 1e-6
    """Weakest spot brightness (relative to on-axis) still detected."""
    intensity_on_axis: float = 10000.0
    """Reported intensity of an on-axis spot (detector units)."""
    intensity_noise_rel: float = 0.05
    """Relative std of the reported intensities."""
    sign_flip_max_prob: float = 0.5
    """Probability of a wrong heading sign when the spots carry no contrast: a coin toss."""
    sign_flip_contrast: float = 2.00
    """Fitted. Weaker spot's specular/diffuse contrast at which flips are half the maximum."""
    sign_flip_steepness: float = 0.723
    """Fitted. Slope of the logistic fall of the flip probability with log contrast."""
    window_size: int = 1
    """N of the N-point average; 1 = raw frames (the thesis averaged 20 for its tests)."""
    handoff_ratio: float = 2.0
    """Switch rooms only when another room's weaker spot is this many times brighter."""

    def __post_init__(self):
        positive = (
            "rate_hz",
            "ceiling_height_m",
            "fov_rad",
            "spot_separation_m",
            "coordinate_range",
            "specular_exponent",
            "halo_corr_length_m",
            "intensity_on_axis",
            "sign_flip_contrast",
            "handoff_ratio",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"NorthstarParams.{name} must be positive, got {getattr(self, name)}"
                )
        if not 0 <= self.detector_height_m < self.ceiling_height_m:
            raise ValueError("NorthstarParams: detector must be below the ceiling")
        if not 0 < self.diffuse_fraction < 1:
            raise ValueError("NorthstarParams.diffuse_fraction must lie in (0, 1)")
        if not 0 <= self.sign_flip_max_prob <= 1:
            raise ValueError("NorthstarParams.sign_flip_max_prob must lie in [0, 1]")
        if self.window_size < 1:
            raise ValueError("NorthstarParams.window_size must be >= 1")
        if self.fov_rad >= math.pi:
            raise ValueError("NorthstarParams.fov_rad must be below 180 deg")

    @property
    def height_above_detector_m(self) -> float:
        """Nominal vertical distance H from the detector to the ceiling."""
        return self.ceiling_height_m - self.detector_height_m

    @property
    def units_per_tan(self) -> float:
        """Detector units per unit tangent of the off-axis angle (tangent-plane optics)."""
        return self.coordinate_range / math.tan(self.fov_rad / 2.0)

    def brightness(self, alpha_rad):
        """Relative brightness of a spot seen at off-axis angle ``alpha`` (1 on axis)."""
        c = np.cos(alpha_rad)
        rho = self.diffuse_fraction
        return c**3 * ((1.0 - rho) * c**self.specular_exponent + rho)

    def diffuse_share(self, alpha_rad):
        """D / (S + D): how far the measured centroid moves toward the diffuse patch."""
        rho = self.diffuse_fraction
        spec = (1.0 - rho) * np.cos(alpha_rad) ** self.specular_exponent
        return rho / (spec + rho)

    def flip_probability(self, alpha_weaker_rad):
        """Probability of a wrong heading sign given the weaker spot's off-axis angle."""
        rho = self.diffuse_fraction
        contrast = (1.0 - rho) / rho * np.cos(alpha_weaker_rad) ** self.specular_exponent
        z = self.sign_flip_steepness * (np.log(contrast) - math.log(self.sign_flip_contrast))
        return self.sign_flip_max_prob / (1.0 + np.exp(np.clip(z, -700, 700)))


class Northstar:
    """A Northstar detector among one or more projectors; stateful across calls.

    Parameters
    ----------
    params : NorthstarParams
    projectors : list of Projector
        Each must have a distinct ``room_id``.
    rng : numpy.random.Generator
        The installation (projector tilts, ceiling heights at the spots, the relief of
        the ceiling, the detector's yaw) is drawn from it at construction; then child
        streams (``rng.spawn``) give a fixed number of draws per frame, so one call or
        many chunks give the same output.
    """

    def __init__(self, params: NorthstarParams, projectors: list[Projector], rng):
        if not projectors:
            raise ValueError("Northstar needs at least one projector")
        ids = [p.room_id for p in projectors]
        if len(set(ids)) != len(ids):
            raise ValueError(f"projector room IDs must be distinct, got {ids}")
        self.params = params
        self.projectors = list(projectors)
        n_proj = len(projectors)
        d = params.spot_separation_m
        tilt = params.projector_tilt_sigma_rad * rng.standard_normal((n_proj, 2))
        # both spots move with the projector's tilt: the reported frame is shifted
        self.spot_offset_m = params.ceiling_height_m * np.tan(tilt)
        """(P, 2) shift of each projector's spot pair from its nominal place, room frame."""
        self.spots_xy_m = (
            np.array([[-d / 2.0, 0.0], [d / 2.0, 0.0]])[None, :, :] + self.spot_offset_m[:, None]
        )
        """(P, 2, 2) actual spot positions on the ceiling, in each nominal room frame."""
        self.spot_height_m = params.height_above_detector_m + (
            params.ceiling_flatness_sigma_m * rng.standard_normal((n_proj, 2))
        )
        """(P, 2) true height of each spot above the detector."""
        self.detector_yaw_rad = float(params.detector_yaw_sigma_rad * rng.standard_normal())
        """Yaw of the image axes in the housing: the reported heading's constant offset."""
        # halo fields: per projector, spot and axis, random Fourier features of an RBF field
        shape = (n_proj, 2, 2, _HALO_FEATURES)
        self._halo_w = rng.standard_normal((*shape, 2)) / params.halo_corr_length_m
        self._halo_phase = rng.uniform(0.0, 2.0 * np.pi, shape)
        self._noise_rng, self._intensity_rng, self._flip_rng = rng.spawn(3)
        self._proj_pose = np.array([p.pose_xyt for p in projectors], dtype=float)
        # state carried between calls
        self._t0_s: float | None = None
        self._last_tick = -1
        self._last_t_s = -np.inf
        self._room: int | None = None
        self._carry: dict[str, np.ndarray] | None = None

    # ---- the physics of one frame (vectorised over frames and projectors) ----

    def halo_offset_m(self, proj: int, detector_xy_room) -> np.ndarray:
        """(n, 2 spots, 2 axes) centroid offset of each spot's diffuse patch, ceiling metres."""
        p = np.atleast_2d(np.asarray(detector_xy_room, dtype=float))
        w = self._halo_w[proj]  # (2, 2, M, 2)
        arg = np.einsum("nk,samk->nsam", p, w) + self._halo_phase[proj][None]
        return (
            self.params.halo_offset_sigma_m
            * math.sqrt(2.0 / _HALO_FEATURES)
            * np.cos(arg).sum(axis=-1)
        )

    def _frames(self, det_world: np.ndarray) -> dict[str, np.ndarray]:
        """Per frame and projector: detector coordinates, visibility, fix (before windowing)."""
        par = self.params
        n, n_proj = len(det_world), len(self.projectors)
        k_units = par.units_per_tan
        h_nom = par.height_above_detector_m
        draws = self._noise_rng.standard_normal((n, n_proj, 2, 2))
        i_draws = self._intensity_rng.standard_normal((n, n_proj, 2))
        keys = ("x", "y", "theta", "vnx", "vny", "vnt", "vbx", "vby", "vbt", "alpha_max", "q")
        out = {k: np.empty((n, n_proj)) for k in keys}
        out["visible"] = np.empty((n, n_proj, 2), dtype=bool)
        out["intensity"] = np.empty((n, n_proj, 2))
        for j in range(n_proj):
            det = relative(self._proj_pose[j], det_world)  # (n, 3) in the nominal room frame
            r = self.spots_xy_m[j][None] - det[:, None, :2]  # (n, 2, 2) detector -> spot
            h = self.spot_height_m[j][None, :]
            alpha = np.arctan2(np.hypot(r[..., 0], r[..., 1]), h)
            bright = par.brightness(alpha)
            share = par.diffuse_share(alpha)
            r_app = r + share[..., None] * self.halo_offset_m(j, det[:, :2])
            # into the image axes (housing heading plus the image's yaw), tangent-plane optics
            yaw = det[:, 2] + self.detector_yaw_rad
            c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
            img = np.stack(
                [c * r_app[..., 0] + s * r_app[..., 1], -s * r_app[..., 0] + c * r_app[..., 1]], -1
            )
            sigma_u = par.centroid_noise_units * bright ** (-par.centroid_noise_exponent)
            u = k_units * img / h[..., None] + sigma_u[..., None] * draws[:, j]
            u = np.rint(u)
            # a centroid the noise throws off the detector's grid is no spot
            on_grid = np.all(np.abs(u) <= par.coordinate_range, axis=-1)
            u = np.clip(u, -par.coordinate_range, par.coordinate_range)
            # the detector's firmware: flat ceiling at the nominal height
            q = u * (h_nom / k_units)
            # two spots on one pixel give no heading: no fix (the nudge only keeps the
            # arithmetic below finite for frames that are dropped)
            apart = np.any(q[:, 1] != q[:, 0], axis=-1)
            q[~apart, 1, 0] += h_nom / k_units
            theta = np.arctan2(-(q[:, 1, 1] - q[:, 0, 1]), q[:, 1, 0] - q[:, 0, 0])
            m = q.mean(axis=1)
            ct, st = np.cos(theta), np.sin(theta)
            out["x"][:, j] = -(ct * m[:, 0] - st * m[:, 1])
            out["y"][:, j] = -(st * m[:, 0] + ct * m[:, 1])
            out["theta"][:, j] = theta
            out["visible"][:, j] = (
                (alpha <= par.fov_rad / 2.0) & (bright >= par.detection_threshold) & on_grid
            )
            out["intensity"][:, j] = (
                par.intensity_on_axis * bright * np.exp(par.intensity_noise_rel * i_draws[:, j])
            )
            # predicted variances: centroid noise (averaged by the window) and the halo bias
            noise_m2 = (sigma_u * h_nom / k_units) ** 2
            bias_m2 = (par.halo_offset_sigma_m * share) ** 2
            for key, var in (("n", noise_m2), ("b", bias_m2)):
                vx, vy, vt = _fix_variance(q, m, theta, var)
                out[f"v{key}x"][:, j], out[f"v{key}y"][:, j], out[f"v{key}t"][:, j] = vx, vy, vt
            out["alpha_max"][:, j] = alpha.max(axis=1)
            fix_ok = out["visible"][:, j].all(axis=1) & apart
            out["q"][:, j] = np.where(fix_ok, bright.min(axis=1), 0.0)
        return out

    def _hand_off(self, quality: np.ndarray) -> np.ndarray:
        """Room index per frame (-1 = no fix), keeping the current room with hysteresis."""
        room = self._room
        chosen = np.full(len(quality), -1)
        ratio = self.params.handoff_ratio
        for i, qrow in enumerate(quality.tolist()):
            best = max(range(len(qrow)), key=qrow.__getitem__)
            if qrow[best] <= 0:
                room = None
                continue
            if room is None or qrow[room] <= 0 or qrow[best] > ratio * qrow[room]:
                room = best
            chosen[i] = room
        self._room = room
        return chosen

    # ---- the public interface ----

    def measure(self, t_s, detector_pose_xyt) -> pd.DataFrame:
        """Fixes as a DataFrame; see :meth:`measure_columns` for the semantics."""
        cols = self.measure_columns(t_s, detector_pose_xyt)
        if cols is None:
            return _empty()
        return pd.DataFrame(cols, columns=list(COLUMNS))

    def measure_columns(self, t_s, detector_pose_xyt) -> dict[str, np.ndarray] | None:
        """Fixes the detector reports while it moves through the given poses.

        The same as :meth:`measure` as a dict of arrays (None when there is no fix):
        an online caller stepping the simulation at 240 Hz gets a frame only every
        24th call, and building an empty DataFrame each time would cost more than the
        model itself.

        Parameters
        ----------
        t_s : array (N,)
            Times of the poses, strictly increasing across calls.
        detector_pose_xyt : array (N, 3)
            World pose of the *detector* (the robot's pose composed with the mount).

        Returns
        -------
        dict of arrays, or None
            One entry per reported fix in each of the columns :data:`COLUMNS`:
            ``t`` (frame time plus latency), pose in the room frame of the reported
            projector (``room`` is its ID), the model's predicted variances, the number
            of spots seen (all rooms) and the two spots' intensities. A frame is taken
            at the first pose at or after each tick of the detector's clock (ticks
            every ``1 / rate_hz`` from the first time ever given). Frames without both
            spots of a room give no fix; neither do the first N - 1 frames of a window
            (a new room or a gap restarts it).
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        pose = np.asarray(detector_pose_xyt, dtype=float)
        if t.ndim != 1 or pose.ndim != 2 or pose.shape != (len(t), 3):
            raise ValueError(
                f"t_s (N,) and detector_pose_xyt (N, 3) must match, got {t.shape}, "
                f"{np.shape(detector_pose_xyt)}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(pose))):
            raise ValueError("t_s and detector_pose_xyt must be finite")
        if len(t) and (np.any(np.diff(t) <= 0) or t[0] <= self._last_t_s):
            raise ValueError("Northstar times must be strictly increasing across calls")
        if len(t) == 0:
            return None
        self._last_t_s = float(t[-1])
        if self._t0_s is None:
            self._t0_s = float(t[0])
        tick = np.floor((t - self._t0_s) * self.params.rate_hz + 1e-9).astype(np.int64)
        new = tick > np.maximum.accumulate(np.concatenate([[self._last_tick], tick[:-1]]))
        self._last_tick = int(tick[-1])
        idx = np.flatnonzero(new)
        if len(idx) == 0:
            return None
        frames = self._frames(pose[idx])
        room = self._hand_off(frames["q"])
        return self._window(t[idx], room, frames)

    def _window(self, t_frame, room, fr) -> dict[str, np.ndarray] | None:
        """Decide each frame's heading sign, then average runs of N frames of one room."""
        par = self.params
        n_win = par.window_size
        sel = np.clip(room, 0, None)
        rows = np.arange(len(room))

        def pick(a):
            """Per-frame value for the chosen room."""
            return a[rows, sel]

        theta = pick(fr["theta"])
        flipped = self._flip_rng.random(len(room)) < par.flip_probability(pick(fr["alpha_max"]))
        cur = {
            "room": room,
            "x": pick(fr["x"]),
            "y": pick(fr["y"]),
            "theta": np.where(flipped, -theta, theta),
            **{k: pick(fr[k]) for k in ("vnx", "vny", "vnt", "vbx", "vby", "vbt")},
        }
        n_new = len(room)
        if self._carry is not None:
            cur = {k: np.concatenate([self._carry[k], v]) for k, v in cur.items()}
        n_all = len(cur["room"])
        offset = n_all - n_new
        r = cur["room"]
        valid = r >= 0
        brk = np.ones(n_all, dtype=bool)
        brk[1:] = (r[1:] != r[:-1]) | ~valid[1:] | ~valid[:-1]
        start = np.maximum.accumulate(np.where(brk, np.arange(n_all), 0))
        count = np.arange(n_all) - start + 1
        emit = valid & (count >= n_win)
        emit[:offset] = False
        # keep the tail of the last run (at most N - 1 frames) for the next call
        if valid[-1] and n_win > 1:
            keep = slice(max(start[-1], n_all - (n_win - 1)), n_all)
            self._carry = {k: v[keep] for k, v in cur.items()}
        else:
            self._carry = None
        e = np.flatnonzero(emit)
        if len(e) == 0:
            return None
        win = e[:, None] - np.arange(n_win)[None, ::-1]  # (fixes, N) frame indices
        mean = {k: cur[k][win].mean(axis=1) for k in cur if k not in ("room", "theta")}
        # the mean of the headings as numbers, taken about their circular mean so that
        # noise across +-pi does no harm; a frame with the wrong sign still pulls it
        th = cur["theta"][win]
        ref = np.arctan2(np.sin(th).sum(axis=1), np.cos(th).sum(axis=1))
        theta_avg = wrap_angle(ref + wrap_angle(th - ref[:, None]).mean(axis=1))
        en = e - offset  # index among this call's frames
        ids = np.array([p.room_id for p in self.projectors])
        inten = fr["intensity"][en, room[en]]
        return {
            "t": t_frame[en] + par.latency_s,
            "x": mean["x"],
            "y": mean["y"],
            "theta": np.atleast_1d(theta_avg),
            "room": ids[room[en]],
            "var_x": mean["vnx"] / n_win + mean["vbx"],
            "var_y": mean["vny"] / n_win + mean["vby"],
            "var_theta": mean["vnt"] / n_win + mean["vbt"],
            "n_spots": fr["visible"][en].sum(axis=(1, 2)),
            "intensity_1": inten[:, 0],
            "intensity_2": inten[:, 1],
        }


def _fix_variance(q, m, theta, var_m2):
    """Variances of x, y (room frame) and theta of a fix from independent spot errors.

    ``q`` (n, 2, 2) are the spots in image axes, ``m`` (n, 2) their midpoint,
    ``var_m2`` (n, 2) each spot's error variance per axis. Linearising
    ``p = -R(theta) m``: an error ``e_i`` on spot i moves the fix by
    ``-R (e_i / 2 -/+ J m (b . e_i) / |dq|)``, with ``b`` the unit normal of the spot
    axis and ``J`` the quarter turn; the heading moves by ``-/+ b . e_i / |dq|``.
    """
    dq = q[:, 1] - q[:, 0]
    length = np.hypot(dq[:, 0], dq[:, 1])
    b = np.stack([-dq[:, 1], dq[:, 0]], axis=-1) / length[:, None]
    jm = np.stack([-m[:, 1], m[:, 0]], axis=-1) / length[:, None]
    cov = np.zeros((len(q), 2, 2))
    for sign, i in ((1.0, 0), (-1.0, 1)):
        a = 0.5 * np.eye(2)[None] + sign * jm[:, :, None] * b[:, None, :]
        cov += var_m2[:, i, None, None] * a @ a.transpose(0, 2, 1)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    cov = rot @ cov @ rot.transpose(0, 2, 1)
    return cov[:, 0, 0], cov[:, 1, 1], var_m2.sum(axis=1) / length**2


def _empty() -> pd.DataFrame:
    df = pd.DataFrame({c: pd.Series(dtype=float) for c in COLUMNS})
    return df.astype({"room": int, "n_spots": int})
