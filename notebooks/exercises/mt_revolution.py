"""Exercise ex-speed_estimation-3 (chapter Speed from encoder pulses): M/T over one
revolution.

Fill in ``mt_revolution_speed`` and check it with

    indoorloc check mt-revolution notebooks/exercises/mt_revolution.py
"""


def mt_revolution_speed(edge_times_s, edge_counts, t_eval_s, rad_per_count, counts_per_rev):
    """Speed from the newest edge and the edge one revolution before it.

    Parameters
    ----------
    edge_times_s : array, shape (M,)
        Capture times of the encoder's edges, increasing.
    edge_counts : array of int, shape (M,)
        The counter's value at each edge (one count per edge, increasing).
    t_eval_s : array, shape (K,)
        Times at which to estimate the speed.
    rad_per_count : float
        Shaft angle of one count, rad.
    counts_per_rev : int
        Counts in one revolution of the disc.

    Returns
    -------
    array, shape (K,)
        rad/s at each evaluation time: the angle between the newest edge captured at or
        before that time and the edge ``counts_per_rev`` counts earlier, over the time
        between those two edges. NaN where no such pair of edges exists yet.
    """
    raise NotImplementedError
