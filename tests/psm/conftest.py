"""Scenes shared by the PSM tests: built once (and cached on disk by PsmScene.build)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from dem.scenes.psm import PsmParams, PsmScene


@pytest.fixture(scope="session")
def scene07() -> PsmScene:
    """The default twin: 0.7 kg parcel at x = 1.3 m, one effector parked under the film."""
    return PsmScene.build(PsmParams())


@pytest.fixture(scope="session")
def scene3kg() -> PsmScene:
    """The same with a 3 kg parcel (4.2.2, Fig. 4.7)."""
    return PsmScene.build(replace(PsmParams(), parcel_mass_kg=3.0))


def _fresh(scene: PsmScene) -> PsmScene:
    s = PsmScene(scene.params)
    s.load_state(scene.save_state())
    return s


@pytest.fixture
def fresh():
    """fresh(scene): an independent copy of a built scene (so tests do not share state)."""
    return _fresh
