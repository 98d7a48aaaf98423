"""The space of a sweep: named distributions of the parameters, and the
samplers that draw parameter sets from it (a full factorial, seeded Latin
hypercube and scrambled Sobol from scipy.stats.qmc, plain random).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..core.blocks import is_number
from ..paper import K_S_RANGE, TABLE2

__all__ = ["SAMPLERS", "Uniform", "LogUniform", "Normal", "Choice", "Grid",
           "default_space", "parse_distribution", "samples"]


#: Samplers by name: a full factorial over Grid/Choice dimensions, seeded
#: Latin hypercube and scrambled Sobol (scipy.stats.qmc), plain random.
SAMPLERS = ("grid", "lhs", "sobol", "random")


#: The most runs a sweep draws or a grid spans: every parameter set is a
#: dict held in memory (and a row of the result), so beyond this a sweep
#: cannot be held (and would run for days).
MAX_RUNS = 10**7


def _finite(name, v):
    try:
        ok = is_number(v) and math.isfinite(v)
    except OverflowError:                  # an int beyond a float
        ok = False
    if not ok:
        raise ValueError(f"{name} = {v!r} must be a finite number")
    return float(v)


@dataclass(frozen=True)
class Uniform:
    """``low <= x < high``, uniform."""

    low: float
    high: float

    def __post_init__(self):
        lo, hi = _finite("low", self.low), _finite("high", self.high)
        if not lo < hi:
            raise ValueError(f"Uniform({lo:g}, {hi:g}): need low < high")
        if not math.isfinite(hi - lo):
            raise ValueError(f"Uniform({lo:g}, {hi:g}): high - low is "
                             "beyond the float range; narrow it")
        # floats, not the ints given (numpy makes an int beyond int64 an
        # object array)
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)

    def ppf(self, u):
        return self.low + (self.high - self.low) * np.asarray(u)

    def spec(self):
        return ["uniform", self.low, self.high]


@dataclass(frozen=True)
class LogUniform:
    """``log x`` uniform on ``[log low, log high)``, ``0 < low < high``."""

    low: float
    high: float

    def __post_init__(self):
        lo, hi = _finite("low", self.low), _finite("high", self.high)
        if not 0 < lo < hi:
            raise ValueError(f"LogUniform({lo:g}, {hi:g}): need 0 < low < "
                             "high")
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)

    def ppf(self, u):
        lo, hi = math.log(self.low), math.log(self.high)
        return np.exp(lo + (hi - lo) * np.asarray(u))

    def spec(self):
        return ["loguniform", self.low, self.high]


@dataclass(frozen=True)
class Normal:
    """Normal ``(mean, std)`` truncated to ``[low, high]``."""

    mean: float
    std: float
    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self):
        _finite("mean", self.mean)
        if _finite("std", self.std) <= 0:
            raise ValueError(f"Normal: std = {self.std:g} must be > 0")
        lo = self.low if self.low == -math.inf else _finite("low", self.low)
        hi = self.high if self.high == math.inf else _finite("high",
                                                              self.high)
        if not lo < hi:
            raise ValueError(f"Normal: bounds [{lo:g}, {hi:g}] are empty or "
                             "inverted")
        for key, v in (("mean", float(self.mean)), ("std", float(self.std)),
                       ("low", float(lo)), ("high", float(hi))):
            object.__setattr__(self, key, v)

    def ppf(self, u):
        from scipy.stats import truncnorm
        a = (self.low - self.mean) / self.std
        b = (self.high - self.mean) / self.std
        return truncnorm.ppf(np.asarray(u), a, b, loc=self.mean,
                             scale=self.std)

    def spec(self):
        return ["normal", self.mean, self.std, self.low, self.high]


@dataclass(frozen=True)
class Choice:
    """One of ``values``, equally likely (a discrete dimension)."""

    values: tuple

    def __post_init__(self):
        if isinstance(self.values, (str, bytes)) or not hasattr(
                self.values, "__iter__"):
            raise ValueError(f"Choice: values = {self.values!r} must be a "
                             "sequence of numbers")
        vals = tuple(self.values)
        if not vals:
            raise ValueError("Choice: give at least one value")
        object.__setattr__(self, "values", tuple(_finite("value", v)
                                                 for v in vals))

    def ppf(self, u):
        k = len(self.values)
        idx = np.minimum((np.asarray(u) * k).astype(int), k - 1)
        return np.asarray(self.values)[idx]

    def spec(self):
        return ["choice", *self.values]


@dataclass(frozen=True)
class Grid(Choice):
    """Fixed levels: every one of them under the ``'grid'`` sampler."""

    def spec(self):
        return ["grid", *self.values]


_KINDS = {"uniform": Uniform, "loguniform": LogUniform, "normal": Normal,
          "choice": Choice, "grid": Grid}


def default_space():
    """The robustness question of a drive engineer, as a space: K_s over
    the paper's range, J_l +-30 %, B_m and B_l x0.5 to x2 (log-uniform)
    and the load torque's amplitude 0 to 2 N m."""
    return {"K_s": Uniform(*K_S_RANGE),
            "J_l": Uniform(0.7 * TABLE2["J_l"], 1.3 * TABLE2["J_l"]),
            "B_m": LogUniform(0.5 * TABLE2["B_m"], 2 * TABLE2["B_m"]),
            "B_l": LogUniform(0.5 * TABLE2["B_l"], 2 * TABLE2["B_l"]),
            "T_L_amplitude": Uniform(0.0, 2.0)}


