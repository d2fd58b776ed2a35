"""Episode logs for people: MCAP files Foxglove opens, bird's-eye renders (PNG, GIF) for reports, and
Minari datasets for offline-RL users (``export_minari``, the ``minari`` extra).

Both read a rollout artifact (its ``steps``, ``agents``, ``conditions`` and ``episodes`` tables), the
scenario's network for the lanes, and, when one exists, a hints artifact built from the rollout.
Neither writes into the store: they are views of an artifact, named after its id.

Example::

    from hcrmp_data.export import export_mcap, render_episode

    result = export_mcap(home, "rollout-1a2b", episodes=[0, 3], out="run.mcap")
    render_episode(home, "rollout-1a2b", episode=0, out="episode0.png")
"""

from __future__ import annotations

from hcrmp_data.export.episodes import EpisodeData, load_episodes
from hcrmp_data.export.mcap_log import McapResult, export_mcap
from hcrmp_data.export.minari_dataset import MinariResult, export_minari
from hcrmp_data.export.render import RenderResult, render_episode

__all__ = ["EpisodeData", "McapResult", "MinariResult", "RenderResult", "export_mcap", "export_minari", "load_episodes",
           "render_episode"]
