"""Finite-element Euler-Bernoulli beam with cubic Hermite elements (independent reference).

A uniform beam (flexural rigidity EI, mass per length m) on point supports: either one simply supported
span (supports at 0 and L) or the two-span continuous beam (supports at 0, L, 2L). Each node carries the
deflection w (positive downward, any sign convention works for the linear problems here) and the
rotation theta = dw/dx. The element matrices are the standard consistent ones for an element of
length l:

    K_e = EI/l^3 [[ 12,   6l,  -12,   6l ],        M_e = m l/420 [[ 156,  22l,   54,  -13l ],
                  [ 6l,  4l^2, -6l,  2l^2],                       [ 22l, 4l^2,  13l, -3l^2 ],
                  [-12,  -6l,   12,  -6l ],                       [  54,  13l,  156, -22l  ],
                  [ 6l,  2l^2, -6l,  4l^2]]                       [-13l, -3l^2, -22l, 4l^2 ]]

Supports are imposed as constraints (w = 0 at the support nodes: the corresponding rows and columns
are removed). The moment-free ends (u'' = 0) are natural conditions and need nothing.

* :func:`natural_modes` solves ``K phi = omega^2 M phi`` (in the inverse, well-conditioned form with
  ``scipy.sparse.linalg.eigsh``, then refined by the Rayleigh quotient, see there); the Hermite element
  converges like h^4 in the eigenvalues, so a few hundred elements per span give ~1e-9 relative
  accuracy for the first dozen modes.
* :func:`static_deflection` solves ``K w = f`` for a point load P at x = a. Between point loads and
  supports the exact static deflection is a cubic, which the Hermite element represents exactly, so
  the nodal values (and the Hermite interpolant in between) are exact up to round-off when a load
  point coincides with a node; a load inside an element is lumped with the consistent (Hermite) load
  vector, which is still exact at the nodes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.linalg


@dataclass
class HermiteBeam:
    """Assembled, constrained FE model of a one- or two-span beam.

    Attributes: ``nodes`` (x of every node), ``K``, ``M`` (reduced to the free DOFs, scipy.sparse CSC:
    the matrices are banded), ``free`` (indices
    of the free DOFs in the full vector [w0, th0, w1, th1, ...]), ``span``, ``n_spans``, ``EI``, ``m``.
    """

    span: float
    n_spans: int
    EI: float
    m: float
    nodes: np.ndarray
    K: scipy.sparse.csc_matrix
    M: scipy.sparse.csc_matrix
    free: np.ndarray
    n_dof_full: int

    @property
    def length(self) -> float:
        return self.span * self.n_spans

    def expand(self, reduced: np.ndarray) -> np.ndarray:
        """Full DOF vector(s) from reduced ones (constrained DOFs set to zero); works on columns."""
        reduced = np.asarray(reduced)
        full = np.zeros((self.n_dof_full,) + reduced.shape[1:])
        full[self.free] = reduced
        return full

    def interpolate(self, full: np.ndarray, x) -> np.ndarray:
        """Deflection w(x) from a full DOF vector by the element's Hermite shape functions."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        n_el = len(self.nodes) - 1
        le = self.nodes[1] - self.nodes[0]
        e = np.clip(np.floor(x / le).astype(int), 0, n_el - 1)
        s = (x - self.nodes[e]) / le
        N = _hermite(s, le)  # (4, len(x))
        dofs = np.stack([2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3])  # (4, len(x))
        return np.einsum("kp,kp...->p...", N, full[dofs])


def _hermite(s: np.ndarray, le: float) -> np.ndarray:
    """Cubic Hermite shape functions at local coordinate s in [0, 1] for (w_i, th_i, w_j, th_j)."""
    s = np.asarray(s, dtype=float)
    return np.stack([
        1.0 - 3.0 * s ** 2 + 2.0 * s ** 3,
        le * (s - 2.0 * s ** 2 + s ** 3),
        3.0 * s ** 2 - 2.0 * s ** 3,
        le * (-s ** 2 + s ** 3),
    ])


def build_beam(span: float, EI: float, m: float, n_spans: int = 2, elements_per_span: int = 200) -> HermiteBeam:
    """Assemble the constrained stiffness and consistent mass matrices of the beam."""
    if n_spans not in (1, 2):
        raise ValueError("n_spans must be 1 or 2")
    n_el = elements_per_span * n_spans
    le = span / elements_per_span
    nodes = np.linspace(0.0, span * n_spans, n_el + 1)
    ke = EI / le ** 3 * np.array([
        [12.0, 6.0 * le, -12.0, 6.0 * le],
        [6.0 * le, 4.0 * le ** 2, -6.0 * le, 2.0 * le ** 2],
        [-12.0, -6.0 * le, 12.0, -6.0 * le],
        [6.0 * le, 2.0 * le ** 2, -6.0 * le, 4.0 * le ** 2],
    ])
    me = m * le / 420.0 * np.array([
        [156.0, 22.0 * le, 54.0, -13.0 * le],
        [22.0 * le, 4.0 * le ** 2, 13.0 * le, -3.0 * le ** 2],
        [54.0, 13.0 * le, 156.0, -22.0 * le],
        [-13.0 * le, -3.0 * le ** 2, -22.0 * le, 4.0 * le ** 2],
    ])
    n_dof = 2 * (n_el + 1)
    dofs = 2 * np.arange(n_el)[:, None] + np.arange(4)[None, :]  # (n_el, 4) global DOFs per element
    rows = np.repeat(dofs, 4, axis=1).ravel()
    cols = np.tile(dofs, (1, 4)).ravel()
    K = scipy.sparse.coo_matrix((np.tile(ke.ravel(), n_el), (rows, cols)), shape=(n_dof, n_dof)).tocsc()
    M = scipy.sparse.coo_matrix((np.tile(me.ravel(), n_el), (rows, cols)), shape=(n_dof, n_dof)).tocsc()
    support_nodes = [i * elements_per_span for i in range(n_spans + 1)]
    constrained = {2 * i for i in support_nodes}  # w = 0 at the supports
    free = np.array([d for d in range(n_dof) if d not in constrained])
    return HermiteBeam(span, n_spans, EI, m, nodes, K[free][:, free].tocsc(), M[free][:, free].tocsc(), free, n_dof)


