"""Iso-levels by the TAGAS controller (paper sec. 2.3.1-2.3.2, eq. 24-33, Appendix 2).

The controller is pure logic: it asks a ``measure(tau) -> g_m`` callback (the pipeline extracts the
level's curves and returns the length-weighted mean gradient of eq. 28) and decides the next level.

The adaptive step is the dimensionally consistent ``h * g_m`` (eq. 25 applied locally; the printed
eq. 30, ``h / g_m``, is inverted; see METHOD_NOTES): ``h`` is the layer height in mesh units and
``g_m`` the field's gradient magnitude in 1/mesh units, so ``h * g_m`` is the field step that moves
the level by about ``h`` on the surface.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .config import LevelsConfig
from .tolerances import TOL


def face_gradient_norm(V: np.ndarray, F: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Per-face gradient magnitude of a piecewise-linear field (Appendix 2, eq. A4-A10).

    Parameters
    ----------
    V : (n, 3) float64
    F : (m, 3) int64
    f : (n,) float64

    Returns
    -------
    (m,) float64
        ``|grad f|`` on each face, in field units per mesh unit; NaN on zero-area faces and on
        faces narrower than ``TOL.sliver_width`` (doubled area over longest edge squared): the
        linear interpolant of a face with collinear corners has no gradient, and what the formula
        gives there (1e12 times the part's on one cap face) would make a level that crosses it
        take the largest step. :func:`effective_gradient` and
        :func:`igl_slicer.curves.length_weighted_gradient` leave those faces out.
    """
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e1, e2 = p1 - p0, p2 - p0
    len1 = np.linalg.norm(e1, axis=1)
    u = np.divide(e1, len1[:, None], out=np.zeros_like(e1), where=len1[:, None] > 0)  # eq. A5
    xk = np.einsum("ij,ij->i", e2, u)
    w = e2 - xk[:, None] * u  # eq. A6, unnormalised
    yk = np.linalg.norm(w, axis=1)  # eq. A7: (x_k, y_k)
    df1 = f[F[:, 1]] - f[F[:, 0]]
    df2 = f[F[:, 2]] - f[F[:, 0]]
    ok = (len1 > 0) & (yk > 0)
    a = np.divide(df1, len1, out=np.zeros_like(df1), where=ok)  # eq. A9
    b = np.divide(df2 - xk * a, yk, out=np.zeros_like(df2), where=ok)
    g = np.hypot(a, b)  # eq. A10
    longest = np.maximum(np.maximum(len1 * len1, np.einsum("ij,ij->i", e2, e2)), np.einsum("ij,ij->i", p2 - p1, p2 - p1))
    with np.errstate(divide="ignore", invalid="ignore"):
        sliver = ~ok | (len1 * yk < TOL.sliver_width * longest)
    g[sliver] = np.nan
    return g


#: relative slack in eq. 26's ``floor(1 / (h g_eff))``: a part whose height is a whole number of
#: layers keeps its count when g_eff moves by round-off or a local remesh (one face split at a
#: T-junction moved it by 3e-5 of itself); layers may come out up to 0.01 % thinner than asked
COUNT_SLACK = 1e-4


def effective_gradient(grad_norm: np.ndarray) -> float:
    """``g_eff``: the median face gradient magnitude (eq. 24), over the faces that have one (NaN: slivers)."""
    g = np.asarray(grad_norm, dtype=np.float64)
    return float(np.median(g) if not np.isnan(g).any() else np.nanmedian(g))


def initial_intervals(layer_height: float, g_eff: float) -> int:
    """``N = floor(1 / (h * g_eff))``, at least 1 (eq. 26). ``h`` in mesh units."""
    step = layer_height * g_eff
    if not np.isfinite(step) or step <= 0:
        return 1
    # floor of a value that is an integer up to round-off or a remesh (a part exactly 20 layers
    # tall) must not lose a layer: COUNT_SLACK absorbs the gradient's wobble
    return max(1, int(np.floor((1.0 / step) * (1.0 + COUNT_SLACK))))


