"""What the command-line tests share: the CSV layout and a short problem that solves in seconds."""

CSV_COLUMNS = [
    "time",
    "road_displacement",
    "passive_body_displacement",
    "air_body_displacement",
    "air_body_displacement_collocation",
    "error",
]
MAX_GAP = 5e-4  # m, the default [validation] max_gap, not relaxed

# A short problem that solves in about 2 s. Mesh: 40 intervals/s with the default
# coarse first solve at 20/s. Not 20/s without the coarse solve: there Ipopt
# converges, but the integrator check fails on the square road (collocation gap
# 3.6 mm, and the integrator's NRMSE differs from the collocation's by 2.9 %, more
# than the fixed 2 % of airspring.analysis.validation.NRMSE_AGREEMENT, so relaxing max_gap
# would not be enough): 20/s is too coarse for the wheel ringing after each jump.
# Nor 40/s without the coarse solve: Ipopt then hits max_iter = 500 (35 s).
# 60/s without it passes too, but takes 3.6 s against 2.2 s.
SHORT = """\
title = "short test problem"
horizon = 2.0

[[roads]]
kind = "sine"
amplitude = 0.1
frequency = 1.0

[[roads]]
kind = "square"
amplitude = 0.1
frequency = 1.0

[mesh]
intervals_per_second = 40.0
coarse_intervals_per_second = 20.0

[smoothing]
eps = [1e-2, 1e-3]
"""
