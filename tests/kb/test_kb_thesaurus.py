"""Query glosses (hcrmp_data.kb.thesaurus): known answers, coverage of describe()'s vocabulary, BM25 only."""

from __future__ import annotations

import itertools

from hcrmp_data.kb.build import normalise_query
from hcrmp_data.kb.thesaurus import DIRECTIONS, GLOSSES_REVISION, THREATS, gloss_query

RENDERED = (
    "Scenario: two-lane one-way road with a slow vehicle ahead that must be overtaken. Traffic density high. "
    "80 km/h limit; ego slow in the rightmost lane; no parked cars ahead. "
    "Visible agents: front critical, rear-left near."
)


def test_known_answer_on_a_rendered_condition() -> None:
    text = normalise_query(RENDERED)
    assert gloss_query(text) == (
        f"{text} heavy traffic, many cars close by; driving slowly; the vehicle ahead is dangerously close and I "
        "am following too closely; it may brake; a vehicle coming up behind in the lane to my left, in my blind "
        "spot is close."
    )


def test_structured_conditions_and_plain_text() -> None:
    assert gloss_query(normalise_query("scenario=merging; density=low")) == (
        "scenario merging; density low light traffic, no one close by."
    )
    natural = "A pedestrian just stepped out from behind a parked van right in front of me."
    assert gloss_query(natural) == natural  # no condition code: unchanged
    assert gloss_query("") == ""


def test_every_agent_code_of_describe_is_glossed() -> None:
    for direction, threat in itertools.product(DIRECTIONS, THREATS):
        text = f"Visible agents: {direction} {threat}."
        glossed = gloss_query(text)
        assert glossed != text and glossed.startswith(text), (direction, threat)
    # a compound direction is one agent, not also its "left"/"right" half
    assert gloss_query("Visible agents: front-left near.").count("a vehicle") == 1


def test_glosses_are_deterministic_and_versioned() -> None:
    text = normalise_query(RENDERED)
    assert gloss_query(text) == gloss_query(text)
    assert GLOSSES_REVISION.startswith("describe-glosses-v")
