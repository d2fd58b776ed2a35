"""render: a PNG (overview, snapshots, speed) and a GIF of one episode."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli
from hcrmp_data.errors import HcrmpError
from hcrmp_data.export import render_episode

from .conftest import ExportHome


def test_png_via_cli(export_home: ExportHome, tmp_path: Path) -> None:
    out = tmp_path / "ep0.png"
    res = CliRunner().invoke(cli, ["--home", str(export_home.home), "render", export_home.rollout, "--episode", "0",
                                   "--out", str(out), "--json"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    assert doc["frames"] == 4 and doc["episode"] == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_gif_and_bad_names(export_home: ExportHome, tmp_path: Path) -> None:
    result = render_episode(export_home.home, export_home.bare_rollout, 0, tmp_path / "ep.gif", every=40, dpi=40)
    assert result.path.read_bytes()[:6] in (b"GIF89a", b"GIF87a") and result.frames >= 2
    with pytest.raises(HcrmpError, match=r"\.png or a \.gif"):
        render_episode(export_home.home, export_home.rollout, 0, tmp_path / "ep.jpg")
