"""Pipeline profiles: one TOML file per profile in ``pipelines/``, loaded into typed, strict configs.

A profile has a ``[pipeline]`` table (name, stages) and one table per stage, each the stage's own
config dataclass (``[kb]`` is ``KbBuildConfig``, ``[hints]`` is ``HintsConfig``, ...), so a
misspelled key anywhere is an error naming the file and the key. Relative paths in a profile (the KB
corpus) are relative to the project folder that holds ``pipelines/``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hcrmp_data.config import from_dict, load_toml
from hcrmp_data.errors import ConfigError
from hcrmp_data.hints.config import HintsConfig
from hcrmp_data.kb.build import KbBuildConfig
from hcrmp_data.names import DENSITIES, SCENARIOS
from hcrmp_data.rl.config import EvalConfig, TrainConfig
from hcrmp_data.rollout.config import POLICIES, RolloutConfig

PROFILES_DIR = "pipelines"  # next to the project's kb/ folder
# Every stage the runner knows, in the order it runs them.
STAGES: tuple[str, ...] = ("build-kb", "rollout", "gen-hints", "train", "top-up", "eval", "report")
NEEDS: dict[str, tuple[str, ...]] = {"gen-hints": ("rollout",), "top-up": ("train",), "eval": ("train",)}


@dataclass(frozen=True)
class PipelineSection:
    """The ``[pipeline]`` table: what the profile is and which stages it runs."""

    name: str  # profile name (the file's stem by convention); in the report's id
    description: str = ""  # one line for humans
    stages: tuple[str, ...] = STAGES  # stages to run, a subset of STAGES in that order
    measured: str = ""  # measured wall time, e.g. "41 s on the 2-core dev machine (2026-12-13)"

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError("pipeline.name: give the profile a name")
        for stage in self.stages:
            if stage not in STAGES:
                raise ConfigError(f"pipeline.stages: unknown stage {stage!r}; stages are {', '.join(STAGES)}")
        if list(self.stages) != [s for s in STAGES if s in self.stages]:
            raise ConfigError(f"pipeline.stages: list them in run order: {', '.join(STAGES)}")
        for stage in self.stages:
            for need in NEEDS.get(stage, ()):
                if need not in self.stages:
                    raise ConfigError(f"pipeline.stages: {stage!r} needs {need!r}")


@dataclass(frozen=True)
class RolloutCells:
    """The ``[rollout]`` table: one rollout artifact per (scenario, density) cell."""

    scenarios: tuple[str, ...] = SCENARIOS  # driving conditions
    densities: tuple[str, ...] = DENSITIES  # traffic densities
    episodes: int = 10  # episodes per cell
    seed: int = 0  # run seed of every cell (episode seeds are paired across cells' policies)
    policy: str = "scripted"  # scripted or random (checkpoints come from the train stage)
    hint_period: int = 10  # control steps between two hint conditions
    workers: int = 2  # worker processes per cell (not in the ids)

    def __post_init__(self) -> None:
        for name, values, allowed in (("scenarios", self.scenarios, SCENARIOS),
                                      ("densities", self.densities, DENSITIES)):
            if not values:
                raise ConfigError(f"rollout.{name}: list at least one")
            bad = [v for v in values if v not in allowed]
            if bad:
                raise ConfigError(f"rollout.{name}: unknown {bad[0]!r}; choose from {', '.join(allowed)}")
            if len(set(values)) != len(values):
                raise ConfigError(f"rollout.{name}: each at most once")
        if self.policy not in POLICIES:
            raise ConfigError(f"rollout.policy {self.policy!r}: a profile rolls out {' or '.join(POLICIES)}")
        self.cells()  # RolloutConfig validates the rest

    def cells(self) -> list[RolloutConfig]:
        return [RolloutConfig(scenario=s, density=d, episodes=self.episodes, seed=self.seed, policy=self.policy,
                              hint_period=self.hint_period, workers=self.workers)
                for s in self.scenarios for d in self.densities]


@dataclass(frozen=True)
class TrainCells:
    """The ``[train]`` table: one checkpoint per (method, scenario, density, seed), ``only`` taken out."""

    methods: tuple[str, ...] = ("ppo", "hcrmp")  # --method values (rl.methods.METHODS)
    scenarios: tuple[str, ...] = ("trilemma",)  # training conditions (each needs a rollout cell for its hints)
    densities: tuple[str, ...] = ("medium",)  # training densities
    seeds: tuple[int, ...] = (0,)  # training seeds (the eval bootstrap's unit)
    steps: int = 4096  # env steps per run, over all envs
    hint_period: int = 10  # control steps between hints
    max_agents: int = 10  # observation slots
    semantic_embedder: str = "minilm"  # vlm-reward's text encoder (hash: fast, for toy profiles)
    ppo: dict[str, Any] = field(default_factory=dict)  # overrides of rl.config.DEFAULT_PPO (n_envs, network, ...)
    scm: dict[str, Any] = field(default_factory=dict)  # overrides of the Semantic Cache's CacheConfig
    workers: int | None = None  # env processes at once (default: one per env); never changes the result
    # methods trained in some cells of the grid only: method -> ["scenario/density", ...]; unlisted: every cell
    only: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("methods", "scenarios", "densities", "seeds"):
            values = getattr(self, name)
            if not values:
                raise ConfigError(f"train.{name}: list at least one")
            if len(set(values)) != len(values):
                raise ConfigError(f"train.{name}: each at most once")
        grid = {f"{sc}/{d}" for sc in self.scenarios for d in self.densities}
        for method, cells in self.only.items():
            if method not in self.methods:
                raise ConfigError(f"train.only.{method}: not one of train.methods ({', '.join(self.methods)})")
            outside = sorted(set(cells) - grid)
            if not cells or outside or len(set(cells)) != len(cells):
                bad = f"; {outside[0]!r} is not one" if outside else ""
                raise ConfigError(f"train.only.{method}: list cells of the grid, each once, as \"scenario/density\""
                                  f"{bad} (grid: {', '.join(sorted(grid))})")
        self.runs()  # TrainConfig validates methods, cells, budgets and ppo keys

    def trains(self, method: str, cell: tuple[str, str]) -> bool:
        """Whether ``method`` trains in ``cell`` (``only`` restricts it; unlisted methods train everywhere)."""
        return method not in self.only or f"{cell[0]}/{cell[1]}" in self.only[method]

    def runs(self) -> list[TrainConfig]:
        return [TrainConfig(method=m, scenario=sc, density=d, steps=self.steps, seed=seed,
                            hint_period=self.hint_period, max_agents=self.max_agents, ppo=dict(self.ppo),
                            scm=dict(self.scm), semantic_embedder=self.semantic_embedder)
                for sc in self.scenarios for d in self.densities for m in self.methods if self.trains(m, (sc, d))
                for seed in self.seeds]

    def cells(self) -> list[tuple[str, str]]:
        """The grid's cells where at least one method trains."""
        return [(sc, d) for sc in self.scenarios for d in self.densities
                if any(self.trains(m, (sc, d)) for m in self.methods)]


