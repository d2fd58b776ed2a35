"""``[train.only]`` end to end: a method kept to one cell trains, tops up and is evaluated there only (paper-lite's
ablations rest on it)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from hcrmp_data.store import open_artifact

ROOT = Path(__file__).resolve().parents[2]


def test_a_method_kept_to_one_cell_is_trained_and_evaluated_there_only(tmp_path: Path) -> None:
    micro = (ROOT / "pipelines" / "micro.toml").read_text()
    assert micro.count('scenarios = ["trilemma"]\n') == 1  # the [train] grid, widened below
    text = micro.replace('name = "micro"', 'name = "only"').replace('corpus = "kb"', f'corpus = "{ROOT / "kb"}"')
    text = text.replace('scenarios = ["trilemma"]\n', 'scenarios = ["trilemma", "occluded_pedestrian"]\n'
                        'only = { "hcrmp-no-csa" = ["trilemma/medium"] }\n')
    (tmp_path / "pipelines").mkdir()
    profile = tmp_path / "pipelines" / "only.toml"
    profile.write_text(text)
    home = tmp_path / "home"
    result = subprocess.run([sys.executable, "-m", "hcrmp_data", "--home", str(home), "repro", "--profile",
                             str(profile), "--json"], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    stages = json.loads(result.stdout)["artifacts"]
    trained = [s for s in stages if s.startswith("train/")]
    assert trained == ["train/ppo/trilemma/medium/seed0", "train/hcrmp/trilemma/medium/seed0",
                       "train/hcrmp-no-csa/trilemma/medium/seed0", "train/ppo/occluded_pedestrian/medium/seed0",
                       "train/hcrmp/occluded_pedestrian/medium/seed0"]
    assert "top-up/trilemma/medium/no-retrieval" in stages and "top-up/occluded_pedestrian/medium/no-retrieval" \
        not in stages
    methods = {cell: sorted({r["method"] for r in open_artifact(stages[f"eval/{cell}"], home).table(
        "metrics").to_pylist()}) for cell in ("trilemma/medium", "occluded_pedestrian/medium")}
    assert methods == {"trilemma/medium": ["hcrmp", "hcrmp-no-csa", "ppo"],
                       "occluded_pedestrian/medium": ["hcrmp", "ppo"]}
