"""The one controller registry: a run's flight controllers are registered in it, under every name a
RunConfig accepts, and looked up through it."""

from __future__ import annotations

import pytest

from mjlearn.controllers import registry
from mjlearn.errors import UnknownNameError
from mjlearn.experiments import flight  # noqa: F401  (importing it registers the flight builders)
from mjlearn.experiments.config import FLIGHT_CONTROLLERS


def test_every_flight_controller_a_run_accepts_has_its_builder_in_the_registry():
    assert set(registry.FLIGHT_BUILDERS) == set(FLIGHT_CONTROLLERS)
    for name in FLIGHT_CONTROLLERS:
        assert callable(registry.flight_builder(name))


def test_an_unregistered_flight_controller_is_refused_naming_the_known_ones():
    with pytest.raises(UnknownNameError, match="flight controller") as error:
        registry.flight_builder("no-such-controller")
    assert "mpc" in str(error.value)