@dataclass(frozen=True)
class EvalCells:
    """The ``[eval]`` table: one eval artifact per training cell, every method's checkpoints in it."""

    episodes: int = 20  # episodes per checkpoint on the fixed evaluation seeds
    bootstrap: int = 2000  # bootstrap resamples of the confidence intervals
    confidence: float = 0.95  # CI level
    workers: int = 2  # worker processes (one SUMO each); never changes the result

    def __post_init__(self) -> None:
        self.config()
        if self.workers < 1:
            raise ConfigError(f"eval.workers: must be >= 1, got {self.workers}")

    def config(self) -> EvalConfig:
        return EvalConfig(episodes=self.episodes, bootstrap=self.bootstrap, confidence=self.confidence)


@dataclass(frozen=True)
class SweepConfig:
    """The ``[sweep]`` table: the surrogate's hallucination rate as a sweep (the paper's central claim)."""

    hallucination_rates: tuple[float, ...] = ()  # hints.surrogate.rate values; each gets its own hints, runs, eval

    def __post_init__(self) -> None:
        for rate in self.hallucination_rates:
            if not 0.0 <= rate <= 1.0:
                raise ConfigError(f"sweep.hallucination_rates: {rate} is not a probability in [0, 1]")
        if len(set(self.hallucination_rates)) != len(self.hallucination_rates):
            raise ConfigError("sweep.hallucination_rates: each rate at most once")


