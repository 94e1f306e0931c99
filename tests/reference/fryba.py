"""Fryba's closed-form response of a simply supported span to a constant moving force (independent reference).

Problem (L. Fryba, *Vibration of Solids and Structures under Moving Loads*, Ch. 1): an undamped uniform
Bernoulli-Euler beam, span L, flexural rigidity EI, mass per length m, simply supported, at rest and
undeflected at t = 0, when a constant force P enters at x = 0 and crosses at constant speed v:

    m u_tt + EI u_xxxx = P delta(x - v t)  for 0 <= t <= T = L/v,   free vibration afterwards.

With the exact modes sin(n pi x / L) (int sin^2 = L/2) the modal equations are

    q_n'' + omega_n^2 q_n = (2P / (m L)) sin(Omega_n t),   omega_n = (n pi / L)^2 sqrt(EI/m),
                                                           Omega_n = n pi v / L,

and from rest (for Omega_n != omega_n)

    q_n(t) = 2P / (m L (omega_n^2 - Omega_n^2)) * (sin(Omega_n t) - (Omega_n/omega_n) sin(omega_n t)),

or, at resonance Omega_n = omega_n, q_n = P / (m L omega_n^2) * (sin(omega_n t) - omega_n t cos(omega_n t)).
After the force leaves (t > T) each mode vibrates freely from (q_n(T), q_n'(T)).
u(x, t) = sum_n q_n(t) sin(n pi x / L); the series converges like n^-4.

Fryba's speed parameter is alpha = v / (2 L f1) = Omega_1 / omega_1, and the reference deflection is the
static mid-span deflection under P at mid-span, u0 = P L^3 / (48 EI).
"""
from __future__ import annotations

import numpy as np


def speed_for_alpha(alpha: float, span: float, EI: float, m: float) -> float:
    """v = alpha * 2 L f1 with f1 = omega_1 / (2 pi) the first natural frequency (Hz)."""
    omega1 = (np.pi / span) ** 2 * np.sqrt(EI / m)
    return alpha * 2.0 * span * omega1 / (2.0 * np.pi)


def static_midspan(P: float, span: float, EI: float) -> float:
    """u0 = P L^3 / (48 EI)."""
    return P * span ** 3 / (48.0 * EI)


def modal_response(P: float, v: float, span: float, EI: float, m: float, t, n_terms: int = 101):
    """(q, q') of the first ``n_terms`` modes at the times ``t``: arrays of shape (n_terms, len(t))."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    n = np.arange(1, n_terms + 1, dtype=float)[:, None]
    omega = (n * np.pi / span) ** 2 * np.sqrt(EI / m)
    Omega = n * np.pi * v / span
    F = 2.0 * P / (m * span)
    T = span / v

    def forced(tt):
        resonant = np.abs(omega - Omega) <= 1e-9 * omega
        d = np.where(resonant, 1.0, omega ** 2 - Omega ** 2)
        q = F / d * (np.sin(Omega * tt) - Omega / omega * np.sin(omega * tt))
        qd = F / d * Omega * (np.cos(Omega * tt) - np.cos(omega * tt))
        q_res = F / (2.0 * omega ** 2) * (np.sin(omega * tt) - omega * tt * np.cos(omega * tt))
        qd_res = 0.5 * F * tt * np.sin(omega * tt)
        return np.where(resonant, q_res, q), np.where(resonant, qd_res, qd)

    q_in, qd_in = forced(np.minimum(t, T)[None, :])
    qT, qdT = forced(np.array([[T]]))
    s = np.maximum(t - T, 0.0)[None, :]
    q_free = qT * np.cos(omega * s) + qdT / omega * np.sin(omega * s)
    qd_free = -qT * omega * np.sin(omega * s) + qdT * np.cos(omega * s)
    after = (t > T)[None, :]
    return np.where(after, q_free, q_in), np.where(after, qd_free, qd_in)


def deflection(P: float, v: float, span: float, EI: float, m: float, x, t, n_terms: int = 101) -> np.ndarray:
    """u(x, t) (same sign as P), shape (len(x), len(t)); free vibration after the force has left."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    q, _ = modal_response(P, v, span, EI, m, t, n_terms)
    n = np.arange(1, q.shape[0] + 1, dtype=float)
    return np.sin(np.outer(x, n) * np.pi / span) @ q


def midspan_dynamic_factor(alpha: float, after_exit: bool, n_terms: int = 101, n_samples: int = 4001) -> float:
    """max_t u(L/2, t) / u0 for the speed parameter ``alpha`` (dimensionless: any L, EI, m give the same).

    ``after_exit = False``: the maximum while the force is on the span (0 <= t <= L/v);
    ``after_exit = True``: the maximum over the passage and the free vibration that follows (one full
    period of the first mode after the exit is enough, the free motion being periodic in that mode).
    """
    span, EI, m, P = 1.0, 1.0, 1.0, 1.0
    v = speed_for_alpha(alpha, span, EI, m)
    T = span / v
    T1 = 2.0 * np.pi / ((np.pi / span) ** 2 * np.sqrt(EI / m))
    t_end = T + (2.0 * T1 if after_exit else 0.0)
    t = np.linspace(0.0, t_end, n_samples)
    u = deflection(P, v, span, EI, m, [0.5 * span], t, n_terms)[0]
    # refine the maximum around the best sample (the response is smooth)
    k = int(np.argmax(u))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, len(t) - 1)]
    fine = np.linspace(lo, hi, 2001)
    return float(deflection(P, v, span, EI, m, [0.5 * span], fine, n_terms)[0].max() / static_midspan(P, span, EI))
