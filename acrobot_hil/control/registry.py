"""Controller construction by name: the one place that maps ``controller.kind`` to a class."""

from __future__ import annotations

from collections.abc import Callable

from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.control.batch import BatchController
from acrobot_hil.control.dither import with_dither
from acrobot_hil.control.kapitza import KapitzaController, KapitzaLiteralController
from acrobot_hil.control.lqr import LqrController
from acrobot_hil.control.lqr_integral import LqrIntegralController
from acrobot_hil.control.pfl import PflController
from acrobot_hil.control.zero import ZeroController
from acrobot_hil.controller_names import CANONICAL_NAMES, CONTROLLER_NAMES, canonical_name


def _mpc(cfg: AcrobotConfig) -> BatchController:
    # CasADi loads only when an MPC is built: every other command, and the vcan VM's slow
    # 9p imports, never pay for its native libraries.
    from acrobot_hil.control.mpc import MpcController

    return MpcController(cfg)


def _sysid(cfg: AcrobotConfig) -> BatchController:
    # The identification experiment's excitation: an open-loop multisine, not a balance law.
    from acrobot_hil.sysid.excitation import MultisineExcitation

    return MultisineExcitation(cfg)


def _adaptive(cfg: AcrobotConfig) -> BatchController:
    # The online re-identifying LQR (docs/adaptive.md), loaded like the MPC only when it is built.
    from acrobot_hil.control.adaptive import AdaptiveLqrController

    return AdaptiveLqrController(cfg, cfg.controller.adaptive)


CONTROLLERS: dict[str, Callable[[AcrobotConfig], BatchController]] = {
    "com-pendulum": KapitzaController,
    "com-pendulum-literal": KapitzaLiteralController,
    "lqr": LqrController,
    "pfl": PflController,
    "none": ZeroController,
    "lqr-integral": LqrIntegralController,
    "mpc": _mpc,
    "sysid": _sysid,
    "adaptive-lqr": _adaptive,
}
CONTROLLER_KINDS: tuple[str, ...] = CONTROLLER_NAMES
"""Every name ``make_controller`` accepts: the canonical names of ``CONTROLLERS`` and their aliases."""
# The names are kept once, in acrobot_hil.controller_names (the config's Literal, the CLI's help):
# a controller registered here but not there, or listed there but not built here, fails at import.
if tuple(CONTROLLERS) != CANONICAL_NAMES:
    raise ImportError(f"registry builds {tuple(CONTROLLERS)}, acrobot_hil.controller_names lists {CANONICAL_NAMES}")


def make_controller(kind: str, cfg: AcrobotConfig, *, period: float | None = None) -> BatchController:
    """Build controller ``kind`` for ``cfg`` (its ``controller_model`` and gains), behind ``cfg.estimator``.

    ``kind``: a name of ``acrobot_hil.controller_names`` or an alias, which builds the same law.

    The estimator stage is composed here, once, so that every driver (offline sim, sweeps, the bus loop) runs
    the law on the same estimate; ``estimator.kind: none`` (the default) returns the law itself. ``period``: the
    sample period (s) the controller will be called at, when it is not ``1/sim.control_rate`` (the bus loop's)."""
    # Imported here: the estimation package builds on control.batch, whose package imports this module.
    from acrobot_hil.estimation.stage import with_estimator

    try:
        factory = CONTROLLERS[canonical_name(kind)]
    except KeyError:
        raise ValueError(f"unknown controller {kind!r}; valid kinds: {', '.join(CONTROLLER_KINDS)}") from None
    law = factory(cfg)
    if kind != canonical_name(kind):
        # The same law; it answers to the name it was asked for, so a run's tables and logs say what its config says.
        law.name = kind
    # The dither sits under the estimator, so the filter predicts with the torque actually commanded.
    return with_estimator(with_dither(law, cfg, period), cfg, period)