def rate_tag(rate: float | None) -> str:
    """Stage-name suffix of a sweep rate: ``/rate-0.42``; empty without a sweep."""
    return "" if rate is None else f"/rate-{rate:g}"


@dataclass(frozen=True)
class HintVariant:
    """One hints artifact a profile builds."""

    stage: str  # gen-hints[/no-retrieval][/rate-R]
    config: HintsConfig
    rate: float | None  # sweep rate, None without a sweep


@dataclass(frozen=True)
class ReportConfig:
    """The ``[report]`` table: what the Markdown report draws besides its tables."""

    renders: int = 1  # bird's-eye PNGs per rollout cell (its first episodes); 0: none
    dpi: int = 80  # resolution of the report's PNGs
    window_ms: float = 1000.0  # hint delivery window: slower responses count as falling back to the cache

    def __post_init__(self) -> None:
        if self.renders < 0:
            raise ConfigError(f"report.renders: must be >= 0, got {self.renders}")
        if not 30 <= self.dpi <= 300:
            raise ConfigError(f"report.dpi: choose 30..300, got {self.dpi}")
        if self.window_ms <= 0:
            raise ConfigError(f"report.window_ms: must be > 0, got {self.window_ms}")


@dataclass(frozen=True)
class Profile:
    """A whole profile file."""

    pipeline: PipelineSection  # [pipeline]
    kb: KbBuildConfig = field(default_factory=KbBuildConfig)  # [kb]: build-kb
    rollout: RolloutCells = field(default_factory=RolloutCells)  # [rollout]: one rollout per cell
    hints: HintsConfig = field(default_factory=HintsConfig)  # [hints]: gen-hints over every rollout
    train: TrainCells = field(default_factory=TrainCells)  # [train]
    eval: EvalCells = field(default_factory=EvalCells)  # [eval]
    sweep: SweepConfig = field(default_factory=SweepConfig)  # [sweep]: hallucination-rate sweep (optional)
    report: ReportConfig = field(default_factory=ReportConfig)  # [report]

    def __post_init__(self) -> None:
        stages = self.pipeline.stages
        if self.sweep.hallucination_rates:
            if self.hints.backend != "surrogate":
                raise ConfigError("sweep.hallucination_rates: only the surrogate backend has a hallucination rate; "
                                  "set hints.backend = \"surrogate\"")
            if "gen-hints" not in stages:
                raise ConfigError("sweep.hallucination_rates: the sweep varies the hints; add 'gen-hints'")
        if "train" not in stages:
            return
        from hcrmp_data.rl.methods import get_method

        hinted = [m for m in self.train.methods if get_method(m).needs_hints]
        if hinted and "gen-hints" not in stages:
            raise ConfigError(f"pipeline.stages: train.methods {hinted[0]!r} reads hints; add 'gen-hints'")
        if hinted:
            rolled = {(c.scenario, c.density) for c in self.rollout.cells()}
            for cell in self.train.cells():
                if cell not in rolled:
                    raise ConfigError(f"train: cell {cell[0]}/{cell[1]} is not a rollout cell, so the hints hold "
                                      "none of its conditions; add it to rollout.scenarios/densities")

    @property
    def name(self) -> str:
        return self.pipeline.name

    def rates(self) -> tuple[float | None, ...]:
        """The sweep's hallucination rates, or (None,) without a sweep."""
        return self.sweep.hallucination_rates or (None,)

    def hint_variants(self) -> list[HintVariant]:
        """The hints artifacts to build: the profile's, the other retrieval setting when a method asks for it
        (hcrmp-no-csa needs hints without retrieval), each once per sweep rate."""
        from hcrmp_data.rl.methods import get_method

        other = not self.hints.retrieval
        wanted = ({get_method(m).retrieval for m in self.train.methods if get_method(m).needs_hints}
                  if "train" in self.pipeline.stages else set())
        out = []
        for rate in self.rates():
            base = self.hints if rate is None else dataclasses.replace(
                self.hints, surrogate=dataclasses.replace(self.hints.surrogate, rate=rate))
            out.append(HintVariant("gen-hints" + rate_tag(rate), base, rate))
            if other in wanted:
                name = "gen-hints/retrieval" if other else "gen-hints/no-retrieval"
                out.append(HintVariant(name + rate_tag(rate), dataclasses.replace(base, retrieval=other), rate))
        return out

    def train_runs(self) -> list[tuple[str, TrainConfig, float | None]]:
        """(stage name, config, sweep rate) of every checkpoint; methods that read no hints train once."""
        from hcrmp_data.rl.methods import get_method

        out = []
        for run in self.train.runs():
            name = f"train/{run.method}/{run.scenario}/{run.density}/seed{run.seed}"
            rates = self.rates() if get_method(run.method).needs_hints else (None,)
            out.extend((name + rate_tag(rate), run, rate) for rate in rates)
        return out

    def top_up_stages(self) -> list[tuple[str, tuple[str, str], HintVariant]]:
        """(stage name, training cell, hints variant) of every top-up: per cell, each hints version its runs
        replayed gets the conditions they missed (``gen-hints --top-up``), and that cell's eval replays it."""
        if "top-up" not in self.pipeline.stages:
            return []
        from hcrmp_data.rl.methods import get_method

        out = []
        for cell in self.train.cells():
            for variant in self.hint_variants():
                trained = [get_method(m) for m in self.train.methods if self.train.trains(m, cell)]
                if any(self._reads(method, variant) for method in trained):
                    out.append((f"top-up/{cell[0]}/{cell[1]}{variant.stage[len('gen-hints'):]}", cell, variant))
        return out

    def _reads(self, method: Any, variant: HintVariant) -> bool:
        """Whether ``method``'s runs replay ``variant`` (the runner's choice of hints, spelled once)."""
        return method.needs_hints and (method.retrieval is not False) == variant.config.retrieval

    def eval_stages(self) -> list[tuple[str, tuple[str, str], float | None]]:
        """(stage name, training cell, sweep rate) of every eval artifact."""
        return [(f"eval/{sc}/{d}" + rate_tag(rate), (sc, d), rate) for sc, d in self.train.cells()
                for rate in self.rates()]


