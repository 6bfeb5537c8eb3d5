"""The output topics and what each carries, for the node and for ``analyze``'s bag.

Derived from :data:`~stability_monitor.quantities.QUANTITIES`: :func:`triple_values` maps
:class:`~stability_monitor.core.criteria.Criteria` (a batch of instants) to every triple
topic's values at once, so the live node (small batches) and the offline bag (large
batches) publish the same numbers. Names are relative to the node's private namespace
(``~/com`` is ``com`` here).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .core.criteria import Criteria
from .quantities import (
    GROUND,
    MARGIN,
    POINT,
    POLYGON,
    POLYGON_TOPIC,
    QUANTITIES,
    VECTOR,
    Quantity,
    margin_vectors,
    topics,
    values,
)

__all__ = ['POINT', 'POLYGON', 'POLYGON_TOPIC', 'TRIPLE_TOPICS', 'VECTOR', 'polygon_points',
           'triple_values']

#: Triple topics, in the order of the second axis of :func:`triple_values`.
TRIPLE_TOPICS: tuple[Quantity, ...] = topics()


def triple_values(criteria: Criteria, ground_height: float,
                  quantities: Sequence[Quantity] = QUANTITIES) -> np.ndarray:
    """Every triple topic's values: (n, topics, 3).

    A row holding NaN is undefined at that instant and is not published. Ground points lie
    on the ground (z = ``ground_height``); margins carry the vector to the nearest boundary
    point in x, y and the signed distance in z.
    """
    published = topics(quantities)
    out = np.empty((len(criteria), len(published), 3))
    for k, quantity in enumerate(published):
        if quantity.kind == MARGIN:
            out[:, k, :2] = margin_vectors(criteria, quantity)
            out[:, k, 2] = values(criteria, quantity)[:, 0]
        elif quantity.kind == GROUND:
            out[:, k, :2] = values(criteria, quantity)
            out[:, k, 2] = ground_height
        else:
            out[:, k] = values(criteria, quantity)
    return out


def polygon_points(criteria: Criteria, i: int, ground_height: float) -> np.ndarray | None:
    """Support polygon of row ``i`` as (H, 3) points on the ground, or None when empty."""
    count = int(criteria.polygon_count[i])
    if count == 0:
        return None
    return np.column_stack([criteria.polygon[i, :count], np.full(count, ground_height)])