def natural_modes(beam: HermiteBeam, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """First ``n_modes`` circular frequencies (rad/s) and nodal deflections (n_nodes, n_modes)."""
    omega, full = natural_modes_full(beam, n_modes)
    return omega, full[0::2]


def natural_modes_full(beam: HermiteBeam, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """First ``n_modes`` circular frequencies (rad/s) and full DOF vectors (n_dof_full, n_modes).

    Round-off matters here: K is ill-conditioned (cond ~ n_elements^4), and solving ``K phi = lam M phi``
    for its *smallest* eigenvalues directly loses ~eps * lam_max / lam_1 (1e-6 relative at 200 elements
    per span). So the problem is solved in the inverse (shift-invert about 0) form ``M phi = mu K phi``
    for the *largest* mu = 1/omega^2 (``scipy.sparse.linalg.eigsh`` with ``sigma=0``, a sparse LU of K),
    and each frequency is then refined by the Rayleigh quotient ``EI int (w'')^2 dx / (phi^T M phi)``
    with the strain energy integrated element by element from the Hermite curvature (3-point Gauss,
    exact for the quadratic-squared integrand), which involves no cancellation of large stiffness
    terms. The result converges like h^4 from above (Rayleigh-Ritz): ~4e-9 relative for the 12th
    two-span mode at 400 elements per span.
    """
    _, vec = scipy.sparse.linalg.eigsh(beam.K, k=n_modes, M=beam.M, sigma=0.0, which="LM", tol=0.0)
    full = beam.expand(vec)
    kinetic = np.einsum("im,im->m", vec, beam.M @ vec)
    omega = np.sqrt(beam.EI * strain_integral(beam, full) / kinetic)
    order = np.argsort(omega)
    return omega[order], full[:, order]


def strain_integral(beam: HermiteBeam, full: np.ndarray) -> np.ndarray:
    """int (w'')^2 dx over the beam for full DOF vectors (columns), by element-wise Gauss quadrature."""
    le = beam.nodes[1] - beam.nodes[0]
    n_el = len(beam.nodes) - 1
    dofs = np.stack([2 * np.arange(n_el) + k for k in range(4)])  # (4, n_el)
    nodal = full[dofs]  # (4, n_el, n_modes)
    gauss_s, gauss_w = np.polynomial.legendre.leggauss(3)
    total = 0.0
    for s, wq in zip(0.5 * (gauss_s + 1.0), 0.5 * gauss_w):
        B = np.array([(-6.0 + 12.0 * s) / le ** 2, (-4.0 + 6.0 * s) / le,
                      (6.0 - 12.0 * s) / le ** 2, (-2.0 + 6.0 * s) / le])
        curvature = np.einsum("k,ke...->e...", B, nodal)
        total = total + wq * le * np.sum(curvature ** 2, axis=0)
    return total


def static_deflection(beam: HermiteBeam, load: float, position: float, x) -> np.ndarray:
    """Static deflection w(x) (same sign as ``load``) under a point load ``load`` at ``position``."""
    le = beam.nodes[1] - beam.nodes[0]
    n_el = len(beam.nodes) - 1
    e = int(min(max(np.floor(position / le + 1e-12), 0), n_el - 1))
    s = (position - beam.nodes[e]) / le
    f = np.zeros(beam.n_dof_full)
    f[2 * e: 2 * e + 4] += load * _hermite(np.array(s), le)
    w = scipy.sparse.linalg.spsolve(beam.K, f[beam.free])
    return beam.interpolate(beam.expand(w), x)


def simply_supported_midspan_static(load: float, span: float, EI: float) -> float:
    """Textbook P L^3 / (48 EI): the deflection at mid-span of one span under P at mid-span."""
    return load * span ** 3 / (48.0 * EI)


def simply_supported_point_load(load: float, position: float, length: float, EI: float, x) -> np.ndarray:
    """Closed-form deflection of one simply supported beam (length l) under a point load at ``position``.

    For x <= a: w = P b x (l^2 - b^2 - x^2) / (6 l EI) with b = l - a; for x > a the mirror image.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    a, l = position, length
    left = x <= a
    xs = np.where(left, x, l - x)       # distance from the nearer-to-x end, mirrored
    bs = np.where(left, l - a, a)       # distance of the load from the far end
    return load * bs * xs * (l ** 2 - bs ** 2 - xs ** 2) / (6.0 * l * EI)


def two_span_static_closed_form(load: float, position: float, span: float, EI: float, x) -> np.ndarray:
    """Two-span continuous beam (supports 0, L, 2L) under a point load, by superposition (force method).

    The beam over 0..2L without the middle support deflects w_P(x) under the load; the middle reaction
    R makes w(L) = 0: w = w_P - R w_1 with w_1 the deflection under a unit load at L. Independent of the
    FE model, used to check it.
    """
    l = 2.0 * span
    w_p = simply_supported_point_load(load, position, l, EI, x)
    w_1 = simply_supported_point_load(1.0, span, l, EI, x)
    R = simply_supported_point_load(load, position, l, EI, [span])[0] / simply_supported_point_load(1.0, span, l, EI, [span])[0]
    return w_p - R * w_1