def project_root() -> Path:
    """The folder holding ``pipelines/`` and ``kb/``: the working directory when it has them, else the checkout."""
    cwd = Path.cwd()
    if (cwd / PROFILES_DIR).is_dir():
        return cwd
    return Path(__file__).resolve().parents[2]


def profile_path(name_or_path: str) -> Path:
    """``smoke`` -> ``<project>/pipelines/smoke.toml``; a path to a ``.toml`` file is taken as it is."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or len(candidate.parts) > 1:
        if not candidate.is_file():
            raise ConfigError(f"--profile {name_or_path}: no such profile file")
        return candidate.resolve()
    folder = project_root() / PROFILES_DIR
    path = folder / f"{name_or_path}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []
        raise ConfigError(f"--profile {name_or_path}: no {path}; profiles are: {', '.join(known) or 'none'}")
    return path


def load_profile(name_or_path: str) -> tuple[Profile, Path]:
    """The validated profile and its file; relative corpus paths are made absolute against the project."""
    path = profile_path(name_or_path)
    data = load_toml(path)
    profile = from_dict(Profile, data, where=str(path))
    corpus = Path(profile.kb.corpus)
    if not corpus.is_absolute():
        root = path.parent.parent if path.parent.name == PROFILES_DIR else project_root()
        profile = dataclasses.replace(profile, kb=dataclasses.replace(profile.kb, corpus=str(root / corpus)))
    return profile, path


def profile_dict(profile: Profile) -> dict[str, Any]:
    """Plain dict of a profile (for --print-config and the report artifact's config)."""
    return dataclasses.asdict(profile)
