"""llm-reward's reflection step through the backend: the surrogate's rule, a real HTTP server's answer,
and the fallback to the rule on a bad or missing reply."""

from __future__ import annotations

import json
from typing import Any

import pytest

from hcrmp_data.hints.backends.localserver import completion, serve
from hcrmp_data.hints.config import HintsConfig, OpenAIConfig
from hcrmp_data.hints.reflection import backend_of, parse_factors, reflect, rule_factors

OUTCOMES = {"collision": 2, "off_road": 1, "success": 1, "timeout": 0}
WEIGHTS = {"safety": 0.5, "efficiency": 0.3, "comfort": 0.2}


def test_surrogate_answers_with_its_rule() -> None:
    answer = reflect(HintsConfig(), OUTCOMES, WEIGHTS, 1)
    assert answer.status == "ok" and answer.backend == "surrogate"
    assert answer.factors == rule_factors(OUTCOMES) == {"safety": 1.75, "efficiency": 1.0, "comfort": 1.0}
    assert json.loads(answer.reply) == answer.factors
    assert "collision 2" in answer.prompt and "safety 0.500" in answer.prompt


def test_standing_ends_count_against_efficiency_as_timeouts_do() -> None:
    assert rule_factors({"success": 2, "timeout": 1, "stuck": 1}) == {"safety": 1.0, "efficiency": 1.5, "comfort": 1.0}


@pytest.mark.parametrize(("text", "expected"), [
    ('{"safety": 2, "efficiency": 0.5, "comfort": 1}', {"safety": 2.0, "efficiency": 0.5, "comfort": 1.0}),
    ('Sure:\n```json\n{"safety": 1.5, "efficiency": 1, "comfort": 0.8}\n```', {"safety": 1.5, "efficiency": 1.0,
                                                                             "comfort": 0.8}),
    ('{"safety": 9, "efficiency": 1, "comfort": 1}', None),  # outside [0.25, 4]
    ('{"safety": 1, "efficiency": 1}', None),
    ('{"safety": true, "efficiency": 1, "comfort": 1}', None),
    ("no json here", None),
    (None, None),
])
def test_parse_factors(text: str | None, expected: dict[str, float] | None) -> None:
    assert parse_factors(text) == expected


def _openai(url: str) -> HintsConfig:
    return HintsConfig(backend="openai", samples=1, openai=OpenAIConfig(base_url=url, model="local", max_retries=0,
                                                                       backoff_s=0.0, timeout_s=5.0))


def test_openai_backend_is_asked_over_http_and_its_factors_are_used() -> None:
    def respond(index: int, body: dict[str, Any]) -> tuple[int, dict[str, str], str]:
        return 200, {}, completion('{"safety": 3.0, "efficiency": 0.5, "comfort": 1.0}')

    with serve(respond) as (url, received):
        answer = reflect(_openai(url), OUTCOMES, WEIGHTS, 2)
    assert answer.status == "ok" and answer.factors == {"safety": 3.0, "efficiency": 0.5, "comfort": 1.0}
    assert len(received) == 1
    sent = received[0]["body"]["messages"][-1]["content"]
    assert sent == answer.prompt and "round 2" in sent


def test_a_bad_or_missing_reply_falls_back_to_the_rule() -> None:
    def nonsense(index: int, body: dict[str, Any]) -> tuple[int, dict[str, str], str]:
        return 200, {}, completion("I would weigh safety more.")

    with serve(nonsense) as (url, _):
        answer = reflect(_openai(url), OUTCOMES, WEIGHTS, 1)
    assert answer.status == "invalid->rule" and answer.factors == rule_factors(OUTCOMES)
    assert answer.reply == "I would weigh safety more."

    def failing(index: int, body: dict[str, Any]) -> tuple[int, dict[str, str], str]:
        return 500, {}, "boom"

    with serve(failing) as (url, _):
        answer = reflect(_openai(url), OUTCOMES, WEIGHTS, 1)
    assert answer.status == "transport_error->rule" and answer.factors == rule_factors(OUTCOMES)


def test_backend_of_reads_a_hints_artifacts_recorded_config() -> None:
    config = _openai("http://127.0.0.1:9/v1")
    back = backend_of(config.identity())
    assert back.backend == "openai" and back.openai.base_url == "http://127.0.0.1:9/v1"
    assert backend_of(HintsConfig().identity()).backend == "surrogate"
