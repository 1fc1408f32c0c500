from __future__ import annotations

from collections.abc import Iterator

import pytest
from fwsim_rig import Rig, make_config


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.close()


@pytest.fixture
def perfect_rig() -> Iterator[Rig]:
    """A rig on the perfect twin (``emulator.twin.kind: perfect``): exact sensing, ideal motor."""
    r = Rig(make_config(emulator={"twin": {"kind": "perfect"}}))
    yield r
    r.close()
