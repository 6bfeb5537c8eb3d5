"""The monitor's constants of state: row flags, wrench states, diagnostic levels.

Plain integers, so the compiled kernels (:mod:`.kernels`) read them as constants.
"""

from __future__ import annotations

#: Diagnostic levels, as in diagnostic_msgs/DiagnosticStatus.
OK, WARN, ERROR = 0, 1, 2

#: Row flags (bits of the ``flags`` arrays of a batch and of the criteria).
TIME_JUMP = 1
ACCELERATION_UNKNOWN = 2
NO_SUPPORT = 4
FAILED = 8
ZRAM_OUTSIDE, FRI_OUTSIDE, ZMP_OUTSIDE, CP_OUTSIDE = 16, 32, 64, 128
#: A support contact's state is unknown (its wrench is missing, stale or invalid): the
#: support polygon, every margin and the FRI are undefined.
CONTACT_UNKNOWN = 256
#: The ground reaction is below a small fraction of the weight: no ground point is defined.
FLIGHT = 512
#: A non-support contact's wrench (a hand, a tool) is missing: the model ZMP and the FRI,
#: which need it removed, are undefined.
OTHERS_UNKNOWN = 1024
#: Ground point -> the flag saying it is outside the support polygon.
OUTSIDE = {'zram': ZRAM_OUTSIDE, 'fri': FRI_OUTSIDE, 'zmp': ZMP_OUTSIDE,
           'capture_point': CP_OUTSIDE}

#: Per-contact wrench states (``wrench_state`` arrays).
WRENCH_OK, WRENCH_MISSING, WRENCH_INVALID = 0, 1, 2
