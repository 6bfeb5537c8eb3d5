"""The order of the ground points in the criteria's arrays.

Plain constants without numba, so that what only reads criteria (the figure's process,
:mod:`stability_monitor.plot`) imports them without the compiled kernels. The kernels
(:mod:`.kernels`) read them as constants compiled in; numba keys its cache on the kernels'
own file, so a change here must go with a change of that file (as for :mod:`.flags`).
"""

from __future__ import annotations

#: The ground points, in the kernels' order (``points[:, k]``, ``margins[:, k]``); each has
#: a signed margin. Their names, topics and CSV columns: :mod:`stability_monitor.quantities`.
GROUND_POINTS = ('cop', 'zmp', 'fri', 'zram', 'gcom', 'capture_point')
COP, ZMP, FRI, ZRAM, GCOM, CAPTURE_POINT = range(len(GROUND_POINTS))
