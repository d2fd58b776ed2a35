"""Pipelines: declarative profiles (``pipelines/*.toml``) run stage by stage into the artifact store.

``run_profile(home, load_profile("micro")[0])`` runs build-kb -> rollout (one per cell) -> gen-hints
-> report; every stage is a store artifact, so a rerun skips what is finished and a killed run
resumes the unfinished stage. ``hcrmp-data repro --profile NAME`` is the command line.
"""

from __future__ import annotations

from hcrmp_data.pipelines.config import STAGES, Profile, load_profile, profile_path
from hcrmp_data.pipelines.runner import PipelineResult, StageRun, plan, run_profile

__all__ = ["STAGES", "PipelineResult", "Profile", "StageRun", "load_profile", "plan", "profile_path", "run_profile"]
