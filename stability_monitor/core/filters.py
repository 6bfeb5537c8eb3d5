"""Causal estimators: a filtered differentiator and its matched low-pass.

Contact detection (thresholds with hysteresis) is :func:`.kernels.contact_states`.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels


class _FirstOrder:
    """The state shared by the filters below: a time constant and the last samples.

    The state is held in arrays (``last``, ``estimate``) and a ``stage`` so that the
    compiled scans of :mod:`.kernels` update it as these classes do (one sample at a time
    through the same step functions).

    Args:
        cutoff: Cut-off frequency ``f_c`` of the low-pass [Hz].
        size: Length of the filtered vectors (default: that of the first sample).
    """

    def __init__(self, cutoff: float, size: int = 0) -> None:
        if not cutoff > 0.0:
            raise ValueError(f'cutoff must be positive [Hz], got {cutoff}')
        self.tau = 1.0 / (2.0 * math.pi * cutoff)
        self.last = np.zeros(size)
        self.estimate = np.zeros(size)
        self.stage = 0  # see kernels.differentiate_step and kernels.low_pass_step

    def reset(self) -> None:
        """Forget the history (after a time jump)."""
        self.stage = 0

    def _vector(self, x: np.ndarray) -> np.ndarray:
        """``x`` as a float vector; the state is sized to it while nothing is kept."""
        x = np.asarray(x, dtype=float)
        if x.size != self.last.size:
            if self.stage:
                raise ValueError(f'a vector of {x.size} after vectors of {self.last.size}')
            self.last = np.zeros(x.size)
            self.estimate = np.zeros(x.size)
        return x


class Differentiator(_FirstOrder):
    """Backward difference followed by a first-order low-pass, for irregular sampling.

    For a sample ``x_k`` at time ``t_k`` with ``dt = t_k - t_{k-1} > 0``:
    ``d_k = (x_k - x_{k-1}) / dt``, ``y_k = y_{k-1} + alpha (d_k - y_{k-1})``,
    ``alpha = dt / (tau + dt)``, ``tau = 1 / (2 pi f_c)`` (backward-Euler discretisation of
    ``tau y' + y = d``); the first estimate is ``d_k`` itself. The estimate lags the true
    derivative by ``tau + dt / 2``: ``tau`` from the low-pass (exact for a ramp at any
    ``dt``) and half a step from the backward difference. At 1 kHz with ``f_c = 50 Hz``
    that is 3.18 + 0.5 = 3.7 ms (measured in ``test_filters.py``). One step is
    :func:`.kernels.differentiate_step`.

    Args:
        cutoff: Cut-off frequency ``f_c`` of the low-pass [Hz].
        size: Length of the differentiated vectors (default: that of the first sample).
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
        self.stage = kernels.differentiate_step(self._vector(x), dt, self.tau, self.last,
                                                self.estimate, self.stage)
        return self.estimate.copy() if self.stage == 2 else None


class MatchedLowPass(_FirstOrder):
    """The :class:`Differentiator`'s delay for a signal that is not differentiated.

    ``y_k = y_{k-1} + alpha ((x_k + x_{k-1}) / 2 - y_{k-1})``, ``alpha = dt / (tau + dt)``:
    the mean of the last two samples is delayed by ``dt / 2`` like the backward
    difference, then the same low-pass adds ``tau``. A measured quantity compared with a
    differentiated one (a contact force against ``m a``) passes through this so that
    both lag alike; without it their difference shows the signal's rate times the lag.
    One step is :func:`.kernels.low_pass_step`.

    Args:
        cutoff: Cut-off frequency ``f_c`` of the low-pass [Hz], as the differentiator's.
        size: Length of the filtered vectors (default: that of the first sample).
    """

    def update(self, x: np.ndarray, dt: float) -> np.ndarray:
        """Add a vector ``x`` taken ``dt`` [s] after the previous one; the filtered value.

        The value is a new array, not the filter's state.
        """
        self.stage = kernels.low_pass_step(self._vector(x), dt, self.tau, self.last,
                                           self.estimate, self.stage)
        return self.estimate.copy()
