"""Fixtures for the store tests: a fresh output root."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcrmp_data.store import Store


@pytest.fixture
def store(tmp_path: Path) -> Store:
    return Store(tmp_path / "home")
