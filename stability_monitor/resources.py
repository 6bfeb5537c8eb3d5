"""Where the package's data files are: the source checkout, or the installed share folder."""

from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = 'stability_monitor'


def share_path(*parts: str) -> Path:
    """Path of a data file (``urdf/...``, ``config/...``), source tree first.

    Raises:
        FileNotFoundError: neither the checkout nor ``<prefix>/share/stability_monitor``
            has it.
    """
    candidates = [Path(__file__).resolve().parent.parent.joinpath(*parts),
                  Path(sys.prefix, 'share', PACKAGE, *parts)]
    for candidate in candidates:
        if candidate.exists():
            return candidate
    raise FileNotFoundError(f'{"/".join(parts)} not found in {[str(c) for c in candidates]}')