def parse_distribution(text: str):
    """A distribution from ``'uniform:21:39'``, ``'loguniform:1e-4:1e-2'``,
    ``'normal:mean:std[:low:high]'``, ``'choice:a:b:...'``,
    ``'grid:a:b:...'`` or a bare number (fixed)."""
    if not isinstance(text, str):
        if is_number(text):                   # a bare number: fixed
            return Grid((_finite("value", text),))
        raise ValueError(f"distribution {text!r}: give a text such as "
                         "'uniform:21:39' or a number")
    parts = text.split(":")
    kind = parts[0].strip().lower()
    try:
        nums = [float(p) for p in parts[1:]]
        if kind not in _KINDS:
            return Grid((float(text),))
    except ValueError:
        raise ValueError(f"distribution {text!r}: give kind:number:... with "
                         f"a kind from {', '.join(_KINDS)}") from None
    cls = _KINDS[kind]
    if cls in (Choice, Grid):
        return cls(tuple(nums))
    try:
        return cls(*nums)
    except TypeError:
        raise ValueError(f"distribution {text!r}: wrong number of values "
                         f"for {kind}") from None


def _check_space(space):
    if not isinstance(space, dict) or not space:
        raise ValueError("space must be a non-empty dict of parameter name "
                         "to distribution")
    out = {}
    for k, d in space.items():
        try:
            if isinstance(d, str):
                d = parse_distribution(d)
            elif isinstance(d, (int, float)) and not isinstance(d, bool):
                d = Grid((d,))
        except ValueError as err:
            raise ValueError(f"space[{k!r}]: {err}") from None
        if not isinstance(d, (Uniform, LogUniform, Normal, Choice)):
            raise ValueError(f"space[{k!r}] = {d!r} is not a distribution "
                             "(Uniform, LogUniform, Normal, Choice, Grid)")
        out[str(k)] = d
    return out


def samples(space, n=None, sampler="lhs", seed=0) -> list:
    """The parameter sets of a sweep, in run order.

    Parameters
    ----------
    space : dict
        Parameter name -> distribution (or its text form, see
        :func:`parse_distribution`).
    n : int
        Number of runs (``'grid'``: None, the grid's size).
    sampler : {'grid', 'lhs', 'sobol', 'random'}
        How the unit cube is filled; the same seed gives the same sets on
        any machine.
    seed : int
        Seed of the sampler.

    Returns
    -------
    list of dict
    """
    space = _check_space(space)
    if sampler not in SAMPLERS:
        raise ValueError(f"sampler = {sampler!r}; choose one of "
                         f"{', '.join(SAMPLERS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
            or seed < 0:
        # the grid draws nothing, but a bad seed is refused all the same
        raise ValueError(f"seed = {seed!r} must be an integer >= 0")
    keys = list(space)
    if sampler == "grid":
        bad = [k for k, d in space.items() if not isinstance(d, Choice)]
        if bad:
            raise ValueError(f"the grid sampler needs Grid or Choice levels; "
                             f"{', '.join(bad)} are continuous")
        import itertools
        size = math.prod(len(space[k].values) for k in keys)
        if size > MAX_RUNS:
            raise ValueError(f"the grid has {size:.3g} points, more than "
                             f"MAX_RUNS = {MAX_RUNS:.0e}; use fewer levels or "
                             "a sampler")
        if n is not None and (isinstance(n, bool) or n != size):
            raise ValueError(f"n = {n!r}: the grid has {size} points "
                             "(leave n out)")
        combos = itertools.product(*(space[k].values for k in keys))
        return [dict(zip(keys, map(float, c))) for c in combos]
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or \
            not 0 < n <= MAX_RUNS:
        raise ValueError(f"n = {n!r} must be an integer > 0 (at most "
                         f"MAX_RUNS = {MAX_RUNS:.0e})")
    d = len(keys)
    from scipy.stats import qmc
    if sampler == "lhs":
        u = qmc.LatinHypercube(d=d, seed=int(seed)).random(int(n))
    elif sampler == "sobol":
        with warnings.catch_warnings():
            # a Sobol sequence is balanced at powers of 2; other n are
            # allowed (a prefix of the sequence), as scipy says
            warnings.simplefilter("ignore", UserWarning)
            u = qmc.Sobol(d=d, scramble=True, seed=int(seed)).random(int(n))
    else:
        u = np.random.default_rng(int(seed)).random((int(n), d))
    cols = {k: space[k].ppf(u[:, j]) for j, k in enumerate(keys)}
    for k, col in cols.items():
        # a normal of huge mean or std overflows
        if not np.all(np.isfinite(col)):
            raise ValueError(f"space[{k!r}] = {space[k]!r} draws values "
                             "beyond the float range; narrow it")
    return [{k: float(cols[k][i]) for k in keys} for i in range(int(n))]
