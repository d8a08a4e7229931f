"""Bellman-optimal dual control of the integrator with an unknown gain (a yardstick for every law).

The problem (Åström & Helmersson 1986; Åström & Wittenmark, *Adaptive Control*, ch. on dual control):

.. math::

    y(k) = y(k-1) + b\\,u(k-1) + e(k), \\qquad e(k) \\sim N(0, \\sigma^2)\\ \\text{i.i.d.}, \\qquad
    b \\sim N(\\hat b(0), P(0)),

loss :math:`E \\sum_{k=1}^{T} y(k)^2` (y* = 0, no input penalty). The Kalman filter for b is exact,

.. math::

    \\varepsilon = y(k) - y(k-1) - \\hat b u, \\quad
    \\hat b' = \\hat b + \\frac{P u}{\\sigma^2 + u^2 P}\\,\\varepsilon, \\quad
    P' = \\frac{\\sigma^2 P}{\\sigma^2 + u^2 P},

so the hyperstate (y, b_hat, P) is sufficient. In the normalised variables

.. math::

    \\eta = y/\\sigma, \\qquad \\beta = \\hat b/\\sqrt{P}, \\qquad v = \\sqrt{P}\\,u/\\sigma

one step is, with :math:`\\xi = \\varepsilon / (\\sigma\\sqrt{1+v^2}) \\sim N(0, 1)`
(derivation in :func:`transition`),

.. math::

    \\eta' = \\eta + \\beta v + \\sqrt{1+v^2}\\,\\xi, \\qquad
    \\beta' = \\beta\\sqrt{1+v^2} + v\\,\\xi,

and the loss in units of sigma^2 obeys Bellman's recursion with n steps to go

.. math::

    V_0 = 0, \\qquad V_n(\\eta, \\beta) = \\min_v \\Big[(\\eta + \\beta v)^2 + 1 + v^2
        + E_\\xi\\, V_{n-1}(\\eta', \\beta')\\Big].

:func:`solve` tabulates :math:`V_n` and the optimal policy on a grid (class :class:`Grid`), the
expectation by Gauss-Hermite quadrature, the minimisation by a coarse input grid followed by a
golden-section search per grid point (vectorised numpy over the whole grid).

Symmetries used (exact): :math:`V_n(\\eta,\\beta) = V_n(-\\eta,\\beta) = V_n(\\eta,-\\beta)` (v -> -v,
xi -> -xi), so the grid covers eta >= 0, beta >= 0, and the policy is odd in eta and in beta.
The policy is tabulated as :math:`w = v\\sqrt{1+\\beta^2}`, which is finite at both ends of the
beta axis: at beta = 0 it is the probing input v, at beta -> infinity (b known) it tends to the
minimum-variance value -eta; in the plant's units :math:`u = \\sigma w / \\sqrt{\\hat b^2 + P}`.

**Input penalty** (``solve(..., penalty=True)``): the loss :math:`E \\sum_{k=1}^{T} [y(k)^2 + \\rho u(k-1)^2]`
adds :math:`\\rho u^2 / \\sigma^2 = \\kappa v^2` with :math:`\\kappa = \\rho / P` to the stage cost. The
normalisation leaves one number, carried as the third state
:math:`\\gamma = \\sqrt{\\rho / (\\hat b^2 + P)}`, so :math:`\\kappa = \\gamma^2 (1 + \\beta^2)`; it moves
with beta' (:func:`penalty_transition`) and tends to :math:`\\sqrt{\\rho} / |b|` as b is learnt, so the
tables serve every rho at once. gamma = 0 is the problem without a penalty (and its tables, exactly);
with b known the problem is the scalar LQ regulator (:func:`_known_gain_step`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from dualopt.elementwise import clip, where
from dualopt.errors import ConfigError
from dualopt.plants import DARMAPlant
from dualopt.registry import register_plant
from dualopt.validate import count, finite_number, positive_number

#: golden ratio conjugate, the golden-section step
_GOLD = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class Grid:
    """The normalised (eta, beta) grid, quadrature and input search of :func:`solve`.

    Grid bounds and rules (all stated here, used nowhere else):

    * eta nodes: ``n_eta`` equally spaced on [0, ``eta_max``] (|eta| is used, V is even in eta).
      Between nodes V is interpolated **linearly in eta^2** (exact for V = a + c eta^2, the form of
      V_1 and of the large-|eta| growth); beyond ``eta_max`` it is extrapolated linearly in eta^2
      from the last two nodes. The policy w is interpolated and extrapolated linearly in eta.
    * beta nodes: ``n_beta`` nodes equally spaced in asinh(beta) on [0, ``beta_max``], plus the
      node beta = infinity (b known). Along beta both V and w are interpolated **linearly in
      t = beta^2 / (1 + beta^2)**, t in [0, 1] (V_1 = 1 + eta^2 (1 - t) is linear in t), so no
      extrapolation is needed in beta. At t = 1: V_n = n (the minimum-variance loss, reached with
      known b from any eta) and w = -eta (u = -y/b); with an input penalty, the regulator of the
      known gain (:func:`_known_gain_step`).
    * gamma nodes (input penalty only, ``solve(..., penalty=True)``): gamma = sqrt(rho / (b_hat^2 + P))
      at ``n_gamma`` nodes equally spaced in asinh(gamma / ``gamma_scale``) on [0, ``gamma_max``]
      (evenly in log gamma above gamma_scale). Along gamma V and w are interpolated **linearly in
      x = asinh(gamma / gamma_scale)**, the nodes' own coordinate: V rises steeply and about linearly in
      gamma from gamma = 0, then about linearly in log gamma, and saturates at gamma ~ n, where no input
      pays any more (u = 0, V_n = n eta^2 + n (n + 1) / 2); linear interpolation in gamma itself
      converged slower (measured, docs/extensions.md). Beyond ``gamma_max`` (by default far above
      any horizon's saturation) the gamma_max table is used. gamma^2 = rho / (b_hat^2 + P) tends to
      rho / b^2 as b is learnt.
    * quadrature: ``n_quad``-point Gauss-Hermite rule (probabilists', weight exp(-xi^2/2)) for
      E over xi ~ N(0, 1).
    * input search at each point: ``n_v`` inputs v = v_c + H c, c equally spaced on [-1, 1], with
      v_c = -beta eta / (1 + beta^2 + kappa) the cautious input (kappa = rho / P) and half-width
      H = ``v_scale`` (1 + |eta| + sqrt(n)) / (1 + |beta|); then ``golden_iters`` golden-section
      steps on the bracket around the best coarse input. A minimiser on the edge of the coarse
      range is counted (:attr:`Solution.edge_hits`): it means H was too small there.
    """

    eta_max: float = 8.0
    n_eta: int = 41
    beta_max: float = 30.0
    n_beta: int = 31
    n_quad: int = 20
    n_v: int = 41
    v_scale: float = 2.0
    golden_iters: int = 30
    n_gamma: int = 40
    gamma_scale: float = 0.05
    gamma_max: float = 200.0

    def __post_init__(self) -> None:
        for name in ("eta_max", "beta_max", "v_scale", "gamma_scale", "gamma_max"):
            value = finite_number(getattr(self, name), f"grid.{name}")
            if value <= 0:
                raise ConfigError(f"grid.{name}", f"must be > 0, got {value}")
        for name, least in (("n_eta", 3), ("n_beta", 3), ("n_quad", 2), ("n_v", 5), ("golden_iters", 1),
                            ("n_gamma", 2)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
                raise ConfigError(f"grid.{name}", f"must be an integer >= {least}, got {value!r}")

    @property
    def eta_nodes(self) -> np.ndarray:
        """(n_eta,) the eta nodes on [0, eta_max]."""
        return np.linspace(0.0, self.eta_max, self.n_eta)

    @property
    def beta_nodes(self) -> np.ndarray:
        """(n_beta + 1,) the finite beta nodes (equally spaced in asinh beta) and infinity."""
        return np.append(np.sinh(np.linspace(0.0, math.asinh(self.beta_max), self.n_beta)), np.inf)

    @property
    def t_nodes(self) -> np.ndarray:
        """(n_beta + 1,) t = beta^2 / (1 + beta^2) at the beta nodes (the last is 1)."""
        b = self.beta_nodes[:-1]
        return np.append(b * b / (1.0 + b * b), 1.0)

    @property
    def gamma_nodes(self) -> np.ndarray:
        """(n_gamma,) the gamma nodes, equally spaced in asinh(gamma / gamma_scale) on [0, gamma_max]."""
        x = np.linspace(0.0, math.asinh(self.gamma_max / self.gamma_scale), self.n_gamma)
        return self.gamma_scale * np.sinh(x)

    def refined(self, factor: int = 2) -> "Grid":
        """The grid with about ``factor`` times as many state nodes on each axis (same bounds)."""
        return dataclasses.replace(self, n_eta=(self.n_eta - 1) * factor + 1, n_beta=(self.n_beta - 1) * factor + 1,
                                   n_gamma=(self.n_gamma - 1) * factor + 1)


#: the default grid of the loss with an input penalty (``solve(..., penalty=True)``): the default (eta, beta)
#: nodes and 40 gamma nodes, with 21 coarse inputs and 16 golden-section steps (each changes the optimal loss
#: without a penalty by < 2e-6 at T = 30, measured); its cost and refinement error are in docs/extensions.md.
PENALTY_GRID = Grid(n_v=21, golden_iters=16)


def transition(eta, beta, v, xi):
    """One step of the normalised hyperstate for input v and standardised innovation xi.

    Derivation (plant units first). The prediction of y(k) given y(k-1), b_hat, P and u is
    y + b_hat u with innovation eps = (b - b_hat) u + e, var(eps) = u^2 P + sigma^2. The Kalman gain
    is K = P u / (u^2 P + sigma^2), b_hat' = b_hat + K eps, P' = sigma^2 P / (u^2 P + sigma^2).
    With u = sigma v / sqrt(P): u^2 P + sigma^2 = sigma^2 (1 + v^2), so eps = sigma sqrt(1+v^2) xi,
    xi ~ N(0, 1), and

    * eta' = (y + b_hat u + eps) / sigma = eta + beta v + sqrt(1+v^2) xi;
    * P' = P / (1 + v^2);
    * K eps = sqrt(P) sigma v eps / (sigma^2 (1+v^2)) = sqrt(P) v xi / sqrt(1+v^2), hence
      beta' = b_hat' / sqrt(P') = (beta + v xi / sqrt(1+v^2)) sqrt(1+v^2) = beta sqrt(1+v^2) + v xi.

    Returns ``(eta', beta')`` (broadcast arrays).
    """
    s = np.sqrt(1.0 + v * v)  # sqrt of the predictive variance of eta', in sigma units
    return eta + beta * v + s * xi, beta * s + v * xi  # eta', beta'


def penalty_transition(beta, gamma, v, beta_next):
    """gamma' after input v, for gamma = sqrt(rho / (b_hat^2 + P)) (the input penalty's state).

    Derivation: b_hat'^2 + P' = P' (1 + beta'^2) and P' = P / (1 + v^2) (:func:`transition`), so
    rho / (b_hat'^2 + P') = rho (1 + v^2) / (P (1 + beta'^2)) and, with rho = gamma^2 P (1 + beta^2),
    gamma'^2 = gamma^2 (1 + beta^2) (1 + v^2) / (1 + beta'^2). It is random through beta' alone.
    """
    return gamma * np.sqrt((1.0 + beta * beta) * (1.0 + v * v) / (1.0 + beta_next * beta_next))


def kalman_step(y, b_hat, P, u, y_next, sigma):
    """The exact Kalman filter for b after observing y(k) = ``y_next`` (plant units).

    Returns ``(b_hat', P')``: eps = y_next - y - b_hat u, K = P u / (sigma^2 + u^2 P),
    b_hat' = b_hat + K eps, P' = sigma^2 P / (sigma^2 + u^2 P).
    """
    den = sigma * sigma + u * u * P
    eps = y_next - y - b_hat * u
    return b_hat + P * u / den * eps, sigma * sigma * P / den


def _cell(x, width, last):
    """The cell index min(floor(x / width), last) of x >= 0 (elementwise; compiled: scalar)."""
    return np.minimum((x / width).astype(np.intp), last)


def _cell_s(x, width, last):
    """Scalar form of :func:`_cell` (the compiled quadrature)."""
    i = int(x / width)
    return i if i < last else last


def _t_weight(beta_abs, t_nodes, d_asinh, n_beta):
    """``(j, r)``: the t-cell of |beta| and the weight of node j + 1 (linear in t = beta^2/(1+beta^2))."""
    j = _cell(np.arcsinh(beta_abs), d_asinh, n_beta - 1)
    t = 1.0 - 1.0 / (1.0 + beta_abs * beta_abs)  # 1 at beta = inf
    return j, clip((t - t_nodes[j]) / (t_nodes[j + 1] - t_nodes[j]), 0.0, 1.0)


def _eta_sq_weight(eta, d_eta, eta_sq, n_eta):
    """``(i, a)``: the eta-cell of |eta| and the weight of node i + 1, linear in eta^2 (a > 1 beyond eta_max)."""
    ea = np.abs(eta)
    i = _cell(ea, d_eta, n_eta - 2)
    return i, (ea * ea - eta_sq[i]) / (eta_sq[i + 1] - eta_sq[i])  # > 1 beyond eta_max: extrapolation in eta^2


def _bilinear(V, i, j, a, r):
    """V between rows i, i + 1 (weight a on i + 1) and columns j, j + 1 (weight r on j + 1)."""
    low = V[i, j] + a * (V[i + 1, j] - V[i, j])
    high = V[i, j + 1] + a * (V[i + 1, j + 1] - V[i, j + 1])
    return low + r * (high - low)


def value_lookup(V, eta, beta, d_eta, eta_sq, n_eta, d_asinh, t_nodes, n_beta):
    """V at (eta, beta) by the rules of :class:`Grid`: linear in eta^2 (extrapolated beyond eta_max), linear in t.

    Elementwise: arrays of states here, one state in the compiled quadrature (:func:`_expectation_loop`).
    """
    i, a = _eta_sq_weight(eta, d_eta, eta_sq, n_eta)
    j, r = _t_weight(np.abs(beta), t_nodes, d_asinh, n_beta)
    return _bilinear(V, i, j, a, r)


def _gamma_weight(gamma, gamma_scale, d_asinh_g, n_gamma):
    """``(k, c)``: the gamma-cell of gamma >= 0 and the weight of node k + 1, linear in x = asinh(gamma / gamma_scale)
    (c = 1 beyond gamma_max)."""
    x = np.arcsinh(gamma / gamma_scale) / d_asinh_g  # the nodes are at x = 0, 1, ..., n_gamma - 1
    k = _cell(x, 1.0, n_gamma - 2)
    return k, clip(x - k, 0.0, 1.0)


def penalty_value_lookup(V, eta, beta, gamma, d_eta, eta_sq, n_eta, d_asinh, t_nodes, n_beta, gamma_scale, d_asinh_g,
                         n_gamma):
    """V at (eta, beta, gamma): as :func:`value_lookup` on the two gamma tables around gamma, linear in asinh(gamma / c).

    ``V`` holds one (n_eta, n_beta + 1) table per gamma node, stacked along its rows (node k at rows
    k n_eta ..); the rules of :class:`Grid`.
    """
    i, a = _eta_sq_weight(eta, d_eta, eta_sq, n_eta)
    j, r = _t_weight(np.abs(beta), t_nodes, d_asinh, n_beta)
    k, c = _gamma_weight(gamma, gamma_scale, d_asinh_g, n_gamma)
    low = _bilinear(V, i + k * n_eta, j, a, r)
    return low + c * (_bilinear(V, i + (k + 1) * n_eta, j, a, r) - low)


def policy_lookup(W, eta, beta, d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta, row):
    """w at (eta, beta): linear in eta (extrapolated beyond eta_max), linear in t, odd in eta and in beta.

    ``row`` (k n_eta) selects gamma node k's table of a stacked W (:func:`penalty_value_lookup`); 0 without.
    """
    ea = np.abs(eta)
    i = _cell(ea, d_eta, n_eta - 2)
    a = (ea - eta_nodes[i]) / d_eta
    j, r = _t_weight(np.abs(beta), t_nodes, d_asinh, n_beta)
    sign = where(eta < 0, -1.0, 1.0) * where(beta < 0, -1.0, 1.0)
    return sign * _bilinear(W, i + row, j, a, r)


def policy_w(W, eta, beta, gamma, d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta, gamma_scale, d_asinh_g,
             n_gamma):
    """w at (eta, beta[, gamma]) by the rules of :class:`Grid` (elementwise; compiled: one state).

    ``n_gamma = 0``: one (eta, beta) table (``gamma`` unused); else the two gamma tables around
    gamma of a stacked W (:func:`penalty_value_lookup`), interpolated linearly in asinh(gamma / c).
    """
    if n_gamma == 0:
        return policy_lookup(W, eta, beta, d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta, 0)
    k, c = _gamma_weight(np.abs(gamma), gamma_scale, d_asinh_g, n_gamma)
    low = policy_lookup(W, eta, beta, d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta, k * n_eta)
    return low + c * (policy_lookup(W, eta, beta, d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta,
                                    (k + 1) * n_eta) - low)


def policy_u(W, y, b_hat, P, sigma, rho, d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta, gamma_scale,
             d_asinh_g, n_gamma):
    """The optimal input u* in plant units at hyperstate (y, b_hat, P), from one stage's policy table W.

    u = sigma w(eta, beta, gamma) / sqrt(b_hat^2 + P) with eta = y / sigma, beta = b_hat / sqrt(P)
    (+-inf at P = 0: b known) and gamma = sqrt(rho / (b_hat^2 + P)) (the input penalty rho u(k-1)^2;
    0 when rho = 0). Elementwise: :meth:`Solution.u_at` on arrays, the compiled loop for one run.
    Call it with numpy's divide warnings off (P = 0 divides by zero on purpose).
    """
    bb = b_hat * b_hat + P
    beta = where(P > 0, b_hat / np.sqrt(P), np.copysign(np.inf, b_hat))
    gamma = np.sqrt(rho / bb) if rho != 0.0 else 0.0 * bb
    w = policy_w(W, y / sigma, beta, gamma, d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta, gamma_scale,
                 d_asinh_g, n_gamma)
    return sigma * w / np.sqrt(bb)


def optimal_dual_law(W, y_prev, y_star, b_hat, P_ls, sigma, rho, d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta,
                     gamma_scale, d_asinh_g, n_gamma):
    """The step of ``optimal-dual``: the Bellman-optimal input of the integrator with unknown gain.

    ``W``: the policy table of the stage with T - k + 1 steps to go; y* constant, so the problem is
    that of y - y* with y* = 0; P = sigma^2 P_ls is the Kalman P of b (least squares with
    P(0) = P_b(0) / sigma^2, a1 known: :func:`kalman_estimator`). Returns ``(u, beta)``: u(k-1) of
    :func:`policy_u` and beta = b_hat / sqrt(P), the law's information state. Elementwise: the
    controller's arrays of runs, the compiled loop's one run. Call it with numpy's divide
    warnings off (P = 0 is b known).
    """
    P = sigma * sigma * P_ls  # the Kalman P of b: least squares P times sigma^2
    u = policy_u(W, y_prev - y_star, b_hat, P, sigma, rho, d_eta, eta_nodes, n_eta, d_asinh, t_nodes, n_beta,
                 gamma_scale, d_asinh_g, n_gamma)
    return u, b_hat / np.sqrt(P)


#: the elementwise definitions the closed-loop engines share (compiled for one run by dualopt.compiled)
ELEMENTWISE = ("optimal_dual_law", "policy_u", "policy_w", "policy_lookup", "_t_weight", "_gamma_weight", "_bilinear")
#: their scalar helpers (``_cell`` casts an array in numpy; one number compiled)
SCALAR_EXTRA = {"_cell": _cell_s}


def _expectation_loop(V, eta, beta, gamma, v, xi, wq, d_eta, eta_sq, n_eta, d_asinh, t_nodes, n_beta, gamma_scale,
                      d_asinh_g, n_gamma, out):
    """out[p] = sum_q wq[q] V(eta'_pq, beta'_pq[, gamma'_pq]) for flat arrays of states and inputs (numba source).

    ``n_gamma = 0``: no input penalty, one (eta, beta) table (``gamma`` unused).
    """
    for p in range(eta.shape[0]):
        acc = 0.0
        for q in range(xi.shape[0]):
            eta_n, beta_n = transition(eta[p], beta[p], v[p], xi[q])
            if n_gamma == 0:
                acc += wq[q] * value_lookup(V, eta_n, beta_n, d_eta, eta_sq, n_eta, d_asinh, t_nodes, n_beta)
            else:
                gamma_n = penalty_transition(beta[p], gamma[p], v[p], beta_n)
                acc += wq[q] * penalty_value_lookup(V, eta_n, beta_n, gamma_n, d_eta, eta_sq, n_eta, d_asinh,
                                                    t_nodes, n_beta, gamma_scale, d_asinh_g, n_gamma)
        out[p] = acc


_COMPILED: dict = {}
#: the compiled expectation is split over threads only when each gets at least this many states
_MIN_STATES_PER_THREAD = 2048
_POOLS: dict = {}


def _pool(n: int):
    """A thread pool of n workers, started once per process."""
    if n not in _POOLS:
        from concurrent.futures import ThreadPoolExecutor

        _POOLS[n] = ThreadPoolExecutor(n, thread_name_prefix="dualopt-optimal")
    return _POOLS[n]


def _compiled_loop():
    """The numba form of :func:`_expectation_loop` (None without numba); built once per process."""
    if "loop" not in _COMPILED:
        from dualopt import compiled

        loop = None
        if compiled.available():
            import numba

            from dualopt.elementwise import compile_scalar

            jit = numba.njit(cache=False, error_model="numpy", nogil=True)
            funcs = {"transition": transition, "value_lookup": value_lookup, "_t_weight": _t_weight,
                     "_eta_sq_weight": _eta_sq_weight, "_bilinear": _bilinear,
                     "_gamma_weight": _gamma_weight, "penalty_transition": penalty_transition,
                     "penalty_value_lookup": penalty_value_lookup,
                     "_expectation_loop": _expectation_loop}
            inline = numba.njit(cache=False, error_model="numpy", nogil=True, inline="always")
            loop = compile_scalar(funcs, jit, extra=SCALAR_EXTRA, jit_inline=inline,
                                  inline=tuple(k for k in funcs if k != "_expectation_loop") + ("_cell",))
            loop = loop["_expectation_loop"]
        _COMPILED["loop"] = loop
    return _COMPILED["loop"]


class _Table:
    """The (eta, t[, s]) grid of :class:`Grid` as lookup parameters, and E over xi of a tabulated V.

    ``penalty``: the tables carry the gamma axis (one (n_eta, n_beta + 1) table per gamma node,
    stacked); without it there is one table and ``gamma`` is ignored.
    """

    def __init__(self, grid: Grid, engine: str = "auto", penalty: bool = False, threads: int | None = None):
        self.grid = grid
        self.d_eta = grid.eta_max / (grid.n_eta - 1)
        self.eta = grid.eta_nodes
        self.eta_sq = self.eta ** 2
        self.d_asinh = math.asinh(grid.beta_max) / (grid.n_beta - 1)
        self.t = grid.t_nodes
        self.n_gamma = grid.n_gamma if penalty else 0  # 0: no gamma axis
        self.gamma_scale = grid.gamma_scale
        self.d_asinh_g = math.asinh(grid.gamma_max / grid.gamma_scale) / (grid.n_gamma - 1)
        if engine not in ("auto", "numpy", "compiled"):
            raise ConfigError("engine", f"unknown engine {engine!r}; known: auto, numpy, compiled")
        self.loop = None if engine == "numpy" else _compiled_loop()
        if engine == "compiled" and self.loop is None:
            raise ConfigError("engine", "'compiled' needs numba (pip install 'dualopt[fast]')")
        from dualopt.compiled import default_threads

        self.threads = default_threads() if threads is None else count(threads, "threads")

    def value(self, V, eta, beta, gamma=None):
        if self.n_gamma == 0:
            return value_lookup(V, eta, beta, self.d_eta, self.eta_sq, self.grid.n_eta, self.d_asinh, self.t,
                                self.grid.n_beta)
        return penalty_value_lookup(V, eta, beta, gamma, self.d_eta, self.eta_sq, self.grid.n_eta, self.d_asinh,
                                    self.t, self.grid.n_beta, self.gamma_scale, self.d_asinh_g, self.n_gamma)

    @property
    def policy_params(self) -> tuple:
        """The grid arguments of :func:`policy_w` / :func:`policy_u` after the table, in their order."""
        return (self.d_eta, self.eta, self.grid.n_eta, self.d_asinh, self.t, self.grid.n_beta, self.gamma_scale,
                self.d_asinh_g, self.n_gamma)

    def policy(self, W, eta, beta, gamma=None):
        return policy_w(W, eta, beta, gamma, *self.policy_params)

    def expectation(self, V, eta, beta, gamma, v, xi, wq):
        """E_xi V(eta', beta'[, gamma']) after input v at (eta, beta[, gamma]) (broadcast arrays), Gauss-Hermite."""
        if gamma is None:
            gamma = np.zeros(())
        loop = self.loop
        if loop is None:
            eta_n, beta_n = transition(eta[..., None], beta[..., None], v[..., None], xi)
            gamma_n = penalty_transition(beta[..., None], gamma[..., None], v[..., None], beta_n) if self.n_gamma else None
            return self.value(V, eta_n, beta_n, gamma_n) @ wq
        e, b, g, u = (np.ascontiguousarray(x, dtype=float).ravel() for x in np.broadcast_arrays(eta, beta, gamma, v))
        out = np.empty(e.size)
        V = np.ascontiguousarray(V)

        def run(lo: int, hi: int) -> None:
            loop(V, e[lo:hi], b[lo:hi], g[lo:hi], u[lo:hi], xi, wq, self.d_eta, self.eta_sq, self.grid.n_eta,
                 self.d_asinh, self.t, self.grid.n_beta, self.gamma_scale, self.d_asinh_g, self.n_gamma, out[lo:hi])

        # the states are independent: split them over threads (the loop releases the GIL), as the compiled engine
        n_threads = max(1, min(self.threads, e.size // _MIN_STATES_PER_THREAD))
        if n_threads == 1:
            run(0, e.size)
        else:
            edges = np.linspace(0, e.size, n_threads + 1).astype(int)
            list(_pool(n_threads).map(run, edges[:-1], edges[1:]))
        return out.reshape(np.broadcast(eta, beta, v).shape)


def _quadrature(n_quad: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Hermite nodes and weights for E over N(0, 1) (weights sum to 1)."""
    xi, w = np.polynomial.hermite_e.hermegauss(n_quad)
    return xi, w / w.sum()


def _penalty_weight(beta, gamma):
    """kappa = rho / P = gamma^2 (1 + beta^2): the weight of v^2 in the stage cost (0 without a penalty)."""
    return 0.0 if gamma is None else gamma * gamma * (1.0 + beta * beta)


def _cost_to_go(eta, beta, gamma, v, V_prev, table: _Table, xi, wq):
    """Q(v) = (eta + beta v)^2 + 1 + v^2 + kappa v^2 + E V_prev(eta', beta'[, gamma']) (V_prev None: V_0 = 0).

    Broadcast arrays; ``gamma`` None: no input penalty. The stage cost in sigma^2 units is
    E[y(k)^2 + rho u(k-1)^2] / sigma^2 with rho u^2 / sigma^2 = (rho / P) v^2 = kappa v^2.
    """
    mean = eta + beta * v
    q = mean * mean + 1.0 + v * v  # E eta'^2 (the stage cost, sigma^2 units)
    if gamma is not None:
        q = q + _penalty_weight(beta, gamma) * v * v  # rho u(k-1)^2 / sigma^2
    if V_prev is None:
        return q
    return q + table.expectation(V_prev, eta, beta, gamma, v, xi, wq)  # Gauss-Hermite E over xi


def _cautious_input(eta, beta, gamma):
    """The one-step minimiser of the stage cost: the cautious law (5.3) with the input penalty, normalised.

    In normalised units b ~ N(beta, 1) and the noise variance is 1, so the cautious cost is the
    generated :func:`dualopt._generated.closed_forms.cautious_quadratic` at (b1, free_err, P_bb) =
    (beta, eta, 1) (y* = 0, no further parameters); the penalty adds kappa v^2 to its q2.
    """
    from dualopt._generated.closed_forms import cautious_quadratic

    q2, q1, _ = cautious_quadratic(beta, eta, 1.0, 0.0, 0.0)  # (5.3)
    return -q1 / (2.0 * (q2 + _penalty_weight(beta, gamma)))


def _minimise(eta, beta, gamma, n: int, V_prev, table: _Table, xi, wq):
    """The minimising v at each (eta, beta[, gamma]) (1-D arrays) with n steps to go; returns ``(v, Q, edge)``.

    Coarse search on the input grid of :class:`Grid`, then golden section on the bracket of
    the best coarse input; ``edge`` flags points whose coarse minimiser was an end of the range.
    """
    g = table.grid
    v_c = _cautious_input(eta, beta, gamma)
    half = g.v_scale * (1.0 + np.abs(eta) + math.sqrt(n)) / (1.0 + np.abs(beta))
    c = np.linspace(-1.0, 1.0, g.n_v)
    cand = v_c[:, None] + half[:, None] * c  # (P, n_v)
    gc = None if gamma is None else gamma[:, None]
    Q = _cost_to_go(eta[:, None], beta[:, None], gc, cand, V_prev, table, xi, wq)
    best = np.argmin(Q, axis=1)
    edge = (best == 0) | (best == g.n_v - 1)
    rows = np.arange(eta.size)
    lo = cand[rows, np.maximum(best - 1, 0)]
    hi = cand[rows, np.minimum(best + 1, g.n_v - 1)]
    x1 = hi - _GOLD * (hi - lo)
    x2 = lo + _GOLD * (hi - lo)
    f1 = _cost_to_go(eta, beta, gamma, x1, V_prev, table, xi, wq)
    f2 = _cost_to_go(eta, beta, gamma, x2, V_prev, table, xi, wq)
    for _ in range(g.golden_iters):
        left = f1 < f2  # the minimum lies in [lo, x2]: drop (x2, hi]; else drop [lo, x1)
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x1_new = np.where(left, hi - _GOLD * (hi - lo), x2)
        x2_new = np.where(left, x1, lo + _GOLD * (hi - lo))
        f_new = _cost_to_go(eta, beta, gamma, np.where(left, x1_new, x2_new), V_prev, table, xi, wq)
        f1, f2 = np.where(left, f_new, f2), np.where(left, f1, f_new)
        x1, x2 = x1_new, x2_new
    v = 0.5 * (lo + hi)
    q = _cost_to_go(eta, beta, gamma, v, V_prev, table, xi, wq)
    q_best = Q[rows, best]
    better = q_best < q  # never return worse than the best coarse input
    v = np.where(better, cand[rows, best], v)
    # On eta = 0 or beta = 0, Q is even in v (xi -> -xi), so +v and -v are both minimisers: take v <= 0,
    # the limit from eta, beta > 0, so that the policy is continuous into the quadrant (odd outside it).
    v = np.where((eta == 0) | (beta == 0), -np.abs(v), v)
    return v, np.where(better, q_best, q), edge


def _known_gain_step(s_prev, mu, eta):
    """One Bellman step of the problem with b known (P = 0, beta = infinity): ``(s_n, w)``.

    With b known, y(k) = y(k-1) + b u + e and z = b u / sigma the loss in sigma^2 units is
    sum (eta + z + xi)^2 + mu z^2 with mu = rho / b^2 = gamma^2, and V_n = s_n eta^2 + c_n. One step:
    E V_{n-1}(eta + z + xi) = s_{n-1} ((eta + z)^2 + 1) + c_{n-1}, so z minimises
    (1 + s_{n-1}) [(eta + z)^2 + mu z^2 / (1 + s_{n-1})]: the weighted one-step-ahead law (3.7) with
    b1 = 1, free_err = eta, alpha = mu / (1 + s_{n-1}) (generated
    :func:`dualopt._generated.closed_forms.weighted_one_step`); s_n is that cost at its minimiser for
    eta = 1, and c_n = c_{n-1} + 1 + s_{n-1}. At b known, w = v sqrt(1 + beta^2) = sqrt(b^2 + P) u / sigma = z.
    """
    from dualopt._generated.closed_forms import weighted_one_step

    z1 = weighted_one_step(1.0, 1.0, mu / (1.0 + s_prev))  # (3.7): the minimiser at eta = 1
    s_n = (1.0 + s_prev) * (1.0 + z1) ** 2 + mu * z1 * z1  # the cost there
    return s_n, z1 * eta  # z is linear in eta


@dataclass
class Solution:
    """The tabulated optimal dual control of :func:`solve`.

    Attributes
    ----------
    grid : Grid
    horizon : int
        T, the number of outputs y(1)..y(T) in the loss.
    value : ndarray (T + 1, G n_eta, n_beta + 1)
        V_n at the grid nodes (sigma^2 units), n = 0..T steps to go; the last column is beta = infinity
        (b known). Without an input penalty G = 1; with it, G = n_gamma tables, one per gamma node,
        stacked along the rows.
    policy : ndarray, the shape of ``value``
        w_n = v sqrt(1 + beta^2) at the nodes (``policy[0]`` unused, zero).
    edge_hits : ndarray (T + 1,)
        Grid points per stage whose coarse input minimiser lay on the edge of the input range.
    penalty : bool
        Whether the loss has an input penalty rho u(k-1)^2 (the tables then carry the gamma axis).
    """

    grid: Grid
    horizon: int
    value: np.ndarray
    policy: np.ndarray
    edge_hits: np.ndarray
    #: "auto", "numpy" or "compiled": how the Bellman steps of :meth:`bellman` take the expectation
    engine: str = "auto"
    penalty: bool = False

    def __post_init__(self) -> None:
        self._table = _Table(self.grid, self.engine, self.penalty)
        self._xi, self._wq = _quadrature(self.grid.n_quad)

    def _stage(self, steps_to_go: int) -> int:
        n = int(steps_to_go)
        if not 1 <= n <= self.horizon:
            raise ConfigError("steps_to_go", f"must be in 1..{self.horizon} (the solved horizon), got {steps_to_go}")
        return n

    def _gamma(self, gamma, like) -> np.ndarray | None:
        if not self.penalty:
            if gamma is not None and np.any(np.asarray(gamma) != 0):
                raise ConfigError("rho", "these tables were solved without an input penalty (solve(..., penalty=True))")
            return None
        return np.broadcast_to(np.asarray(0.0 if gamma is None else gamma, float), np.shape(like))

    def value_at(self, steps_to_go: int, eta, beta, gamma=None) -> np.ndarray:
        """V_n(eta, beta[, gamma]) interpolated on the grid (sigma^2 units); n = 0 gives 0."""
        if steps_to_go == 0:
            return np.zeros(np.broadcast(np.asarray(eta), np.asarray(beta)).shape)
        n = self._stage(steps_to_go)
        eta, beta = np.broadcast_arrays(np.asarray(eta, float), np.asarray(beta, float))
        return self._table.value(self.value[n], eta, beta, self._gamma(gamma, eta))

    def v_at(self, steps_to_go: int, eta, beta, gamma=None) -> np.ndarray:
        """The tabulated optimal normalised input v*(n, eta, beta[, gamma]) (interpolated)."""
        n = self._stage(steps_to_go)
        eta, beta = np.broadcast_arrays(np.asarray(eta, float), np.asarray(beta, float))
        w = self._table.policy(self.policy[n], eta, beta, self._gamma(gamma, eta))
        return w / np.sqrt(1.0 + beta * beta)

    def u_at(self, steps_to_go: int, y, b_hat, P, sigma: float, rho: float = 0.0) -> np.ndarray:
        """The optimal input u* in plant units at hyperstate (y, b_hat, P), n steps to go (tabulated policy).

        u = sigma w(eta, beta, gamma) / sqrt(b_hat^2 + P) with eta = y / sigma, beta = b_hat / sqrt(P)
        and gamma = sqrt(rho / (b_hat^2 + P)) (the loss's input penalty rho u(k-1)^2).
        """
        n = self._stage(steps_to_go)
        self.check_penalty(rho)
        y, b_hat, P = np.broadcast_arrays(*(np.asarray(x, float) for x in (y, b_hat, P)))
        with np.errstate(divide="ignore"):
            return policy_u(self.policy[n], y, b_hat, P, float(sigma), float(rho), *self._table.policy_params)

    @property
    def policy_params(self) -> tuple:
        """The grid arguments of :func:`policy_u` after the table (:meth:`_Table.policy_params`)."""
        return self._table.policy_params

    def check_penalty(self, rho: float) -> None:
        """Refuse an input penalty rho != 0 on tables solved without it (ConfigError naming ``rho``)."""
        self._gamma(rho, 0.0)

    def bellman(self, steps_to_go: int, eta, beta, gamma=None) -> tuple[np.ndarray, np.ndarray]:
        """The Bellman step at exact states: ``(v*, V_n)`` minimised with the tabulated V_{n-1}.

        More accurate than interpolating the tables at a state off the grid (used for the optimal
        loss from a prior, and to check the tables).
        """
        n = self._stage(steps_to_go)
        eta, beta = np.broadcast_arrays(np.atleast_1d(np.asarray(eta, float)),
                                        np.atleast_1d(np.asarray(beta, float)))
        shape = eta.shape
        e, b = eta.ravel(), beta.ravel()
        g = self._gamma(gamma, eta)
        g = None if g is None else np.abs(g).ravel()
        sign = np.where(e < 0, -1.0, 1.0) * np.where(b < 0, -1.0, 1.0)
        v, q, _ = _minimise(np.abs(e), np.abs(b), g, n, None if n == 1 else self.value[n - 1], self._table,
                            self._xi, self._wq)
        return (sign * v).reshape(shape), q.reshape(shape)

    def optimal_loss(self, beta0: float, eta0: float = 0.0, gamma0: float = 0.0) -> float:
        """The optimal expected loss E sum_{k=1}^T [y(k)^2 + rho u(k-1)^2] / sigma^2 from the prior.

        beta0 = b_hat(0) / sqrt(P(0)), eta0 = y(0) / sigma, gamma0 = sqrt(rho / (b_hat(0)^2 + P(0)))
        (:func:`gamma_of`; 0 without an input penalty).
        """
        return float(self.bellman(self.horizon, eta0, beta0, gamma0 if self.penalty else None)[1][0])


def gamma_of(rho: float, b_hat: float, P: float):
    """gamma = sqrt(rho / (b_hat^2 + P)), the normalised input penalty of :func:`solve` (``penalty=True``)."""
    return np.sqrt(rho / (np.asarray(b_hat, float) ** 2 + P))


def solve(horizon: int, grid: Grid | None = None, engine: str = "auto", penalty: bool = False) -> Solution:
    """Solve Bellman's recursion for the integrator with unknown gain over ``horizon`` steps.

    Parameters
    ----------
    horizon : int
        T >= 1: the loss is E sum_{k=1}^{T} y(k)^2 (plus rho u(k-1)^2 with ``penalty``).
    grid : Grid, optional
        Grid, quadrature and input search (default ``Grid()``).
    engine : {"auto", "numpy", "compiled"}
        How the expectation over xi is taken: numpy arrays over the whole grid, or a numba loop
        compiled from the same elementwise lookup (:func:`value_lookup`); "auto" uses numba when
        it is importable. Both give the same tables to round-off.
    penalty : bool
        Solve the loss with an input penalty, E sum [y(k)^2 + rho u(k-1)^2], for every rho at once:
        the state gains gamma = sqrt(rho / (b_hat^2 + P)) (:class:`Grid`'s gamma axis), which makes
        the grid three-dimensional and the solve about 2 n_gamma times as costly. Its gamma = 0
        table is the solution without the penalty.

    Returns
    -------
    Solution
        V_n and the policy w_n at the grid nodes for n = 1..T steps to go.
    """
    T = count(horizon, "horizon")
    grid = Grid() if grid is None else grid
    if not isinstance(grid, Grid):
        raise ConfigError("grid", f"must be a dualopt.optimal.Grid, got {type(grid).__name__}")
    table = _Table(grid, engine, bool(penalty))
    xi, wq = _quadrature(grid.n_quad)
    gammas = grid.gamma_nodes if penalty else np.zeros(1)
    G = gammas.size  # tables: one per gamma node; one without a penalty
    g_g, eta_g, beta_g = np.meshgrid(gammas, grid.eta_nodes, grid.beta_nodes[:-1], indexing="ij")
    e, b, g = eta_g.ravel(), beta_g.ravel(), (g_g.ravel() if penalty else None)
    shape = (G * grid.n_eta, grid.n_beta + 1)
    value = np.zeros((T + 1,) + shape)
    policy = np.zeros((T + 1,) + shape)
    edges = np.zeros(T + 1, dtype=np.int64)
    s_known = np.zeros(G)  # V_n = s_n eta^2 + c_n with b known (beta = inf), per gamma node
    c_known = np.zeros(G)
    eta_sq = grid.eta_nodes ** 2
    for n in range(1, T + 1):
        v, q, edge = _minimise(e, b, g, n, None if n == 1 else value[n - 1], table, xi, wq)
        V = value[n].reshape(G, grid.n_eta, grid.n_beta + 1)
        W = policy[n].reshape(G, grid.n_eta, grid.n_beta + 1)
        V[:, :, :-1] = q.reshape(G, grid.n_eta, grid.n_beta)
        W[:, :, :-1] = (v * np.sqrt(1.0 + b * b)).reshape(G, grid.n_eta, grid.n_beta)  # w = v sqrt(1+beta^2)
        s_prev = s_known
        s_known, w_known = _known_gain_step(s_prev[:, None], (gammas * gammas)[:, None], grid.eta_nodes)
        s_known = s_known[:, 0]
        c_known = c_known + 1.0 + s_prev
        V[:, :, -1] = s_known[:, None] * eta_sq + c_known[:, None]  # b known: the LQ regulator (mu = gamma^2)
        W[:, :, -1] = w_known  # b known: w = z = b u / sigma; without a penalty u = -y/b, w = -eta
        edges[n] = int(edge.sum())
    return Solution(grid=grid, horizon=T, value=value, policy=policy, edge_hits=edges, engine=engine,
                    penalty=bool(penalty))


def grid_config(grid: Grid) -> dict:
    """The grid's settings as a plain dict (for results' configs)."""
    return asdict(grid)


# --------------------------------------------------------------------------- Monte Carlo
#: the registered name of :class:`PriorGainIntegrator` (``plant = "integrator-prior-gain"``)
PLANT = "integrator-prior-gain"


@dataclass
class PriorGainIntegrator(DARMAPlant):
    """The integrator y(k) = y(k-1) + b_r u(k-1) + e(k), one true gain b_r per run drawn from the prior.

    The Bayesian loss of the DP averages over b ~ N(b_hat(0), P(0)), so a Monte Carlo needs one true
    gain per run. Run r draws its gain from **its own random stream**, once, at k = 1 and before its
    first noise value: b_r = b_hat(0) + sqrt(P(0)) z_r, z_r the stream's first standard normal. So the
    gain is part of the run's seeded randomness: a run with seed s (``dualopt simulate --seed s``, a
    sweep row with ``seed = s``, run r of a batch with per-run seeds) has the same gain and noise in
    any batch, every law sees the same gains and noise for the same seeds (common random numbers),
    and the sweep machinery (:mod:`dualopt.sweep`) needs nothing beyond a grid over ``seed``.

    Those of :class:`dualopt.plants.DARMAPlant`, with ``a = [1]`` and ``b = [b_hat(0)]``, and one more:

    Parameters
    ----------
    prior_var : float
        P(0) > 0, the prior variance of b (the prior mean is ``b[0]``).

    Notes
    -----
    ``theta_at`` (and so a result's ``theta_true`` and ``final_param_error``) reports the prior
    mean [1, b_hat(0)]; the gains drawn in the last simulation are in :attr:`gains` (on both
    engines: the compiled one takes the same draws, one true theta per run). The plant's
    defaults are the exact Kalman filter's settings:
    theta0 = [1, b_hat(0)], least-squares P0 = P(0) / sigma^2 (with ``known = ["a1"]``, see
    :func:`kalman_estimator`).
    """

    prior_var: float = 1.0
    #: (R,) the true gains of the last simulation (drawn at k = 1)
    gains: Any = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.n != 1 or self.m != 1 or float(self.a[0]) != 1.0:
            raise ConfigError("plant", "the prior-gain integrator has n = m = 1 and a1 = 1")
        self.prior_var = positive_number(self.prior_var, "plant_options.P0")  # P(0) of b
        if not self.noise_std > 0:
            raise ConfigError("noise_std", f"the prior-gain integrator needs sigma > 0, got {self.noise_std}")
        b0 = float(self.b[0])
        self.defaults = {**self.defaults, "theta0": [1.0, b0], "P0": self.prior_var / self.noise_std ** 2}

    def draw_gains(self, z: np.ndarray) -> np.ndarray:
        """The runs' gains b_r = b_hat(0) + sqrt(P(0)) z_r from their first standard normal draws z (both engines)."""
        return float(self.b[0]) + math.sqrt(float(self.prior_var)) * z

    def output(self, k: int, h: np.ndarray, rng=None) -> np.ndarray:
        """y(k) = y(k-1) + b_r u(k-1) + d(k) + e(k), run r with its own gain b_r (drawn at k = 1)."""
        if rng is None:
            raise ConfigError("seed", "the prior-gain integrator needs an rng or seed (it draws the gains)")
        R = h.shape[0]
        if k == 1:  # a new simulation: each run's gain is the first draw of its stream
            self.gains = self.draw_gains(rng.standard_normal(R))
        elif self.gains is None or self.gains.shape != (R,):
            raise ConfigError("runs", "the prior-gain integrator draws its gains at k = 1; start at k = 1")
        y = h[:, 0] + self.gains * h[:, 1] + self.disturbance_at(k)  # (3.2) with a1 = 1, per-run b
        return y + self.noise_std * rng.standard_normal(R)

    def config(self) -> dict:
        """The plant as plain data, with the prior of its gain."""
        cfg = super().config()
        cfg["prior"] = {"mean": float(self.b[0]), "var": float(self.prior_var)}
        return cfg


@register_plant(PLANT)
def prior_gain_integrator(b_hat0: float = 1.0, P0: float = 1.0, noise_std: float = 1.0,
                          disturbance: Any = 0.0) -> PriorGainIntegrator:
    """The integrator with unknown gain b ~ N(b_hat0, P0), one gain per run (:class:`PriorGainIntegrator`).

    Parameters
    ----------
    b_hat0 : float
        Prior mean of b (and theta_hat(0)'s b1).
    P0 : float
        Prior variance of b (> 0); the run's least-squares P(0) defaults to P0 / noise_std^2.
    noise_std : float
        sigma of e(k) (> 0). A RunConfig's ``noise_std`` replaces it when nonzero.
    disturbance : float or callable
        d(k), as for any plant.
    """
    return PriorGainIntegrator(a=[1.0], b=[float(finite_number(b_hat0, "plant_options.b_hat0"))],
                               noise_std=float(noise_std), disturbance=disturbance, prior_var=P0, name=PLANT)


def kalman_estimator(P0: float, sigma: float):
    """Least squares on theta = [a1, b1] with a1 known: the exact Kalman filter for b.

    RLS (2.6') with mu = 1 and P_rls(0) = P(0)/sigma^2 gives K = P h / (sigma^2 + h'P h) and
    P_rls(k) = P_Kalman(k)/sigma^2 (divide the Kalman update by sigma^2), with a1's row and
    column of P held at zero (:meth:`dualopt.estimators.Estimator.hold_known`).
    """
    from dualopt.estimators import RecursiveLeastSquares

    return RecursiveLeastSquares(P0=P0 / sigma ** 2).hold_known(np.array([True, False]))


def loop_config(beta0: float, steps: int, *, sigma: float = 1.0, P0: float = 1.0, eta0: float = 0.0) -> dict:
    """The RunConfig fields of one closed loop of the yardstick (everything but the controller and the seeds).

    The plant :data:`PLANT` with prior b ~ N(beta0 sqrt(P0), P0) and noise sigma, least squares
    with a1 = 1 known (its P0 and theta0 are the plant's defaults: the exact Kalman filter for b),
    y* = 0, y(0) = eta0 sigma. :func:`monte_carlo` and the sweeps of ``ext-optimal-integrator``
    both run this configuration, so a sweep row with seed s is run s of :func:`monte_carlo`.
    """
    return {"plant": PLANT, "plant_options": {"b_hat0": float(beta0) * math.sqrt(P0), "P0": float(P0)},
            "noise_std": float(sigma), "estimator": "rls", "known": ["a1"], "reference": "constant:0",
            "y_init": [float(eta0) * float(sigma)], "steps": int(steps)}


@dataclass
class MonteCarlo:
    """Per-run losses of one law from one prior (:func:`monte_carlo`)."""

    cumulative: np.ndarray  #: (R, N) sum_{j<=k} [y(j)^2 + rho u(j-1)^2] / sigma^2
    gains: np.ndarray  #: (R,) the true b of each run
    b_hat: np.ndarray  #: (R, N) the estimate of b after y(k)
    stopped: int  #: runs that stopped early (diverged or non-finite)
    result: Any = None

    def loss(self, horizon: int) -> tuple[float, float]:
        """Mean and standard error of sum_{k=1}^{T} [y(k)^2 + rho u(k-1)^2] / sigma^2 over the runs."""
        x = self.cumulative[:, horizon - 1]
        return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))


def monte_carlo(controller, beta0: float, steps: int, runs: int, seed: int, *, eta0: float = 0.0,
                sigma: float = 1.0, P0: float = 1.0, engine: str | None = None, rho: float = 0.0) -> MonteCarlo:
    """Simulate ``runs`` closed loops of ``controller`` from the prior b ~ N(beta0 sqrt(P0), P0).

    The loop of :func:`loop_config`; run r has its own stream ``default_rng(seed + r)``, which
    draws its gain and then its noise (:class:`PriorGainIntegrator`): common random numbers for
    every law with the same ``seed``, and run r is the sweep row with ``seed = seed + r``. The
    losses count rho u(k-1)^2 beside y(k)^2 (``rho``, the input penalty; 0 by default).
    """
    from dualopt.simulate import RunConfig, simulate

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError("seed", f"must be an integer >= 0, got {seed!r}")
    cfg = dict(loop_config(beta0, steps, sigma=sigma, P0=P0, eta0=eta0), controller="one-step-ahead", runs=runs,
               seed=list(range(int(seed), int(seed) + int(runs))), engine=engine)
    plant, est, _, kw = RunConfig.from_dict(cfg).build()
    res = simulate(plant, est, controller, **kw, record=("y", "u", "theta_hat"))
    y = res.series["y"] / sigma
    stage = y * y
    if rho:
        u = res.series["u"] / sigma  # u(k-1), the input that drives y(k)
        stage = stage + float(rho) * u * u
    stopped = int(np.sum(res.stop_index < steps))
    return MonteCarlo(np.cumsum(stage, axis=1), plant.gains, res.series["theta_hat"][:, :, 1], stopped, res)
