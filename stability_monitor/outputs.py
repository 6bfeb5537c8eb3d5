"""The output topics and what each carries, for the node and for ``analyze``'s bag.

Derived from :data:`~stability_monitor.quantities.QUANTITIES`: :func:`streams` lists
every topic (one per contact for a per-contact quantity) and :func:`stream_values` maps
:class:`~stability_monitor.core.criteria.Criteria` (a batch of instants) to a topic's
values at once, so the live node (small batches) and the offline bag (large batches)
publish the same numbers. Names are relative to the node's private namespace (``~/com``
is ``com`` here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .core.criteria import GROUND_POINTS, Criteria
from .quantities import (
    GROUND,
    MARGIN,
    POINT,
    POLYGON,
    POLYGON_TOPIC,
    QUANTITIES,
    VECTOR,
    WRENCH,
    Quantity,
    margin_vectors,
    values,
)

__all__ = ['POINT', 'POLYGON', 'POLYGON_TOPIC', 'VECTOR', 'WRENCH', 'Stream',
           'polygon_points', 'row_values', 'stream_values', 'streams']


@dataclass(frozen=True)
class Stream:
    """One output topic.

    Attributes:
        topic: Name relative to the node's namespace.
        quantity: What it carries.
        contact: For a per-contact quantity, the contact's index (else -1).
    """

    topic: str
    quantity: Quantity
    contact: int = -1

    @property
    def msgtype(self) -> str:
        """Its message type."""
        return self.quantity.msgtype


def streams(contacts: Sequence[str], quantities: Sequence[Quantity] = QUANTITIES
            ) -> tuple[Stream, ...]:
    """Every published topic but the support polygon, in registry order."""
    out: list[Stream] = []
    for quantity in quantities:
        if not quantity.topic:
            continue
        if quantity.per_contact:
            out += [Stream(f'{name}/{quantity.topic}', quantity, k)
                    for k, name in enumerate(contacts)]
        else:
            out.append(Stream(quantity.topic, quantity))
    return tuple(out)


def stream_values(criteria: Criteria, stream: Stream) -> np.ndarray:
    """A topic's values for every row: (n, 3), or (n, 6) for a wrench.

    A row holding NaN is undefined at that instant and is not published. Ground points
    lie on their plane (z: the support plane, or a contact's sole plane); margins carry
    the vector to the nearest boundary point in x, y and the signed distance in z.
    """
    quantity = stream.quantity
    data = values(criteria, quantity)
    if stream.contact >= 0:
        data = data[:, stream.contact]
    if quantity.kind == MARGIN:
        return np.column_stack([margin_vectors(criteria, quantity), data[:, 0]])
    if quantity.kind == GROUND:
        z = np.asarray(getattr(criteria, quantity.z_attribute))
        return np.column_stack([data, z[:, stream.contact] if stream.contact >= 0 else z])
    return data


def row_values(criteria: Criteria, row: int, streams: Sequence[Stream]
               ) -> list[list[float] | None]:
    """Each stream's values at one row, as floats: :func:`stream_values` of that row.

    None where the stream is undefined (a value is NaN). For the node, which publishes
    row by row: each array the streams read is turned into Python floats once for the
    row (one ``tolist``), then the streams pick their values from those lists.
    """
    rows: dict[str, Any] = {}

    def row_of(name: str) -> Any:
        found = rows.get(name)
        if found is None:
            found = rows[name] = getattr(criteria, name)[row].tolist()
        return found

    out: list[list[float] | None] = []
    for stream in streams:
        quantity = stream.quantity
        k = stream.contact
        if quantity.kind == MARGIN:
            point = GROUND_POINTS.index(quantity.source)
            vx, vy = row_of('margin_vectors')[point]
            row_data = [vx, vy, row_of('margins')[point]]
        else:
            data = row_of(quantity.source)
            row_data = list(data if k < 0 else data[k])
            if quantity.kind == GROUND:
                z = row_of(quantity.z_attribute)
                row_data.append(z if k < 0 else z[k])
        out.append(row_data if all(map(math.isfinite, row_data)) else None)
    return out


def polygon_points(criteria: Criteria, i: int) -> np.ndarray | None:
    """Support polygon of row ``i`` as (H, 3) points on its plane, or None when empty."""
    count = int(criteria.polygon_count[i])
    if count == 0:
        return None
    return np.column_stack([criteria.polygon[i, :count],
                            np.full(count, criteria.ground_z[i])])
