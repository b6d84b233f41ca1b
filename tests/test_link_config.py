"""The ``[link]`` section: lockstep stays the default; the delay-tolerant coupling's sizing per
site; bad input is a clear error."""

import pytest
from pydantic import ValidationError

from rths_core.config import Config


def test_lockstep_is_the_default():
    c = Config()
    assert c.link.coupling == "lockstep" and c.link.compensation == "stiffness"
    assert c.link.site("actuator") == c.link.default


def test_delay_tolerant_sizing_per_site():
    c = Config.model_validate({"link": {
        "coupling": "delay_tolerant",
        "default": {"forward_ms": 5.0, "playout_ms": 2.0},
        "sites": {"table": {"forward_ms": 25.0, "playout_ms": 10.0, "max_age_ms": 120.0}}}})
    dt = c.run.dt_s
    act, tab = c.link.site("actuator"), c.link.site("table")
    assert act.ahead_steps(dt) == 4 and tab.ahead_steps(dt) == 18  # ceil((d + P) / dt)
    assert act.max_age_steps(dt) == 9 + 20  # 3 d + P, + 20 steps
    assert tab.max_age_steps(dt) == 60


@pytest.mark.parametrize("link, match", [
    ({"sites": {"nope": {}}}, "link.sites: nope is not a site of the test"),
    ({"coupling": "delay_tolerant", "default": {"forward_ms": 25.0, "playout_ms": 10.0,
                                                "max_age_ms": 20.0}},
     "max_age_ms of site 'actuator' is shorter than its forward_ms \\+ playout_ms"),
    ({"coupling": "delay_tolerant"}, "playout_ms of site 'actuator' is 0 ms, less than one "
                                     "step"),
    ({"coupling": "async"}, "coupling"),
    ({"compensation": "magic"}, "compensation"),
    ({"default": {"playout_ms": -1.0}}, "playout_ms"),
])
def test_bad_link_sections_are_clear_errors(link, match):
    with pytest.raises(ValidationError, match=match):
        Config.model_validate({"link": link})
