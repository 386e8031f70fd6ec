"""Offline and incremental: the whole log as one factor graph, solved with GTSAM.

An online filter's estimate at time t uses only the past; for a log one already has,
every pose can use every reading. A *factor graph* states the problem as a product of
factors, each a function of a few *variables*, and its maximum is the estimate
(Dellaert & Kaess 2017, *Factor Graphs for Robot Perception*). Here:

variables
    ``X(k)``: the robot's pose (Pose2) at keyframe k; ``L(j)``: landmark j's position;
    for Northstar's fixes (a beacon that names no marker), its frame's error: ``F(j)``
    along the log (one per :attr:`GraphParams.frame_node_travel_m` of travel), the
    frame's constant offsets ``O`` and its scale and heading gradient ``G``.
factors
    * *odometry* (BetweenFactorPose2) between consecutive keyframes: the wheels' travel
      and the gyro's turn integrated along the mid-point arc (thesis Eq. 3-7) from the
      filter's own inputs, with the filter's along-track, cross-track ("lateral slack")
      and heading noise propagated over the steps;
    * *landmark sighting* (BearingRangeFactor2D): range and bearing from the sensor,
      through its mount, to a landmark of ``landmarks.csv`` (whose stated position std
      is the landmark's prior);
    * *beacon fix*: the sensor's pose in the room, through its mount, as a prior on the
      pose (PriorFactorPose2), or, for Northstar, as a between-factor from its frame
      variable ``F(j)``; where the heading is ambiguous, the sensor's position alone
      (GTSAM's known-landmark factor, through the lever arm of the mount);
    * *frame error* (linear factors): ``F(j)`` as the coloured filter's blocks have it,
      a Gauss-Markov error in travel on top of ``O`` and of what ``G`` puts at that
      place (:meth:`_GraphBuilder.frame_factors`, :func:`frame_chain`);
    * robust (Huber) kernels on every absolute reading: one wild reading costs linearly,
      not quadratically.

Every factor is GTSAM's own (a factor written in Python is called back per factor per
iteration and copied the graph's values each time: a hundred of them made a solve four
times slower, and the cost grew with the square of the log's length).

Poses are *keyframes*, one every :attr:`GraphParams.keyframe_travel_m` of travel or
:attr:`GraphParams.keyframe_turn_rad` of turn. A reading hangs on the keyframe before
it, through the dead-reckoned motion since, whose covariance joins the reading's
(:mod:`.readings`); the output is carried from the keyframes either side of every
instant the filter reports, covariance included (:func:`.motion._carry`).

The calibration unknowns of the motion, ``C`` = (gyro bias rad/s, odometry speed scale,
odometry turn scale), one vector for the log (thesis Eq. 9: the bias is constant), and
the landmark sensor's range offset are solved with the poses by rounds: one
Gauss-Newton iteration of the graph at the current calibration (Levenberg-Marquardt's
where that step raises the error), then the calibration that minimises the same
factors given the poses, in closed form (:func:`.motion.calibration_update`,
:func:`.readings.sensor_update`; the standstill gyro samples read the bias as the
filter's zero-rate update does). The odometry factors depend on ``C`` through the whole
integration, which no native factor expresses; the rounds keep them GTSAM's own and
converge with the poses, each costing one linear solve.

Where the log does not state the landmark sensor's mount, its yaw and range offset are
a variable of the graph, ``S``: the poses' headings absorb most of a change of the yaw,
so solved in turn the two crawl (MRCLAM's ran into the round cap, 15); solved together
they converge in a few rounds. GTSAM's Python has no bearing-range factor through an
unknown mount, so those sightings are linear factors of (pose, landmark, ``S``),
relinearised every round (:func:`.graph._linear_sightings`); their Jacobians are those
of GTSAM's own factor (a test checks them to 1e-12).

``smoother`` solves the graph in batch from the EKF's estimate and reports each pose
with its marginal covariance, so its NEES means what a filter's does. ``isam2`` adds
the factors as the robot drives and updates the estimate with iSAM2 (Kaess et al.
2012): an online method, its estimate at t from the past only. Northstar's frame chain
grows with it a variable at a time, its factors summing to the batch graph's chain
(the chain's end term replaced when the next variable comes).

GTSAM is imported only in this package, and only when a graph is built.
"""

from .graph import GraphParams, _GraphBuilder, sensor_model
from .motion import _Motion, dead_reckoning
from .readings import frame_chain
from .smoother import BatchSmoother, ISAM2Smoother

__all__ = [
    "BatchSmoother",
    "GraphParams",
    "ISAM2Smoother",
    "_GraphBuilder",
    "_Motion",
    "dead_reckoning",
    "frame_chain",
    "sensor_model",
]
