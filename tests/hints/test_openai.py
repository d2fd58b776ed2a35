"""The openai backend over real HTTP against a local server: replies, malformed ones, 429/500 retries, the key."""

from __future__ import annotations

import json
import threading

from click.testing import CliRunner

from hcrmp_data.cli import cli
from hcrmp_data.hints.backends.localserver import WELL_FORMED, completion, serve

from .conftest import random_conditions

KEY = "sk-test-DO-NOT-LEAK-4242"
NAN_WEIGHTS = ('{"scenario_class": "merging", "critical_agents": [], '
               '"weights": {"safety": NaN, "efficiency": 0.5, "comfort": 0.5}}')
EXPECTED = {0: "ok", 1: "not_json", 2: "ok", 3: "ok", 4: "nan_weights", 5: "transport_error",
            6: "weights_sum", 7: "missing_field"}


def _responder():  # noqa: ANN202
    attempts: dict[int, int] = {}
    lock = threading.Lock()

    def respond(index: int, body: dict) -> tuple[int, dict[str, str], str]:
        seed = body["seed"]
        with lock:
            attempts[seed] = attempts.get(seed, 0) + 1
            n = attempts[seed]
        kind = seed % len(EXPECTED)
        if kind == 1:
            return 200, {}, completion("I think you should slow down.")
        if kind == 2 and n == 1:
            return 429, {"Retry-After": "0"}, '{"error": "rate limited"}'
        if kind == 3 and n <= 2:
            return 500, {}, '{"error": "overloaded"}'
        if kind == 4:
            return 200, {}, completion(NAN_WEIGHTS)
        if kind == 5:
            return 503, {}, '{"error": "down"}'
        if kind == 6:
            return 200, {}, completion(WELL_FORMED.replace("0.15", "0.55"))
        if kind == 7:
            return 200, {}, completion('{"scenario_class": "merging"}')
        return 200, {}, completion(WELL_FORMED)

    return respond, attempts


def _rollout(home) -> str:  # noqa: ANN001
    from .conftest import write_rollout

    return write_rollout(home, random_conditions(15, seed=11))


def test_gen_hints_openai_over_http(tmp_path, monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setenv("OPENAI_API_KEY", KEY)
    rid = _rollout(tmp_path)
    respond, attempts = _responder()
    with serve(respond) as (url, received):
        result = CliRunner().invoke(cli, [
            "--home", str(tmp_path), "gen-hints", "--conditions", rid, "--backend", "openai", "--base-url", url,
            "--model", "local-test", "--no-retrieval", "--samples", "2", "--concurrency", "4",
            "--set", "openai.backoff_s=0.01", "--set", "openai.max_retries=2", "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    from hcrmp_data.store import open_artifact

    artifact = open_artifact(doc["artifact"], tmp_path)
    rows = artifact.table("hints").to_pylist()
    assert len(rows) == 30
    for row in rows:
        assert row["status"] == EXPECTED[row["seed"] % len(EXPECTED)], row
        assert row["backend"] == "openai" and row["model"] == "local-test" and row["hallucinated"] is None
        if row["status"] == "ok":
            assert row["prompt_tokens"] == 100 and row["latency_ms"] > 0
            assert row["safety"] == 0.6
        if row["status"] == "transport_error":
            assert row["response"] is None and "3 attempts" in row["status_detail"]
    counts = doc["summary"]["status_counts"]
    assert sum(counts.values()) == 30 and set(counts) <= set(EXPECTED.values())
    # retries happened where the server asked for them, and never beyond the limit
    assert all(n <= 3 for n in attempts.values())
    assert any(attempts[s] == 2 for s in attempts if s % 8 == 2) or not any(s % 8 == 2 for s in attempts)
    # requests carried the key, the schema and the sample seed ...
    first = received[0]
    assert first["headers"].get("Authorization") == f"Bearer {KEY}"
    assert '"weights"' in first["body"]["messages"][1]["content"] and first["body"]["temperature"] == 0.7
    # ... and the key is nowhere on disk or in the output
    assert KEY not in result.output
    for path in tmp_path.rglob("*"):
        if path.is_file():
            assert KEY.encode() not in path.read_bytes(), path
    assert KEY not in json.dumps(artifact.manifest)


def test_no_key_no_authorization_header(tmp_path, monkeypatch) -> None:  # noqa: ANN001
    from hcrmp_data.hints.backends import Request
    from hcrmp_data.hints.backends.openai import OpenAIBackend
    from hcrmp_data.hints.config import OpenAIConfig

    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    cond = random_conditions(1)[0]
    with serve(lambda i, b: (200, {}, completion(WELL_FORMED))) as (url, received):
        replies = OpenAIBackend(OpenAIConfig(base_url=url, model="m")).complete([Request("h", 0, 8, "p", cond)])
    assert replies[0].transport_error is None and "Authorization" not in received[0]["headers"]


def test_unreachable_server_is_a_transport_error_not_a_crash() -> None:
    from hcrmp_data.hints.backends import Request
    from hcrmp_data.hints.backends.openai import OpenAIBackend
    from hcrmp_data.hints.config import OpenAIConfig

    with serve(lambda i, b: (200, {}, "")) as (url, _):
        dead = url  # the port is closed once the server stops
    backend = OpenAIBackend(OpenAIConfig(base_url=dead, model="m", max_retries=1, backoff_s=0.0, timeout_s=2))
    reply = backend.complete([Request("h", 0, 1, "p", random_conditions(1)[0])])[0]
    assert reply.text is None and "2 attempts" in reply.transport_error and backend.retries == 1
