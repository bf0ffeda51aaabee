"""A fitted parameter with its 95 % interval, or the reason the data cannot determine it.

:class:`Estimate` is what every fitted parameter of ``hexbug fit`` is (steps 1 and 2, see
:mod:`modelfit.fit.direct` and :mod:`modelfit.fit.indirect`): never NaN, but ``identifiable=False``
with an unbounded interval and the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Estimate", "Z95", "positive_estimate"]

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
#: A parameter whose relative standard error exceeds this is flagged as not identifiable.
_MAX_REL_SE = 0.5


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter: a value with its 95 % interval, or the reason it cannot be fitted.

    Falsy when the parameter is not identifiable (like scikit-image's ``FailedEstimation``).

    Attributes
    ----------
    value : float or None
        Point estimate; ``None`` when not identifiable.
    interval : (float, float)
        95 % interval; ``inf`` as upper bound when unbounded.
    se : float
        Standard error (``inf`` when unknown).
    identifiable : bool
    reason : str
        Why it is not identifiable (empty otherwise).
    unit : str

    Examples
    --------
    >>> est = Estimate(0.05, (0.045, 0.055), 0.0025, unit="")
    >>> bool(est), str(est)
    (True, '0.05 [0.045, 0.055]')
    >>> unknown = Estimate(None, (0.0, float("inf")), identifiable=False, reason="frozen state")
    >>> bool(unknown), unknown.to_dict()["interval"]
    (False, [0.0, None])
    """

    value: float | None
    interval: tuple[float, float]
    se: float = math.inf
    identifiable: bool = True
    reason: str = ""
    unit: str = ""

    def __bool__(self) -> bool:
        return self.identifiable

    def to_dict(self) -> dict:
        hi = self.interval[1]
        return {"value": self.value, "interval": [self.interval[0], None if not math.isfinite(hi) else hi],
                "se": None if not math.isfinite(self.se) else self.se, "identifiable": self.identifiable,
                "reason": self.reason, "unit": self.unit}

    def __str__(self) -> str:
        hi = self.interval[1]
        his = "inf" if not math.isfinite(hi) else f"{hi:.4g}"
        if not self.identifiable:
            return f"not identifiable ({self.reason}); 95% interval [{self.interval[0]:.4g}, {his}]"
        text = f"{self.value:.4g} [{self.interval[0]:.4g}, {his}] {self.unit}".rstrip()
        return f"{text} ({self.reason})" if self.reason else text


def positive_estimate(value, se, *, unit="", name="", lower_floor=0.0, reason_if_bad=None):
    """An Estimate for a positive quantity from a value and a standard error."""
    if reason_if_bad:
        return Estimate(None, (lower_floor, math.inf), math.inf, False, reason_if_bad, unit)
    if not (np.isfinite(value) and np.isfinite(se)):
        return Estimate(None, (lower_floor, math.inf), math.inf, False, f"{name} could not be computed", unit)
    value = float(value)
    se = float(se)
    if value <= 0 or se > _MAX_REL_SE * value:
        lo = max(lower_floor, value - Z95 * se) if np.isfinite(se) else lower_floor
        return Estimate(None, (float(lo), math.inf), se, False,
                        f"{name} is not resolved by the data (estimate {value:.3g} +- {se:.2g})", unit)
    return Estimate(value, (max(lower_floor, value - Z95 * se), value + Z95 * se), se, True, "", unit)
