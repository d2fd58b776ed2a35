"""The kb commands through click: --json shapes, text output and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli, main

REPO = Path(__file__).resolve().parents[2]
CORPUS = str(REPO / "kb")


def _run(home: Path, *args: str) -> dict | list:
    result = CliRunner().invoke(cli, ["--home", str(home), *args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def test_build_search_eval_json(tmp_path: Path) -> None:
    built = _run(tmp_path, "build-kb", "--corpus", CORPUS, "--embedder", "hash", "--json")
    assert set(built) == {"artifact", "path"} and built["artifact"].startswith("kb-")
    assert Path(built["path"], "index.faiss").is_file()
    again = _run(tmp_path, "build-kb", "--corpus", CORPUS, "--embedder", "hash", "--json")
    assert again == built

    hits = _run(tmp_path, "kb", "search", "a child runs out between parked cars", "-k", "3", "--json")
    assert isinstance(hits, list) and len(hits) == 3
    assert {"id", "score", "cosine", "text", "source", "tags", "provision", "prior", "rank"} <= set(hits[0])
    assert hits[0]["cosine"] == hits[0]["score"]  # a hash KB ranks by plain cosine
    assert [h["rank"] for h in hits] == [1, 2, 3]
    by_id = _run(tmp_path, "kb", "search", "zip merge", "-k", "1", "--index", built["artifact"], "--json")
    by_path = _run(tmp_path, "kb", "search", "zip merge", "-k", "1", "--index", built["path"], "--json")
    assert by_id == by_path

    report = _run(tmp_path, "kb", "eval", "--corpus", CORPUS, "--embedder", "hash", "--json")
    assert report["queries"] >= 60 and report["passages"] >= 150
    (result,) = report["results"]
    assert result["embedder"] == "hash"
    assert {"hit@3", "recall@3", "mrr", "by_style", "by_split", "misses"} <= set(result)
    assert set(result["by_split"]) == {"dev", "test"}
    assert 0.0 <= result["recall@3"] <= result["hit@3"] <= 1.0


def test_text_output(tmp_path: Path) -> None:
    runner = CliRunner()
    out = runner.invoke(cli, ["--home", str(tmp_path), "build-kb", "--corpus", CORPUS, "--embedder", "hash"])
    assert out.exit_code == 0 and out.output.startswith("built kb-")
    out = runner.invoke(cli, ["--home", str(tmp_path), "kb", "search", "joining from the slip road"])
    assert out.exit_code == 0 and "1. " in out.output and "score" in out.output
    out = runner.invoke(cli, ["--home", str(tmp_path), "build-kb", "--corpus", CORPUS, "--set", "embedder=hash"])
    assert "nothing to do" in out.output
    out = runner.invoke(cli, ["build-kb", "--print-config", "--json"])
    assert json.loads(out.output)["embedder"] == "minilm"
    out = runner.invoke(cli, ["build-kb", "--set", "embedder=minilm-dense", "--print-config", "--json"])
    assert json.loads(out.output)["embedder"] == "minilm-dense"  # the plain-cosine baseline


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["kb", "search", "x"], "no KB artifact under"),
        (["build-kb", "--corpus", "/nonexistent/kb", "--embedder", "hash"], "no such corpus file or folder"),
        (["build-kb", "--set", "embeder=hash"], "unknown key 'embeder'"),
    ],
)
def test_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list, message: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--home", str(tmp_path), *args])
    assert exc.value.code == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err


def test_embedder_mismatch_from_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _run(tmp_path, "build-kb", "--corpus", CORPUS, "--embedder", "hash", "--json")
    with pytest.raises(SystemExit):
        main(["--home", str(tmp_path), "kb", "search", "x", "--embedder", "minilm"])
    assert "built with embedder 'hash', but 'minilm' was asked for" in capsys.readouterr().err


def test_help_does_not_import_heavy_modules() -> None:
    code = (
        "import sys; from hcrmp_data.cli import main\n"
        "try:\n    main(['kb', '--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('faiss', 'torch', 'sentence_transformers', 'pyarrow') if m in sys.modules]\n"
        "print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
