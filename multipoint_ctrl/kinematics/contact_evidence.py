"""SearchEvidence: the localizer's fits pooled over consecutive full searches, while a contact stays unplaced.

One search judges a contact from one residual: where a point some centimetres away explains the
torques within the noise, the estimate is "ambiguous" and stays so until the force or the
configuration changes enough. A contact that does not move on its link leaves more to use: over
``n`` searches the point is the same and only the force changes, so the fit of all of them (one
point, a force per search) is the sum of each search's ``chi2`` for that point. A wrong point that
fits each search a little worse falls behind by ``n`` times that.

The searches' noise is not independent: the momentum observer's residual is the external torque
through a first-order low-pass of pole ``beta = 1 / (1 + T K_O)``, so searches ``lag`` ticks apart
share noise, with correlation ``rho = beta^lag`` (0.64 for 250 /s at 1 kHz, a search every other
tick). Two points' pooled difference then has mean ``n Delta`` and variance ``4 Delta V_n``,
``V_n = n + 2 sum_{k<n} (n - k) rho^k``, against ``Delta`` and ``4 Delta`` for one search: the sum
scaled by ``n / V_n`` counts ``n_eff = n^2 / V_n`` independent looks, and the one search's
ambiguity band keeps its meaning on it (the true point excluded with the same small probability,
whatever ``n``).

The sample grid's error is a bias, not noise: the true point lies up to half a spacing from a
sample, and that sample's fit is worse by up to ``g`` in each search. The localizer allows for it
in the pooled band at one search's worth (its ``_band``), not summed: the bound ``g`` is the worst
case (half a spacing along the worst direction at the largest weight), and summed it grows as fast
as two points' separation, so that pooling would never decide (measured: the Panda's slowest
contact of the scene then stayed "ambiguous"). What this costs, a wrong point placed where the
grid's error hid the true one, is what the contact scene's localization error measures.

The pool holds the last ``window`` searches; :meth:`SearchEvidence.reset` empties it (the sensor
does so once the contact is located, gone or inconsistent, and at an impact's force, where the
localizer's refinement decides alone).
"""

from __future__ import annotations

import numpy as np

from ..core import validate as V
from ..errors import InputError, ShapeError

__all__ = ["SearchEvidence", "pooled_scale", "evidence_for"]


def pooled_scale(n: int, rho: float) -> float:
    """``n / V_n``: the scale of a sum of ``n`` chi2 whose noise is AR(1)-correlated with ``rho`` (module docstring)."""
    k = np.arange(1, n)
    return float(n / (n + 2.0 * np.sum((n - k) * rho**k)))


class SearchEvidence:
    """The pooled chi2 of the last ``window`` full searches, per surface sample.

    Args:
        rho: the correlation of the residual's noise between two consecutive searches, in [0, 1).
        window: how many searches are pooled (at least 2).
    """

    def __init__(self, rho: float, window: int) -> None:
        rho = float(rho)
        if not 0.0 <= rho < 1.0:
            raise InputError(f"rho: expected a correlation in [0, 1), got {rho!r}")
        if isinstance(window, bool) or not isinstance(window, int | np.integer) or int(window) < 2:
            raise InputError(f"window: expected an integer of at least 2 [searches], got {window!r}")
        self.rho = rho
        self.window = int(window)
        self._scales = [0.0] + [pooled_scale(n, rho) for n in range(1, self.window + 1)]
        self._chi: np.ndarray | None = None  # (window, samples): the searches' chi2, a ring
        self._sum: np.ndarray | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the pooled searches."""
        self.count = 0  # searches pooled (at most window)
        self._next = 0  # the ring's slot for the next search
        self._added = 0  # searches added since the sum was last formed afresh

    def add(self, chi: np.ndarray) -> tuple[np.ndarray, int]:
        """Pool one search's ``chi2`` per sample.

        Returns:
            ``(pooled chi2 per sample, searches pooled)``, the sum scaled as the module docstring
            says; with one search, that search's own.

        Raises:
            ShapeError: ``chi`` of another length than the searches pooled so far.
        """
        chi = np.asarray(chi, dtype=float)
        if self._chi is None or self._chi.shape[1] != chi.size:
            if self._chi is not None and self.count:
                raise ShapeError("chi", f"({self._chi.shape[1]},)", chi.shape)
            self._chi = np.zeros((self.window, chi.size))
            self._sum = np.zeros(chi.size)
        assert self._sum is not None
        slot = self._next
        if self.count == 0:
            self._sum[:] = chi
            self._added = 0
        elif self.count == self.window:
            self._sum += chi - self._chi[slot]
        else:
            self._sum += chi
        self._chi[slot] = chi
        self._next = (slot + 1) % self.window
        self.count = min(self.count + 1, self.window)
        self._added += 1
        if self._added >= 4 * self.window:  # form the sum afresh now and then: no drift from the ring's updates
            rows = np.arange(self.count) if self.count < self.window else slice(None)
            self._sum[:] = self._chi[rows].sum(axis=0)
            self._added = 0
        return self._scales[self.count] * self._sum, self.count

    def __repr__(self) -> str:
        return f"SearchEvidence(rho={self.rho:.3g}, window={self.window}, pooled={self.count})"


def evidence_for(observer_gain: object, period: float, lag: int, window: int) -> SearchEvidence | None:
    """The pool of a sensor whose observer has ``observer_gain`` [1/s] at ``period`` [s], searching every ``lag`` ticks.

    None for ``window`` 1 (each search alone). The correlation is the most correlated joint's
    (the smallest gain): ``rho = (1 / (1 + T K_O))^lag``.
    """
    if window == 1:
        return None
    gain = float(np.min(V.as_float_array(observer_gain, "observer_gain")))
    beta = 1.0 / (1.0 + float(period) * gain)
    return SearchEvidence(beta ** int(lag), window)
