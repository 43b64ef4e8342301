"""Experiments: sweeps of training runs on Ray Tune, results tables with confidence intervals
(of policies, and of a sweep's trials), and their small statistics."""
