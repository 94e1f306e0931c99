"""Constants shared by the env, its reports and the controllers (one definition each).

The physics' own gravity (p0 = (m1 + m2) g with g = 9.8 m/s^2, the paper's value) is
``params.GRAVITY_M_S2``; ``G_M_S2`` here only converts accelerations to "g" for the ride-comfort limit and
reports (docs/model.md §7).
"""
from __future__ import annotations

G_M_S2 = 9.80665            # m/s^2 per g: the standard gravity (scipy.constants.g), for "in g" and the cost J
COMFORT_LIMIT_G = 0.05      # ride-comfort limit of the carriage acceleration (g): J's comfort scale
J_GAP_SCALE = 0.1           # J's gap scale, in h0: a gap deviation of 10 % of h0 costs 1 (docs/model.md §7)
MIN_SPEED_KMH = 100.0       # lowest speed of the env's default range and of the benchmark grid
MAX_SPEED_KMH = 450.0       # highest speed: the env's default range, the grid, the observation's speed scale
GRID_KMH = tuple(float(s) for s in range(100, 451, 25))  # benchmark speeds, 100..450 km/h step 25
DEFAULT_DV_FACTOR = 4.0     # default action range delta_v_max_V = 4 V0 (docs/model.md §7)
