"""Conditions -> prompts -> LLM backends -> parsed hints; ASR/CSA encoding; the Semantic Cache.

Import the submodules directly (``hcrmp_data.hints.cache``, ``.gen``, ...); nothing heavy is
imported here. See docs/hints.md for the design.
"""

from __future__ import annotations
