"""A filter's health, judged by its own innovations: windowed NIS against chi-square bounds.

A consistent filter's normalised innovation squared (NIS) of a ``dof``-dimensional
update is chi-square with ``dof`` degrees of freedom (Bar-Shalom, Li & Kirubarajan 2001,
Sec. 5.4.2). :class:`HealthMonitor` takes, per stream, successive windows of
:attr:`HealthParams.window_n` NIS values of the filter's gated updates, accepted or not,
each clipped at its gate. When the window's *median* passes its upper bound the filter
is *divergent* on that stream: its covariance is too small for what the sensor sees, or
its state has left the truth and the gate now rejects every reading that could bring it
back (a filter that loses its landmarks this way never recovers by itself). The bound
is the ``prob`` quantile of the median of ``N`` independent chi-square(dof) values: the
``k``-th smallest of ``N`` uniforms is Beta(k, N - k + 1), so

    bound = chi2.ppf(beta.ppf(prob, k, N - k + 1), dof),   k = ceil(N / 2).      (H1)

The median, not the mean (the time-average NIS test): a sensor whose readings now and
then err far beyond their stated noise (a flipped Northstar heading, a reflection) puts
a few values at the gate, and three of twenty at a 3-dof gate lift the mean past its
bound while the filter is fine; on simulated experiment 2 that inflated a consistent
filter's covariance 2 to 5 times a run. A lost filter has most of its window at the
gate, and its median says so as clearly as its mean.

The response is documented and the same for every stream: the pose block of P is
inflated by the window's mean (clipped) NIS over ``dof`` (the factor by which the innovations
exceed their prediction; at most :attr:`HealthParams.max_inflation`). Inflating P
widens the gate, so a filter that had rejected every reading takes them again. A
beacon stream has a second response in the filter itself: after
``EKFParams.reacquire_after`` gated-out fixes in a row the pose resets to the fix.
Both are counted (:attr:`HealthMonitor.events`) and reach the estimate's ``health``
column (:func:`~indoorloc.fusion.base.localize`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["HEALTH_CODES", "HealthEvent", "HealthMonitor", "HealthParams", "inflate_pose"]

HEALTH_CODES = ("ok", "inflated", "reset")
"""Values of an estimate's ``health`` column, in rising order of severity."""


@dataclass(frozen=True)
class HealthParams:
    """Settings of :class:`HealthMonitor`, each with its reason."""

    window_n: int = 20
    """Updates per stream in the window: a few seconds of landmarks or fixes, long
    enough that the mean of a consistent filter's NIS stays near ``dof``."""
    prob: float = 0.999
    """Quantile of the median of N chi-square(dof) values that the window's median must
    pass (Eq. H1): one false alarm in a thousand windows of a consistent filter."""
    max_inflation: float = 100.0
    """Largest factor one response multiplies the pose covariance by."""


@dataclass(frozen=True)
class HealthEvent:
    """One response of the monitor (or of the filter's own reset)."""

    t_s: float
    stream: str
    action: str
    """``"inflated"`` (P's pose block scaled by ``factor``) or ``"reset"`` (pose from a fix)."""
    mean_nis: float
    """Mean clipped NIS over the window that triggered it (NaN for a reset)."""
    factor: float


class HealthMonitor:
    """Windowed NIS per stream; :meth:`add` says when to inflate and by how much.

    Parameters
    ----------
    params : HealthParams
    gates : dict dof -> float
        The filter's chi-square gate for each measurement dimension (the clip of a NIS).
    """

    def __init__(self, params: HealthParams, gates: dict[int, float]):
        from scipy.stats import beta, chi2

        self.params = params
        self.gates = dict(gates)
        n = params.window_n
        self.rank = (n + 1) // 2
        """The window's median is its ``rank``-th smallest NIS."""
        q = float(beta.ppf(params.prob, self.rank, n - self.rank + 1))
        self.bounds = {k: float(chi2.ppf(q, k)) for k in self.gates}
        """Upper bound on a window's median NIS, per dof."""
        self._windows: dict[str, deque] = {}
        self.events: list[HealthEvent] = []

    def add(self, t_s: float, stream: str, nis: float, dof: int) -> float | None:
        """Record one update's NIS; return the inflation factor if the window fails, else None."""
        w = self._windows.get(stream)
        if w is None:
            w = self._windows[stream] = deque(maxlen=self.params.window_n)
        w.append(min(nis, self.gates[dof]) if math.isfinite(nis) else self.gates[dof])
        if len(w) < self.params.window_n:
            return None
        median = sorted(w)[self.rank - 1]
        mean = sum(w) / len(w)
        w.clear()  # windows do not overlap: each is one test at the stated false-alarm rate
        if median <= self.bounds[dof]:
            return None
        factor = min(mean / dof, self.params.max_inflation)
        self.events.append(HealthEvent(t_s, stream, "inflated", mean, factor))
        return factor

    def reset(self, t_s: float, stream: str) -> None:
        """The filter reset its pose to a fix: record it and restart the stream's window."""
        self._windows.pop(stream, None)
        self.events.append(HealthEvent(t_s, stream, "reset", float("nan"), float("nan")))

    def counts(self) -> dict[str, dict[str, int]]:
        """Responses per stream and action."""
        out: dict[str, dict[str, int]] = {}
        for e in self.events:
            out.setdefault(e.stream, {}).setdefault(e.action, 0)
            out[e.stream][e.action] += 1
        return out

    def spans(self, merge_s: float = 10.0) -> list[tuple[float, float, int]]:
        """(first, last, responses) of each run of responses closer than ``merge_s``."""
        spans: list[list] = []
        for e in sorted(self.events, key=lambda e: e.t_s):
            if spans and e.t_s - spans[-1][1] <= merge_s:
                spans[-1][1] = e.t_s
                spans[-1][2] += 1
            else:
                spans.append([e.t_s, e.t_s, 1])
        return [tuple(s) for s in spans]


def inflate_pose(P: np.ndarray, factor: float) -> np.ndarray:
    """``D P D`` with ``D = diag(sqrt(factor) on x, y, theta; 1 on the other states)``.

    The pose variances grow by ``factor``, their correlations with each other and with
    the other states (bias, scales) are kept, and P stays positive definite.
    """
    d = np.ones(len(P))
    d[:3] = np.sqrt(factor)
    return P * np.outer(d, d)
