"""``kernels.contacts_row`` (the monitor's per-sample contact arithmetic) against numpy.

The kernel replaced this numpy code in ``StabilityMonitor.fill_row``; both must give the
same rows bit for bit (so ``analyze``'s CSV did not change), on random placements,
wrenches, missing wrenches and soles in and out of the polygon.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from stability_monitor.core import kernels
from stability_monitor.core.criteria import MeasuredBatch


def _numpy_row(batch: MeasuredBatch, i: int, placements: list[tuple[pin.SE3, pin.SE3]],
               wrenches: list[np.ndarray | None], in_polygon: list[bool],
               soles: list[np.ndarray]) -> int:
    """The former fill_row code, on Pinocchio placements (wrench frame, sole frame)."""
    for k, (wrench, (frame, sole)) in enumerate(zip(wrenches, placements, strict=True)):
        if wrench is None:
            for array in (batch.force, batch.torque, batch.origin, batch.plane_point,
                          batch.plane_normal):
                array[i, k] = np.nan
            continue
        rotation = frame.rotation
        batch.force[i, k] = rotation @ wrench[:3]
        batch.torque[i, k] = rotation @ wrench[3:]
        batch.origin[i, k] = frame.translation
        batch.plane_point[i, k] = sole.translation
        batch.plane_normal[i, k] = sole.rotation[:, 2]
    f, o = batch.force[i], batch.origin[i]
    total = batch.contact_total[i]
    total[:3] = f.sum(axis=0)
    total[3] = (o[:, 1] * f[:, 2] - o[:, 2] * f[:, 1]).sum()
    total[4] = (o[:, 2] * f[:, 0] - o[:, 0] * f[:, 2]).sum()
    total[5] = (o[:, 0] * f[:, 1] - o[:, 1] * f[:, 0]).sum()
    total[3:] += batch.torque[i].sum(axis=0)
    count = supporting = 0
    upright = True
    for (_, placement), use, sole in zip(placements, in_polygon, soles, strict=True):
        if not use:
            continue
        rotation = placement.rotation
        m = sole.shape[1]
        batch.sole_xy[i, count:count + m] = (rotation[:2, :2] @ sole).T + \
            placement.translation[:2]
        upright = upright and rotation[2, 2] > 0.0
        count += m
        supporting += 1
    batch.sole_count[i] = count
    batch.single_sole[i] = supporting == 1 and upright
    return supporting


def _kernel_row(batch: MeasuredBatch, i: int, placements: list[tuple[pin.SE3, pin.SE3]],
                wrenches: list[np.ndarray | None], in_polygon: list[bool],
                soles: list[np.ndarray]) -> int:
    """The same through the kernel, its inputs laid out as the monitor lays them."""
    c = len(placements)
    homogeneous = np.zeros((2, c, 4, 4))
    values = np.zeros((c, 6))
    for k, (frame, sole) in enumerate(placements):
        for side, placement in enumerate((frame, sole)):
            homogeneous[side, k] = placement.homogeneous
        if wrenches[k] is not None:
            values[k] = wrenches[k]
    sizes = np.array([s.shape[1] for s in soles], dtype=np.int64)
    padded = np.zeros((c, 2, sizes.max()))
    for k, sole in enumerate(soles):
        padded[k, :, :sole.shape[1]] = sole
    return kernels.contacts_row(
        i, homogeneous, values,
        np.array([w is not None for w in wrenches]), np.array(in_polygon), padded, sizes,
        batch.force, batch.torque, batch.origin, batch.contact_total, batch.plane_point,
        batch.plane_normal, batch.sole_xy, batch.sole_count, batch.single_sole)


@pytest.mark.parametrize('contacts', [1, 2, 4])
def test_contacts_row_is_the_numpy_row_bit_for_bit(contacts: int) -> None:
    rng = np.random.default_rng(contacts)
    soles = [rng.normal(size=(2, int(rng.integers(1, 6)))) * 0.1 for _ in range(contacts)]
    width = sum(s.shape[1] for s in soles)
    expected = MeasuredBatch(50, contacts, width)
    got = MeasuredBatch(50, contacts, width)
    for i in range(50):
        placements = [(pin.SE3.Random(), pin.SE3.Random()) for _ in range(contacts)]
        wrenches = [None if rng.random() < 0.2 else
                    rng.normal(size=6) * 10.0 ** rng.integers(-3, 4) for _ in range(contacts)]
        wrenches[0] = None if i % 7 == 0 else wrenches[0]
        in_polygon = [bool(rng.random() < 0.7) for _ in range(contacts)]
        if i % 5 == 0:  # a zero force of negative sign: numpy's sums start from +0.0
            wrenches[-1] = np.array([-0.0, -0.0, -0.0, -0.0, 0.0, -0.0])
        a = _numpy_row(expected, i, placements, wrenches, in_polygon, soles)
        b = _kernel_row(got, i, placements, wrenches, in_polygon, soles)
        assert a == b
    for name in ('force', 'torque', 'origin', 'plane_point', 'plane_normal', 'contact_total',
                 'sole_xy', 'sole_count', 'single_sole'):
        x, y = getattr(expected, name), getattr(got, name)
        assert x.tobytes() == y.tobytes(), name  # bits: NaN where NaN, the sign of zeros


def test_normal_forces_are_numpys_bit_for_bit() -> None:
    rng = np.random.default_rng(9)
    contacts = 3
    homogeneous = np.zeros((2, contacts, 4, 4))
    values = np.zeros((contacts, 6))
    for _ in range(200):
        placements = [(pin.SE3.Random(), pin.SE3.Random()) for _ in range(contacts)]
        has = rng.random(contacts) < 0.8
        expected = []
        for k, (frame, sole) in enumerate(placements):
            homogeneous[0, k] = frame.homogeneous
            homogeneous[1, k] = sole.homogeneous
            values[k] = rng.normal(size=6) * 100.0
            expected.append(float((sole.rotation.T @ frame.rotation)[2] @ values[k, :3])
                            if has[k] else np.nan)
        got = kernels.normal_forces(homogeneous, values, has, np.zeros(contacts))
        assert np.array(expected).tobytes() == got.tobytes()
