"""The one output root everything hcrmp-data writes goes under.

Resolution order: the global ``--home DIR`` option, else ``$HCRMP_HOME``, else ``./hcrmp-home``
(next to where you run the command, so a reproduction stays in its project folder).
"""

from __future__ import annotations

import os
from pathlib import Path

HOME_ENV = "HCRMP_HOME"
DEFAULT_HOME = Path("hcrmp-home")

# Sub-folders of the home, as constants so every stage agrees.
ARTIFACTS_DIR = "artifacts"
LOGS_DIR = "logs"
CACHE_DIR = "cache"


def resolve_home(option: str | os.PathLike[str] | None = None) -> Path:
    """Return the absolute output root chosen by option, environment or default."""
    if option:
        return Path(option).expanduser().resolve()
    env = os.environ.get(HOME_ENV)
    if env:
        return Path(env).expanduser().resolve()
    return DEFAULT_HOME.resolve()


def logs_dir(home: Path) -> Path:
    """Folder for SUMO message logs and run logs (created on demand)."""
    path = home / LOGS_DIR
    path.mkdir(parents=True, exist_ok=True)
    return path
