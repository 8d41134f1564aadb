"""Field functions of soft objects (Min et al. 2000 §4.1; docs/DESIGN.md §3).

A field function C(s) maps a normalized distance s >= 0 to [0, 1] with C(0) = 1, C(s) = 0 for
s >= 1, decreasing on [0, 1]. All three functions here are C^1 on [0, inf) (their derivative is
0 at s = 0 and at s = 1), so the summed field of a muscle has a continuous gradient, which the
Newton projection of the skin relies on.

Every function is evaluated as G(u) = C(sqrt(u)) of the SQUARED normalized distance u = s^2, by
one compiled scalar core (``field_of_squared``) that serves both the array API here and the
summed-field kernels of primitives.py. Working in u avoids the square root in the hot loop and
makes the gradient exact everywhere, also at s = 0: for a primitive with nearest point p(x) and
support R,

    u = |x - p(x)|^2 / R^2,   grad_x C = G'(u) * 2 (x - p(x)) / R^2

(the squared distance to a convex set is C^1 with gradient 2 (x - p(x))).

Functions (tokens as authored on the muscle prims):

``"wyvill"`` (default)
    Wyvill, McPheeters & Wyvill 1986: C(s) = 1 - 4/9 s^6 + 17/9 s^4 - 22/9 s^2. C(0.5) = 0.5.
``"nishimura"``
    Nishimura et al. 1985 "metaball": C(s) = 1 - 3 s^2 for s <= 1/3, 3/2 (1 - s)^2 for
    1/3 <= s <= 1 (C^1 at 1/3, where both pieces are 2/3 with slope -2).
``"blinn"``
    A compactly supported variant of Blinn's 1982 Gaussian blob exp(-b s^2). The raw Gaussian
    never reaches 0, so its first-order Taylor expansion in u = s^2 at u = 1 is subtracted and the
    result rescaled to C(0) = 1:

        C(s) = (exp(-b s^2) - exp(-b) (1 + b (1 - s^2))) / (1 - exp(-b) (1 + b)),   s < 1

    so C(1) = 0 AND C'(1) = 0 (a plain shift-and-rescale would leave a kink at the support).
    C is strictly decreasing on [0, 1] because dG/du = b (exp(-b) - exp(-b u)) / norm < 0 for
    u < 1. The blobbiness b is ``BLINN_BLOBBINESS`` (= 4).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numba
import numpy as np

from .tolerances import LEVEL_XTOL

__all__ = [
    "BLINN_BLOBBINESS",
    "DEFAULT_FIELD_FUNCTION",
    "DEFAULT_THRESHOLD",
    "FIELD_FUNCTIONS",
    "FieldFunction",
    "field_function",
    "field_of_squared",
    "level_distance",
    "smooth_step",
]

#: Token of the default field function and the usual threshold T of the iso-surface f = T.
DEFAULT_FIELD_FUNCTION = "wyvill"
DEFAULT_THRESHOLD = 0.5

#: Blobbiness b of the compact Blinn-style function (larger b: sharper blob, closer to a cone).
BLINN_BLOBBINESS = 4.0


# Scalar cores, compiled once: the summed-field kernels (primitives.py) call them per pair and
# FieldFunction.of_squared maps them over arrays, so each function has one definition.
_WYVILL, _NISHIMURA, _BLINN = 0, 1, 2
_BLINN_EB = float(np.exp(-BLINN_BLOBBINESS))
_BLINN_NORM = 1.0 - _BLINN_EB * (1.0 + BLINN_BLOBBINESS)


@numba.njit(cache=True, nogil=True)
def field_of_squared(code: int, u: float) -> tuple[float, float]:
    """(G(u), dG/du) of field function ``code`` (FieldFunction.code) at one u = s^2 >= 0."""
    if u >= 1.0:
        return 0.0, 0.0
    if code == _WYVILL:
        g = 1.0 + u * (-22.0 / 9.0 + u * (17.0 / 9.0 - u * (4.0 / 9.0)))
        return g, -22.0 / 9.0 + u * (34.0 / 9.0 - u * (12.0 / 9.0))
    if code == _NISHIMURA:
        if u <= 1.0 / 9.0:
            return 1.0 - 3.0 * u, -3.0
        s = np.sqrt(u)
        return 1.5 * (1.0 - s) ** 2, -1.5 * (1.0 - s) / s
    # _BLINN
    e = np.exp(-BLINN_BLOBBINESS * u)
    g = (e - _BLINN_EB * (1.0 + BLINN_BLOBBINESS * (1.0 - u))) / _BLINN_NORM
    return g, BLINN_BLOBBINESS * (_BLINN_EB - e) / _BLINN_NORM


@numba.njit(cache=True, nogil=True)
def _map_of_squared(code, u, g, dg):
    for i in range(u.size):
        g[i], dg[i] = field_of_squared(code, u[i])


@dataclass(frozen=True)
class FieldFunction:
    """A field function C(s), stored as G(u) = C(sqrt(u)) of the squared normalized distance.

    Attributes
    ----------
    name : str
        Its token ("wyvill", "nishimura", "blinn").
    code : int
        Its number in the compiled kernels (field_of_squared).
    """

    name: str
    code: int

    def of_squared(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(G(u), dG/du) for squared normalized distances u (...,) >= 0; both 0 for u >= 1."""
        u = np.asarray(u, dtype=np.float64)
        flat = np.ascontiguousarray(u.reshape(-1))
        g = np.empty_like(flat)
        dg = np.empty_like(flat)
        _map_of_squared(self.code, flat, g, dg)
        return g.reshape(u.shape), dg.reshape(u.shape)

    def value(self, s: np.ndarray) -> np.ndarray:
        """C(s) for normalized distances s (...,) >= 0."""
        s = np.asarray(s, dtype=np.float64)
        return self.of_squared(s * s)[0]

    def derivative(self, s: np.ndarray) -> np.ndarray:
        """dC/ds (...,) = 2 s G'(s^2), analytic."""
        s = np.asarray(s, dtype=np.float64)
        return 2.0 * s * self.of_squared(s * s)[1]

    def value_and_derivative(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(C(s), dC/ds), both (...,)."""
        s = np.asarray(s, dtype=np.float64)
        g, dg = self.of_squared(s * s)
        return g, 2.0 * s * dg


#: Registry of field functions by token.
FIELD_FUNCTIONS: dict[str, FieldFunction] = {
    "wyvill": FieldFunction("wyvill", _WYVILL),
    "nishimura": FieldFunction("nishimura", _NISHIMURA),
    "blinn": FieldFunction("blinn", _BLINN),
}


def field_function(name: str) -> FieldFunction:
    """The registered field function of token ``name``; ValueError naming the choices if unknown."""
    try:
        return FIELD_FUNCTIONS[name]
    except KeyError:
        raise ValueError(
            f"unknown field function {name!r}; expected one of {sorted(FIELD_FUNCTIONS)}"
        ) from None


@functools.lru_cache(maxsize=None)
def level_distance(name: str, threshold: float) -> float:
    """s_T in (0, 1) with C(s_T) = T: the normalized distance of the iso-surface f = T.

    An isolated primitive of iso-surface radius r therefore has support R = r / s_T.
    Closed form for "nishimura"; bisection of [0, 1] otherwise (C is strictly decreasing
    there, C(0) = 1 > T > 0 = C(1)) until the bracket is ``LEVEL_XTOL`` wide or a midpoint is
    the root, which the first one is for Wyvill at T = 0.5 (exactly 0.5). No solver library:
    a bake's start-up does not import one for the ~50 halvings a threshold takes.

    Raises ValueError unless 0 < T < 1.
    """
    function = field_function(name)
    threshold = float(threshold)
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold must lie in (0, 1), got {threshold}")
    if name == "nishimura":
        if threshold >= 2.0 / 3.0:
            return float(np.sqrt((1.0 - threshold) / 3.0))
        return float(1.0 - np.sqrt(2.0 * threshold / 3.0))
    low, high = 0.0, 1.0
    while True:
        middle = 0.5 * (low + high)
        excess = float(function.value(middle)) - threshold
        if excess == 0.0 or high - low <= LEVEL_XTOL or middle in (low, high):
            return middle
        if excess > 0.0:
            low = middle
        else:
            high = middle


def smooth_step(x: np.ndarray) -> np.ndarray:
    """C1 ramp from 0 to 1 over x in [0, 1], clamped outside: 3x^2 - 2x^3 (every blend and fade
    of the binding, the fit, the upper arm's hold, FoldRelax and the chains' knots)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)
