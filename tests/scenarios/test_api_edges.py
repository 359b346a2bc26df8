"""Bad input at the scenario API edges raises ScenarioError naming the parameter, before allocating."""

import pytest

import scenarios
from scenarios.errors import ScenarioError, require_array_finite, require_finite, require_positive
from scenarios.kinematics import MAX_STEPS, time_base


def test_huge_rate_is_refused_before_allocating():
    with pytest.raises(ScenarioError, match=r"rate_hz = 1000000000000.0 Hz with duration = .* MAX_STEPS = 10000000"):
        scenarios.get("platoon", rate_hz=1e12)


def test_huge_duration_is_refused_before_allocating():
    with pytest.raises(ScenarioError, match="duration"):
        time_base(200.0, 1e300)
    assert len(time_base(1000.0, (MAX_STEPS - 1) / 1000.0 / 100)) > 1


@pytest.mark.parametrize("value", ["200", b"200", True, 200 + 0j, None])
def test_rate_must_be_a_real_number(value):
    with pytest.raises(ScenarioError, match="rate_hz must be"):
        scenarios.get("platoon", rate_hz=value)


@pytest.mark.parametrize("helper", [require_positive, require_finite])
def test_scalar_helpers_refuse_strings_and_bools(helper):
    for value in ("1.5", True, 1j):
        with pytest.raises(ScenarioError, match="x must be a real number"):
            helper("x", value)


def test_array_helper_refuses_strings_complex_ragged():
    for value in ("1, 2", [1 + 1j], [[1.0], [1.0, 2.0]], [None]):
        with pytest.raises(ScenarioError, match="^x must"):
            require_array_finite("x", value)
