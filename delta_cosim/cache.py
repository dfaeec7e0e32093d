"""Where delta-cosim keeps what it builds: compiled laws, the compiled step loop, and plant FMUs
when it runs outside a source checkout."""
from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """``$DELTA_COSIM_CACHE`` if set, else ``~/.cache/delta-cosim`` (not created here)."""
    root = os.environ.get("DELTA_COSIM_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "delta-cosim"
