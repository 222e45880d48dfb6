"""Shared fixtures: the registered robot names (robots are compiled once per process, cached)."""

from __future__ import annotations

import pytest

from adamorph.robots.registry import get_robot, load_registry

ROBOT_NAMES = sorted(load_registry())


@pytest.fixture(params=ROBOT_NAMES)
def robot(request):
    return get_robot(request.param)
