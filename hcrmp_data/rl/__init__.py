"""The HCRMP learner: multi-critic PPO with a Beta policy (``ppo``), GAE (``gae``), networks and
checkpoint I/O. Import the submodules directly; nothing heavy is imported here.
"""

from __future__ import annotations
