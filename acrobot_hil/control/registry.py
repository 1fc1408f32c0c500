"""Controller construction by name: the one place that maps ``controller.kind`` to a class."""

from __future__ import annotations

from collections.abc import Callable

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.batch import BatchController
from acrobot_hil.control.kapitza import KapitzaController, KapitzaLiteralController
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.control.lqr_integral import LqrIntegralController
from acrobot_hil.control.pfl import PflController
from acrobot_hil.control.zero import ZeroController


def _mpc(cfg: AcrobotConfig) -> BatchController:
    # CasADi loads only when an MPC is built: every other command, and the vcan VM's slow
    # 9p imports, never pay for its native libraries.
    from acrobot_hil.control.mpc import MpcController

    return MpcController(cfg)


CONTROLLERS: dict[str, Callable[[AcrobotConfig], BatchController]] = {
    "kapitza": KapitzaController,
    "kapitza-literal": KapitzaLiteralController,
    "lqr": LqrController,
    "pfl": PflController,
    "none": ZeroController,
    "lqr-integral": LqrIntegralController,
    "mpc": _mpc,
}
CONTROLLER_KINDS: tuple[str, ...] = tuple(CONTROLLERS)


def make_controller(kind: str, cfg: AcrobotConfig) -> BatchController:
    """Build controller ``kind`` for ``cfg`` (its ``controller_model`` and gains)."""
    try:
        factory = CONTROLLERS[kind]
    except KeyError:
        raise ValueError(f"unknown controller {kind!r}; valid kinds: {', '.join(CONTROLLERS)}") from None
    return factory(cfg)
