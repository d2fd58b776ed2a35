"""Query glosses: the condition vocabulary of the hint pipeline restated in a driver's words, for BM25.

The hint pipeline's queries (``hcrmp_data.hints.conditions.describe``) and the structured
``key=value`` conditions speak in codes ("Traffic density high", "Visible agents: front critical,
rear-left near", "ego stopped or crawling"), while the passages speak of situations ("heavy
traffic", "following too closely", "a car in your blind spot"). ``gloss_query`` appends, for every
code it recognises, a short plain-language gloss, so that the lexical half of the fused ranking can
match the words the passages use. The glosses are a small hand-written domain thesaurus over the
finite ``describe()`` vocabulary (density, ego speed, lane end, parked cars, the nine agent
directions x three threat levels); they say what a code means, never which passage answers it.

Only BM25 reads the glossed text: appended to the MiniLM query the glosses pull the vector away from
the situation as a whole (measured on the dev split; docs/kb.md), so the dense half embeds the plain
normalised query. The text given here is already normalised (``build.normalise_query``: speed figures
dropped, ``_`` and ``=`` as spaces).
"""

from __future__ import annotations

import re

GLOSSES_REVISION = "describe-glosses-v1"  # bump when a gloss or pattern changes (recorded in the KB spec)

# (pattern on the lowercased query, gloss); patterns match describe() output and key=value conditions
PHRASES: tuple[tuple[str, str], ...] = (
    (r"\bdensity (?:is )?high\b", "heavy traffic, many cars close by"),
    (r"\bdensity (?:is )?medium\b", "moderate traffic"),
    (r"\bdensity (?:is )?low\b", "light traffic, no one close by"),
    (r"\bego stopped or crawling\b", "stuck in a slow queue, stop-and-go traffic"),
    (r"\bego slow\b", "driving slowly"),
    (r"\bego at or above the limit\b", "driving too fast, at or over the speed limit"),
    (r"\bego near the limit\b", "driving fast, close to the speed limit"),
    (r"\blane ends within \d+ m, merge now\b", "my lane is about to end and I must find a gap and merge now"),
    (r"\blane ends within 200 m\b", "my lane ends ahead and I need to merge into the main road soon"),
    (r"\bseveral parked cars near the path\b", "parked cars line the street and can hide people stepping out"),
    (r"\ba parked car near the path\b", "a parked car can hide someone stepping out"),
    (r"\bvisible agents: none\b", "no one close by"),
)

# describe() names an agent by its direction around the ego and a threat level
DIRECTIONS: dict[str, str] = {
    "front": "the vehicle ahead in my lane",
    "front-left": "a vehicle ahead in the lane to my left",
    "front-right": "a vehicle ahead in the lane to my right",
    "left": "a vehicle alongside me in the lane to my left",
    "right": "a vehicle alongside me in the lane to my right",
    "rear-left": "a vehicle coming up behind in the lane to my left, in my blind spot",
    "rear-right": "a vehicle behind in the lane to my right, in my blind spot",
    "rear": "the vehicle behind me in my lane",
    "pedestrian": "a pedestrian",
}
THREATS: dict[str, str] = {"present": "is there", "near": "is close", "critical": "is dangerously close"}
# where "<direction> <threat>" has a more specific everyday meaning than the two words joined
SPECIAL: dict[tuple[str, str], str] = {
    ("front", "critical"): "the vehicle ahead is dangerously close and I am following too closely; it may brake",
    ("rear", "critical"): "the vehicle behind is tailgating me, too close if I brake hard",
    ("pedestrian", "critical"): "a pedestrian is stepping into the road right in front of me",
    ("pedestrian", "near"): "a pedestrian close to the road may step out",
}
_PHRASES = tuple((re.compile(pattern), gloss) for pattern, gloss in PHRASES)
_AGENT = re.compile(
    r"\b(front-left|front-right|rear-left|rear-right|front|rear|left|right|pedestrian) (present|near|critical)\b"
)


def gloss_query(text: str) -> str:
    """``text`` followed by the glosses of the codes it contains, in a fixed order; unchanged if none.

    >>> gloss_query("Traffic density low. Visible agents: rear near.")[48:]
    'light traffic, no one close by; the vehicle behind me in my lane is close.'
    """
    low = text.lower()
    glosses = [gloss for pattern, gloss in _PHRASES if pattern.search(low)]
    for direction, threat in _AGENT.findall(low):
        glosses.append(SPECIAL.get((direction, threat), f"{DIRECTIONS[direction]} {THREATS[threat]}"))
    if not glosses:
        return text
    return f"{text} {'; '.join(glosses)}."
