"""Reference solution: M/T over one revolution (chapter Speed from encoder pulses)."""

import numpy as np


def mt_revolution_speed(edge_times_s, edge_counts, t_eval_s, rad_per_count, counts_per_rev):
    te = np.asarray(edge_times_s, dtype=float)
    ce = np.asarray(edge_counts, dtype=np.int64)
    m = np.searchsorted(te, t_eval_s, side="right") - 1
    newest = ce[np.maximum(m, 0)]
    j = np.searchsorted(ce, newest - counts_per_rev)
    ok = (m >= 0) & (newest - counts_per_rev >= ce[0])
    out = np.full(np.shape(t_eval_s), np.nan)
    out[ok] = (ce[m[ok]] - ce[j[ok]]) * rad_per_count / (te[m[ok]] - te[j[ok]])
    return out
