"""Object dictionaries from EDS files, through the ``canopen`` library's EDS parser."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import canopen
from canopen import objectdictionary as odmod

from acrobot_hil.cia.pdo import DataType, PdoEntry


class OdError(Exception):
    """An EDS could not be loaded or lacks an object; one-line ``str()``."""


def load_od(path: str | Path, node_id: int | None = None) -> Any:
    """Parse an EDS into a ``canopen.ObjectDictionary`` (``$NODEID`` resolved when ``node_id`` is given)."""
    path = Path(path)
    if not path.is_file():
        raise OdError(f"{path}: no such EDS file")
    try:
        return canopen.import_od(str(path), node_id)
    except Exception as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise OdError(f"{path}: cannot parse EDS: {first}") from None


def find_variable(od: Any, index: int, subindex: int) -> Any:
    """The ``ODVariable`` at (index, subindex), or ``None`` when the OD has no such entry."""
    if index not in od:
        return None
    obj = od[index]
    if isinstance(obj, odmod.ODVariable):
        return obj if subindex == 0 else None
    try:
        return obj[subindex]
    except (KeyError, IndexError):
        return None


def pdo_entry(od: Any, index: int, subindex: int) -> PdoEntry:
    """A ``PdoEntry`` typed from the OD; raises ``OdError`` if missing, unmappable or of a non-PDO type."""
    var = find_variable(od, index, subindex)
    if var is None:
        raise OdError(f"object 0x{index:04X}:{subindex:02X} is not in the object dictionary")
    if not var.pdo_mappable:
        raise OdError(f"object 0x{index:04X}:{subindex:02X} ({var.name}) is not PDO-mappable")
    try:
        dtype = DataType(var.data_type)
    except ValueError:
        raise OdError(
            f"object 0x{index:04X}:{subindex:02X} has data type {var.data_type} not usable in a PDO"
        ) from None
    return PdoEntry(index, subindex, dtype)