@dataclass(frozen=True, eq=False)  # identity equality: the fields hold arrays
class LevelPlan:
    """The levels the controller chose and what it saw at each.

    ``tau[m]`` is level m, ``g[m]`` the gradient measured on it (eq. 28), ``step[m]`` the increment
    taken after it (0 for the last level), ``n_intervals`` the initial estimate N (eq. 26).
    """

    tau: np.ndarray
    g: np.ndarray
    step: np.ndarray
    n_intervals: int
    g_eff: float
    #: steps the controller raised to ``step_min`` (eq. 32): there the layers are thicker than asked
    clamped_steps: int = 0
    #: the controller stopped at ``max_levels`` before reaching tau = 1 (the top of the part is missing)
    truncated: bool = False

    def __repr__(self) -> str:
        flags = "".join((f", {self.clamped_steps} clamped steps" if self.clamped_steps else "",
                         ", truncated" if self.truncated else ""))
        return f"LevelPlan({self.tau.size} levels, N = {self.n_intervals}, g_eff {self.g_eff:.6g}{flags})"

    def to_dict(self) -> dict:
        return {
            "n_intervals": int(self.n_intervals),
            "g_eff": float(self.g_eff),
            "clamped_steps": int(self.clamped_steps),
            "truncated": bool(self.truncated),
            "tau": self.tau.tolist(),
            "g": self.g.tolist(),
            "step": self.step.tolist(),
        }


def level_cap(config: LevelsConfig = LevelsConfig(), max_levels: int = 100_000) -> int:
    """The most levels the controller can place: the minimum step ``step_min`` (eq. 32) allows
    ``floor(1 / step_min) + 1`` of them, and ``max_levels`` stops it outright."""
    return int(min(max_levels, np.floor(1.0 / config.step_min * (1.0 + TOL.floor_slack)) + 1))


def tagas_levels(
    measure: Callable[[float], float],
    layer_height: float,
    g_eff: float,
    config: LevelsConfig = LevelsConfig(),
    max_levels: int = 100_000,
    point_end: bool = False,
) -> LevelPlan:
    """Run the hybrid controller of eq. 29-33 from tau = 0 to the terminal level tau = 1.

    Parameters
    ----------
    measure : callable
        ``measure(tau) -> g_m``: extracts level ``tau`` and returns its length-weighted gradient
        (eq. 28, in 1/mesh units); it is called exactly once per level, in increasing order.
    layer_height : float
        Target layer height h in mesh units.
    g_eff : float
        Median face gradient (eq. 24).
    config : LevelsConfig
        ``alpha`` (0: uniform steps ``(1 - tau_m) / N_m``, 1: purely adaptive ``h * g_m``) and the
        clamps of eq. 32.
    point_end : bool
        The level tau = 1 is a point (a dome's apex), not an interface loop: no layer absorbs a
        remainder there, so only the paper's terminal rule ends the run.

    Returns
    -------
    LevelPlan
        ``tau[0] == 0`` and ``tau[-1] == 1`` exactly; the last step is at least half of the step
        rule's value (a remainder below half a step is merged into the last layer), unless
        ``point_end``.
    """
    N = initial_intervals(layer_height, g_eff)
    alpha, lo, hi = config.alpha, config.step_min, config.step_max
    taus, gs, steps = [], [], []
    tau, m, clamped, truncated = 0.0, 0, 0, False
    while True:
        g_m = float(measure(tau))
        taus.append(tau)
        gs.append(g_m)
        if tau >= 1.0 or len(taus) >= max_levels:
            truncated = tau < 1.0
            steps.append(0.0)
            break
        N_m = max(N - m, 1)
        uniform = (1.0 - tau) / N_m  # eq. 29
        adaptive = layer_height * g_m if np.isfinite(g_m) and g_m > 0 else uniform  # consistent eq. 30
        step = (1.0 - alpha) * uniform + alpha * adaptive  # eq. 31
        if step < lo and lo < 1.0 - tau:
            clamped += 1
        step = min(max(step, lo), min(hi, 1.0 - tau))  # eq. 32
        nxt = tau + step  # eq. 33
        # terminal condition (paper: tau >= 1 - delta_min). We also end when less than half a
        # step would remain: the paper's rule leaves a sliver layer there (see
        # benchmarks/results/measurements.md).
        # At a point end the last level is the apex, no layer: the remainder would be left unprinted
        if nxt >= 1.0 - lo or (not point_end and 1.0 - nxt < 0.5 * step):
            nxt = 1.0
        steps.append(nxt - tau)
        tau, m = nxt, m + 1
    return LevelPlan(np.array(taus), np.array(gs), np.array(steps), N, float(g_eff), clamped, truncated)
