"""The benchmark's headline metric: the ride-and-gap cost J of one crossing, and the score s built on it.

Per crossing, over the N control steps k = 1..N (the gap h_k and carriage acceleration a2_k sampled at the
end of each control period, the initial state at t = 0 excluded)::

    J = mean_k ((h_k - h0) / (GAP_SCALE h0))^2 + mean_k (a2_k / (COMFORT_LIMIT_G g))^2

with GAP_SCALE = 0.1 (10 % of the vehicle's nominal gap h0), COMFORT_LIMIT_G = 0.05 (the ride-comfort limit
on the carriage, paper Section 4) and g the standard gravity 9.80665 m/s^2. Written with the two RMS parts
that ``maglev evaluate --json`` reports,

    rms_gap_dev        = sqrt(mean_k ((h_k - h0) / h0)^2)        (dimensionless)
    rms_acc_carriage_g = sqrt(mean_k (a2_k / g)^2)               (in g)
    J = (rms_gap_dev / GAP_SCALE)^2 + (rms_acc_carriage_g / COMFORT_LIMIT_G)^2.

J = 1 is, for example, a gap held 10 % off nominal on average with a still carriage. A crossing that does
not reach x = 2L (contact, loss of levitation, divergence, truncation) has J = inf and counts as failed.
In JSON (which has no inf) J is written as null exactly when the crossing failed.

The score of a controller on one episode is s = J_ref / J with the gap-pid cascade as reference:
1 = as good as gap-pid, higher is better, 0 for a failed crossing (docs/model.md §7).
"""
from __future__ import annotations

import math

from maglev_env.constants import J_GAP_SCALE

from ..common.defaults import COMFORT_LIMIT_G, G_M_S2

STANDARD_GRAVITY_M_S2 = G_M_S2  # 9.80665 m/s^2 (3rd CGPM, 1901), the g of J

GAP_SCALE = J_GAP_SCALE  # gap deviation that costs 1: 10 % of h0 (one definition: maglev_env.constants)
REFERENCE_CONTROLLER = "gap-pid"


def ride_gap_cost(rms_gap_dev: float, rms_acc_carriage_g: float, crossed: bool) -> float:
    """J from its two RMS parts (see the module docstring); inf when the vehicle did not cross."""
    if not crossed:
        return math.inf
    return (rms_gap_dev / GAP_SCALE) ** 2 + (rms_acc_carriage_g / COMFORT_LIMIT_G) ** 2


def score(cost: float, reference_cost: float) -> float:
    """s = J_ref / J: 0 for a failed crossing (J = inf); NaN where the reference itself failed (no scale).

    A crossing with J = 0 (a perfectly held gap and a still carriage, never seen in practice) scores inf.
    """
    if not math.isfinite(reference_cost):
        return math.nan
    if math.isinf(cost):
        return 0.0
    return math.inf if cost == 0.0 else reference_cost / cost
