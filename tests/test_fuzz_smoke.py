"""Every parser survives a few hundred fuzzed inputs (deterministic; ``make fuzz`` runs 10,000+).

Each input ends in a result that keeps the parser's promises or in a
:class:`~sonarmap.errors.SonarmapError` with a message; never another exception,
and never longer than :data:`TIME_BOUND_S`.  Inputs that hit a defect listed in
``tests/fuzz/known.py`` (reported, with an xfail regression test) pass.
"""

from __future__ import annotations

import pytest
from fuzz.known import known_defect
from fuzz.targets import TARGETS, time_limit
from hypothesis import HealthCheck, given, settings

from sonarmap.errors import SonarmapError

TIME_BOUND_S = 10.0
SMOKE_EXAMPLES = 150


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_a_fuzzed_input_ends_in_a_result_or_a_sonarmap_error(name: str) -> None:
    target = TARGETS[name]

    @settings(max_examples=SMOKE_EXAMPLES, derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(target.inputs())
    def survive(data: bytes) -> None:
        with time_limit(TIME_BOUND_S):
            try:
                target.run(data)
            except SonarmapError as err:
                assert str(err).strip(), "an error without a message"
            except Exception as err:  # a defect already reported, with an xfail regression test
                if known_defect(name, err) is None:
                    raise

    survive()
