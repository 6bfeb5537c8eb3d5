"""Where the package's data files are: the source checkout, or the installed share folder."""

from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = 'stability_monitor'


def _installed_share() -> Path | None:
    """The package's share folder in a ROS workspace (``ament_index``), if installed."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(PACKAGE))
    except (LookupError, OSError):  # not installed, or AMENT_PREFIX_PATH not set
        return None


def share_path(*parts: str) -> Path:
    """Path of a data file (``urdf/...``, ``config/...``).

    Looked up in the installed share folder of a ROS workspace (``ament_index``, as after
    ``colcon build``), then the source checkout, then ``<sys.prefix>/share``.

    Raises:
        FileNotFoundError: none of them has it.
    """
    share = _installed_share()
    candidates = [*([share.joinpath(*parts)] if share is not None else []),
                  Path(__file__).resolve().parent.parent.joinpath(*parts),
                  Path(sys.prefix, 'share', PACKAGE, *parts)]
    for candidate in candidates:
        if candidate.exists():
            return candidate
    raise FileNotFoundError(f'{"/".join(parts)} not found in {[str(c) for c in candidates]}')
