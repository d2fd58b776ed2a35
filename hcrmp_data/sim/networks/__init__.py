"""The four scenario networks: plain SUMO XML sources and the .net.xml netconvert made from them.

The built ``.net.xml`` files are shipped so that a run never needs netconvert; ``make networks``
(``python -m hcrmp_data.sim.networks``) rebuilds them from the sources with the pinned SUMO.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from hcrmp_data.errors import SimulationError
from hcrmp_data.names import SCENARIOS

NETWORK_DIR = Path(__file__).resolve().parent  # one folder per scenario, named as the scenario

# netconvert options: keep our coordinates (no offset normalisation), no U-turns, no guessed extras.
NETCONVERT_OPTIONS = (
    "--no-turnarounds", "--offset.disable-normalization", "--no-warnings", "--xml-validation", "never",
)


def net_path(name: str) -> Path:
    """Path of the shipped network of scenario ``name``."""
    path = NETWORK_DIR / name / f"{name}.net.xml"
    if not path.is_file():
        raise SimulationError(f"network file {path} is missing; rebuild it with `make networks`")
    return path


def _netconvert() -> str:
    local = Path(sys.executable).with_name("netconvert")
    found = str(local) if local.exists() else shutil.which("netconvert")
    if not found:
        raise SimulationError("netconvert not found: `pip install -e .[networks]` (eclipse-sumo) provides it")
    return found


def build(name: str) -> Path:
    """Run netconvert on the plain XML of ``name`` and write its .net.xml next to the sources."""
    src = NETWORK_DIR / name
    args = [_netconvert(), "-n", str(src / f"{name}.nod.xml"), "-e", str(src / f"{name}.edg.xml")]
    connections = src / f"{name}.con.xml"
    if connections.exists():
        args += ["-x", str(connections)]
    out = src / f"{name}.net.xml"
    args += ["-o", str(out), *NETCONVERT_OPTIONS]
    result = subprocess.run(args, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise SimulationError(f"netconvert failed for {name}: {result.stderr.strip()[-500:]}")
    _strip_provenance_comment(out)
    return out


def _strip_provenance_comment(path: Path) -> None:
    """Drop netconvert's header comment (it records absolute input paths), so builds are byte-stable."""
    text = path.read_text()
    start = text.find("<!--")
    end = text.find("-->", start)
    if 0 <= start < text.find("<net"):
        text = text[:start] + text[end + 3 :].lstrip("\n")
    path.write_text(text)


def main() -> None:
    """Rebuild every shipped network (``make networks``)."""
    for name in SCENARIOS:
        print(build(name))

