"""The names every layer shares: driving conditions, traffic densities, reward components and metrics.

Each is defined here once and imported everywhere else, so the simulator, the configs, the hints,
the KB priors and the CLI's choices cannot drift apart. The module imports nothing: the CLI reads
these names for its ``--help`` without loading ``hcrmp_data.sim`` (which imports Gymnasium and numpy).
Orders matter: conditions encode a scenario or density by its index, and the critics and the
weights lambda follow ``COMPONENTS``.
"""

SCENARIOS = ("overtaking", "merging", "trilemma", "occluded_pedestrian")  # the paper's four driving conditions
DENSITIES = ("low", "medium", "high")  # traffic densities (sim.scenarios.DENSITY_TABLE defines each)
DENSITY_CHOICES = (*DENSITIES, "mixed")  # a train or eval run's density: mixed draws one per episode
COMPONENTS = ("safety", "efficiency", "comfort")  # reward components, one per critic, in critic order
METRIC_NAMES = ("SR", "CR", "AS", "TD", "TS", "SV", "AV")  # the paper's episode metrics (sim.metrics defines each)
RATE_METRICS = ("SR", "CR")  # the metrics that are 0/1 per episode, reported in percent of episodes
