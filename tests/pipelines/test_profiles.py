"""Profile files: the shipped ones load; unknown keys, stages and orders are errors naming file and key."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from hcrmp_data.errors import ConfigError
from hcrmp_data.pipelines import STAGES, load_profile, plan

ROOT = Path(__file__).resolve().parents[2]
MINIMAL = '[pipeline]\nname = "t"\nstages = ["rollout", "report"]\n[rollout]\nscenarios = ["merging"]\n'


def _write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "pipelines" / "t.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "pipelines").glob("*.toml")))
def test_shipped_profiles_load_and_state_their_wall_time(name: str) -> None:
    profile, path = load_profile(name)
    assert profile.name == name == path.stem
    assert Path(profile.kb.corpus).is_absolute() and Path(profile.kb.corpus).is_dir()
    assert profile.pipeline.measured and "MEASURED" not in profile.pipeline.measured
    assert [s for s, _ in plan(profile)][0] == profile.pipeline.stages[0]


def test_micro_runs_every_available_stage() -> None:
    profile, _ = load_profile("micro")
    assert profile.pipeline.stages == STAGES


def test_unknown_key_names_file_and_key(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"t\.toml.*rollout.*unknown key 'episods'"):
        load_profile(_write(tmp_path, MINIMAL + "episods = 3\n"))
    with pytest.raises(ConfigError, match="unknown key 'hintz'"):
        load_profile(_write(tmp_path, MINIMAL + "[hintz]\nsamples = 2\n"))


@pytest.mark.parametrize(("stages", "message"), [
    ('["rollout", "train", "report"]', "reads hints; add 'gen-hints'"),
    ('["rollout", "eval"]', "'eval' needs 'train'"),
    ('["rollout", "shuffle"]', "unknown stage 'shuffle'"),
    ('["report", "rollout"]', "run order"),
    ('["gen-hints", "report"]', "needs 'rollout'"),
])
def test_bad_stage_lists(tmp_path: Path, stages: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_profile(_write(tmp_path, f'[pipeline]\nname = "t"\nstages = {stages}\n'))


def test_train_cells_need_rollout_cells_and_known_methods(tmp_path: Path) -> None:
    text = ('[pipeline]\nname = "t"\nstages = ["rollout", "gen-hints", "train"]\n[rollout]\nscenarios = ["merging"]\n'
            'densities = ["medium"]\n')
    with pytest.raises(ConfigError, match="trilemma/medium is not a rollout cell"):
        load_profile(_write(tmp_path, text + '[train]\nmethods = ["hcrmp"]\n'))
    with pytest.raises(ConfigError, match="unknown method"):
        load_profile(_write(tmp_path, text + '[train]\nmethods = ["sac"]\nscenarios = ["merging"]\n'))
    with pytest.raises(ConfigError, match="train.ppo.seed"):
        load_profile(_write(tmp_path, text + '[train]\nscenarios = ["merging"]\nppo = { seed = 3 }\n'))
    profile, _ = load_profile(_write(tmp_path, text + '[train]\nmethods = ["ppo", "hcrmp-no-csa"]\n'
                                     'scenarios = ["merging"]\nseeds = [0, 1]\n'))
    assert [s for s, _ in plan(profile)] == [
        "rollout/merging/medium", "gen-hints", "gen-hints/no-retrieval", "train/ppo/merging/medium/seed0",
        "train/ppo/merging/medium/seed1", "train/hcrmp-no-csa/merging/medium/seed0",
        "train/hcrmp-no-csa/merging/medium/seed1"]


def test_only_trains_a_method_in_some_cells(tmp_path: Path) -> None:
    text = ('[pipeline]\nname = "t"\nstages = ["rollout", "gen-hints", "train", "top-up", "eval", "report"]\n'
            '[rollout]\nscenarios = ["trilemma", "merging"]\ndensities = ["medium"]\n'
            '[train]\nmethods = ["ppo", "hcrmp-no-csa"]\nscenarios = ["trilemma", "merging"]\n')
    profile, _ = load_profile(_write(tmp_path, text + 'only = { "hcrmp-no-csa" = ["trilemma/medium"] }\n'))
    assert [s for s, _ in plan(profile)] == [
        "rollout/trilemma/medium", "rollout/merging/medium", "gen-hints", "gen-hints/no-retrieval",
        "train/ppo/trilemma/medium/seed0", "train/hcrmp-no-csa/trilemma/medium/seed0", "train/ppo/merging/medium/seed0",
        "top-up/trilemma/medium/no-retrieval", "eval/trilemma/medium", "eval/merging/medium", "report"]
    everywhere, _ = load_profile(_write(tmp_path, text))
    assert "top-up/merging/medium/no-retrieval" in [s for s, _ in plan(everywhere)]
    with pytest.raises(ConfigError, match=r"train\.only\.mc-ppo: not one of train\.methods"):
        load_profile(_write(tmp_path, text + 'only = { "mc-ppo" = ["trilemma/medium"] }\n'))
    with pytest.raises(ConfigError, match=r"train\.only\.ppo: .*'trilemma/high' is not one"):
        load_profile(_write(tmp_path, text + 'only = { "ppo" = ["trilemma/high"] }\n'))


def test_cells_and_relative_corpus(tmp_path: Path) -> None:
    profile, _ = load_profile(_write(tmp_path, MINIMAL + 'densities = ["low", "high"]\n[kb]\ncorpus = "kb"\n'))
    assert [s for s, _ in plan(profile)] == ["rollout/merging/low", "rollout/merging/high", "report"]
    assert profile.kb.corpus == str(tmp_path / "kb")  # relative to the folder holding pipelines/
    with pytest.raises(ConfigError, match="unknown 'fog'"):
        load_profile(_write(tmp_path, MINIMAL + 'densities = ["fog"]\n'))
    with pytest.raises(ConfigError, match="no such profile file"):
        load_profile(str(tmp_path / "missing.toml"))
    with pytest.raises(ConfigError, match="profiles are: .*micro"):
        load_profile("no-such-profile")


def test_hallucination_sweep_plan(tmp_path: Path) -> None:
    text = ('[pipeline]\nname = "t"\nstages = ["rollout", "gen-hints", "train", "eval", "report"]\n'
            '[rollout]\nscenarios = ["trilemma"]\ndensities = ["medium"]\n'
            '[train]\nmethods = ["ppo", "hcrmp-no-csa"]\n[sweep]\nhallucination_rates = [0.0, 0.42]\n')
    profile, _ = load_profile(_write(tmp_path, text))
    assert [s for s, _ in plan(profile)] == [
        "rollout/trilemma/medium", "gen-hints/rate-0", "gen-hints/no-retrieval/rate-0", "gen-hints/rate-0.42",
        "gen-hints/no-retrieval/rate-0.42", "train/ppo/trilemma/medium/seed0",
        "train/hcrmp-no-csa/trilemma/medium/seed0/rate-0", "train/hcrmp-no-csa/trilemma/medium/seed0/rate-0.42",
        "eval/trilemma/medium/rate-0", "eval/trilemma/medium/rate-0.42", "report"]
    rates = {v.stage: v.config.surrogate.rate for v in profile.hint_variants()}
    assert rates["gen-hints/rate-0.42"] == 0.42 and rates["gen-hints/no-retrieval/rate-0"] == 0.0
    with pytest.raises(ConfigError, match="not a probability"):
        load_profile(_write(tmp_path, text.replace("0.42]", "1.5]")))
    with pytest.raises(ConfigError, match="only the surrogate backend"):
        load_profile(_write(tmp_path, text + '[hints]\nbackend = "openai"\n'))


def test_paper_lite_and_paper_cover_what_the_tables_need() -> None:
    from hcrmp_data.rl.methods import METHODS

    main = {"ppo", "mc-ppo", "hcrmp", "hcrmp-no-asr", "hcrmp-no-csa", "hcrmp-no-scm", "llm-reward", "vlm-reward",
            "curriculum-ppo"}
    paper, _ = load_profile("paper")  # the full grid
    assert len(paper.train.cells()) == 12 and set(paper.train.methods) == main <= set(METHODS)
    assert len(paper.train.seeds) == 5 and paper.eval.episodes * 5 >= 100
    _every_cell_stage_in_one_shard(paper, 12)
    lite, _ = load_profile("paper-lite")  # the claims' cells at learning budgets (its header says why)
    runs = {(t.method, t.scenario, t.density) for _, t, _ in lite.train_runs()}
    medium = {(sc, "medium") for sc in ("overtaking", "merging", "trilemma", "occluded_pedestrian")}
    for method in ("ppo", "hcrmp", "llm-reward"):  # Tables 1-2's comparison the paper's thesis rests on
        assert {(method, *c) for c in medium} <= runs
    assert {("hcrmp-no-asr", "trilemma", "medium"), ("hcrmp-no-csa", "trilemma", "medium")} <= runs  # Table 3
    assert len(lite.train.seeds) >= 2 and lite.train.steps >= 150_000  # the verdicts' least; bench learn's budget
    assert lite.eval.episodes >= 50 and len(lite.train_runs()) == 28
    _every_cell_stage_in_one_shard(lite, len(lite.train.cells()))
    sweep, _ = load_profile("hallucination")  # the hallucination curve at the same budgets
    assert sweep.sweep.hallucination_rates == (0.0, 0.2, 0.42, 0.6) and {"hcrmp", "llm-reward"} <= set(
        sweep.train.methods)
    assert len(sweep.train.seeds) >= 2 and sweep.train.steps == lite.train.steps


def _every_cell_stage_in_one_shard(profile: Any, count: int) -> None:
    from hcrmp_data.pipelines.runner import Shard

    planned = [s for s, _ in plan(profile)]
    shards = [[s for s, _ in plan(profile, Shard(i, count))] for i in range(1, count + 1)]
    cell_stages = [s for s in planned if s.startswith(("train/", "top-up/", "eval/"))]
    owned = [s for part in shards for s in part if s.startswith(("train/", "top-up/", "eval/"))]
    assert sorted(owned) == sorted(cell_stages)  # every cell stage in exactly one shard
    assert all("report" not in part for part in shards) and "report" in planned
