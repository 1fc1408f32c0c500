"""The built-in emulator, handed to the service from the top (``run`` and the tests that run the service).

The controller package's runtime never names ``firmware_sim``: it takes an emulator factory
(``runtime.service.EmulatorFactory``), and this module, above both, supplies the real one.
"""

from __future__ import annotations

from acrobot_hil.bus import Transport
from acrobot_hil.config.models import AcrobotConfig
from acrobot_hil.runtime.service import EmulatorLike, TruthCallback

__all__ = ["builtin_emulator"]


def builtin_emulator(cfg: AcrobotConfig, transport: Transport, on_truth: TruthCallback) -> EmulatorLike:
    """The emulator of an in-process run. Ground truth comes through the callback, not as frames:
    three frames fewer per cycle on a bus that deep-copies every frame for every receiver."""
    from firmware_sim import Emulator  # imported on use: the plant lives outside the controller package

    emu_cfg = cfg.model_copy(update={"emulator": cfg.emulator.model_copy(update={"truth_frames": False})})
    emulator: EmulatorLike = Emulator(emu_cfg, transport, on_truth=on_truth)
    return emulator
