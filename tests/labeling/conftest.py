"""Small synthetic recordings shared by the labeling tests."""

from __future__ import annotations

import pytest

from gazeassist.labeling.synthetic import make_synthetic


@pytest.fixture(scope="session")
def synth_clean():
    """8 trajectories, no offset: every labeler should be (nearly) perfect."""
    return make_synthetic(n_trajectories=8, n_samples=400, offset_deg=0.0, seed=3)


@pytest.fixture(scope="session")
def synth_offset():
    """12 trajectories with a 20° gaze offset: position-only fails, the chain does not."""
    return make_synthetic(n_trajectories=12, n_samples=600, offset_deg=20.0, seed=4)
