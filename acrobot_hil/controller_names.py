"""The one list of controller names (``controller.kind``, ``--controller``).

A module of its own, with no imports beyond ``typing``, for two reasons: the config model
(``config/models.py``) needs the names, and ``acrobot_hil.control`` imports the config model,
so the list cannot live in that package without a circular import; and `acrobot-hil --help`
lists the names without paying for numpy and scipy, which importing ``acrobot_hil.control``
does. The registry (``control/registry.py``) asserts at import that it builds exactly these,
the config model's ``kind`` is this ``Literal``, and the command line's help and checks use
``CONTROLLER_NAMES``; ``tests/cli/test_controller_names.py`` fails when one drifts.
"""

from __future__ import annotations

from typing import Final, Literal, get_args

ControllerKind = Literal["kapitza", "kapitza-literal", "lqr", "pfl", "none", "lqr-integral", "mpc", "sysid"]

CONTROLLER_NAMES: Final[tuple[str, ...]] = get_args(ControllerKind)
