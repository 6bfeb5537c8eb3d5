"""Causal estimators: a filtered differentiator and its matched low-pass.

Contact detection (thresholds with hysteresis) is :func:`.kernels.contact_states`.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels


class _FirstOrder:
    """The state shared by the filters below: a time constant and the last samples.

    Args:
        cutoff: Cut-off frequency ``f_c`` of the low-pass [Hz].
    """

    def __init__(self, cutoff: float) -> None:
        if not cutoff > 0.0:
            raise ValueError(f'cutoff must be positive [Hz], got {cutoff}')
        self.tau = 1.0 / (2.0 * math.pi * cutoff)
        self._last: np.ndarray | None = None
        self._estimate: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the history (after a time jump)."""
        self._last = None
        self._estimate = None


class Differentiator(_FirstOrder):
    """Backward difference followed by a first-order low-pass, for irregular sampling.

    For a sample ``x_k`` at time ``t_k`` with ``dt = t_k - t_{k-1} > 0``:
    ``d_k = (x_k - x_{k-1}) / dt``, ``y_k = y_{k-1} + alpha (d_k - y_{k-1})``,
    ``alpha = dt / (tau + dt)``, ``tau = 1 / (2 pi f_c)`` (backward-Euler discretisation of
    ``tau y' + y = d``). The estimate lags the true derivative by ``tau + dt / 2``: ``tau``
    from the low-pass (exact for a ramp at any ``dt``) and half a step from the backward
    difference. At 1 kHz with ``f_c = 50 Hz`` that is 3.18 + 0.5 = 3.7 ms (measured in
    ``test_filters.py``).

    Args:
        cutoff: Cut-off frequency ``f_c`` of the low-pass [Hz].
    """

    def update(self, x: np.ndarray, dt: float) -> np.ndarray | None:
        """Add a sample and return the derivative estimate.

        Args:
            x: Sample, a vector.
            dt: Time since the previous sample [s]; ignored for the first one. A sample with
                ``dt <= 0`` (duplicate stamp) leaves the estimate unchanged.

        Returns:
            The derivative estimate [unit of x / s] (a new array, not the filter's
            state), or None until two samples were seen.
        """
        if self._last is None:
            self._last = np.array(x, dtype=float)
            return None
        if dt <= 0.0:
            return None if self._estimate is None else self._estimate.copy()
        if self._estimate is None:
            self._estimate = (x - self._last) / dt
            self._last[...] = x
        else:
            kernels.first_order_step(np.asarray(x, dtype=float), dt, self.tau, self._last,
                                     self._estimate, True)
        return self._estimate.copy()


class MatchedLowPass(_FirstOrder):
    """The :class:`Differentiator`'s delay for a signal that is not differentiated.

    ``y_k = y_{k-1} + alpha ((x_k + x_{k-1}) / 2 - y_{k-1})``, ``alpha = dt / (tau + dt)``:
    the mean of the last two samples is delayed by ``dt / 2`` like the backward
    difference, then the same low-pass adds ``tau``. A measured quantity compared with a
    differentiated one (a contact force against ``m a``) passes through this so that
    both lag alike; without it their difference shows the signal's rate times the lag.

    Args:
        cutoff: Cut-off frequency ``f_c`` of the low-pass [Hz], as the differentiator's.
    """

    def update(self, x: np.ndarray, dt: float) -> np.ndarray:
        """Add a vector ``x`` taken ``dt`` [s] after the previous one; the filtered value.

        The value is a new array, not the filter's state.
        """
        if self._last is None or self._estimate is None:
            self._last = np.array(x, dtype=float)
            self._estimate = self._last.copy()
            return self._estimate.copy()
        if dt > 0.0:
            kernels.first_order_step(np.asarray(x, dtype=float), dt, self.tau, self._last,
                                     self._estimate, False)
        return self._estimate.copy()
