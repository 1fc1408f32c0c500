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
from acrobot_hil.controller_names import CONTROLLER_NAMES


def _mpc(cfg: AcrobotConfig) -> BatchController:
    # CasADi loads only when an MPC is built: every other command, and the vcan VM's slow
    # 9p imports, never pay for its native libraries.
    from acrobot_hil.control.mpc import MpcController

    return MpcController(cfg)


def _sysid(cfg: AcrobotConfig) -> BatchController:
    # The identification experiment's excitation: an open-loop multisine, not a balance law.
    from acrobot_hil.sysid.excitation import MultisineExcitation

    return MultisineExcitation(cfg)


CONTROLLERS: dict[str, Callable[[AcrobotConfig], BatchController]] = {
    "kapitza": KapitzaController,
    "kapitza-literal": KapitzaLiteralController,
    "lqr": LqrController,
    "pfl": PflController,
    "none": ZeroController,
    "lqr-integral": LqrIntegralController,
    "mpc": _mpc,
    "sysid": _sysid,
}
CONTROLLER_KINDS: tuple[str, ...] = tuple(CONTROLLERS)
# The names are kept once, in acrobot_hil.controller_names (the config's Literal, the CLI's help):
# a controller registered here but not there, or listed there but not built here, fails at import.
if CONTROLLER_KINDS != CONTROLLER_NAMES:
    raise ImportError(f"registry builds {CONTROLLER_KINDS}, acrobot_hil.controller_names lists {CONTROLLER_NAMES}")


def make_controller(kind: str, cfg: AcrobotConfig, *, period: float | None = None) -> BatchController:
    """Build controller ``kind`` for ``cfg`` (its ``controller_model`` and gains), behind ``cfg.estimator``.

    The estimator stage is composed here, once, so that every driver (offline sim, sweeps, the bus loop) runs
    the law on the same estimate; ``estimator.kind: none`` (the default) returns the law itself. ``period``: the
    sample period (s) the controller will be called at, when it is not ``1/sim.control_rate`` (the bus loop's)."""
    # Imported here: the estimation package builds on control.batch, whose package imports this module.
    from acrobot_hil.estimation.stage import with_estimator

    try:
        factory = CONTROLLERS[kind]
    except KeyError:
        raise ValueError(f"unknown controller {kind!r}; valid kinds: {', '.join(CONTROLLERS)}") from None
    return with_estimator(factory(cfg), cfg, period)
