"""Estimators that need no fusion: odometry (thesis Eq. 1-8) and encoder speed (Eq. 12-18)."""
