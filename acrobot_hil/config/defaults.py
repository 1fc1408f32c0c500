"""Which config a command uses when none is given: ``configs/paper.yaml`` here, else the packaged copy.

``acrobot_hil/config/paper.yaml`` ships as package data so that a command run from any folder
gets the paper's section IV set-up instead of silently falling back to the model defaults (an
upright start at zero torque, trivially "converged"). It is a byte-identical copy of
``configs/paper.yaml`` (tests/cli/test_default_config.py fails if they drift): a plain file
works in every checkout (no symlink support needed) and in every wheel or sdist.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

LOCAL_DEFAULT = Path("configs/paper.yaml")
PACKAGED_NAME = "paper.yaml"


@dataclass(frozen=True, slots=True)
class ConfigSource:
    """The file a command loads its config from, and why that one."""

    path: Path
    origin: str  # "given", "local default" or "packaged default"

    def line(self) -> str:
        """One line naming the file, for the command's stderr."""
        if self.origin == "given":
            return f"config: {self.path}"
        if self.origin == "local default":
            return f"config: {self.path} (default: found in this folder)"
        return f"config: {self.path} (packaged default: no {LOCAL_DEFAULT} in this folder)"


def packaged_default() -> Path:
    """The packaged paper.yaml (a real file: the package is installed from a wheel or in place)."""
    return Path(str(resources.files("acrobot_hil.config").joinpath(PACKAGED_NAME)))


def default_config_source(given: str | Path | None = None, cwd: Path | None = None) -> ConfigSource:
    """``given`` if set; else ``configs/paper.yaml`` under ``cwd`` (default: the working folder); else the package's."""
    if given is not None:
        return ConfigSource(Path(given), "given")
    local = LOCAL_DEFAULT if cwd is None else cwd / LOCAL_DEFAULT
    if local.is_file():
        return ConfigSource(local, "local default")
    return ConfigSource(packaged_default(), "packaged default")
