from __future__ import annotations

from collections.abc import Iterator

import pytest
from fwsim_rig import Rig


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.close()
