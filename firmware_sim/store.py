"""Object values of one emulated node, typed and checked by its EDS object dictionary.

The ``canopen`` library provides the dictionary (EDS parsing, data types,
access types, limits, value encoding). This store keeps the live values and
enforces, on every SDO access, the checks a real device makes: object and
sub-index exist, access type, length, value range; object-specific rules come
from write hooks that raise ``SdoRefusedError`` with the right abort code.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from canopen import objectdictionary as odmod

from acrobot_hil.cia.sdo import SdoAbortCode

Value = int | float | str | bytes


class SdoRefusedError(Exception):
    """An access is refused with SDO abort ``code``."""

    def __init__(self, code: int) -> None:
        super().__init__(f"refused: 0x{code:08X}")
        self.code = code


ReadHook = Callable[[], Value]
WriteHook = Callable[[int, int, Value], None]  # (index, subindex, new value); raise SdoRefusedError to refuse


class ObjectStore:
    def __init__(self, od: Any) -> None:
        self.od = od
        self.values: dict[tuple[int, int], Value] = {}
        self.read_hooks: dict[tuple[int, int], ReadHook] = {}
        self.write_hooks: dict[int, WriteHook] = {}  # by index: one hook per object
        self.reset_range(0x0000, 0xFFFF)

    def variable(self, index: int, subindex: int) -> Any:
        """The ``ODVariable``; raises ``SdoRefusedError`` with the CiA 301 code when absent."""
        if index not in self.od:
            raise SdoRefusedError(SdoAbortCode.OBJECT_DOES_NOT_EXIST)
        obj = self.od[index]
        if isinstance(obj, odmod.ODVariable):
            if subindex != 0:
                raise SdoRefusedError(SdoAbortCode.SUBINDEX_DOES_NOT_EXIST)
            return obj
        if subindex not in obj:
            raise SdoRefusedError(SdoAbortCode.SUBINDEX_DOES_NOT_EXIST)
        return obj[subindex]

    def reset_range(self, lo: int, hi: int) -> None:
        """Restore every value with lo <= index <= hi to its EDS default (NMT reset)."""
        for index in self.od:
            if not lo <= index <= hi:
                continue
            obj = self.od[index]
            variables = [obj] if isinstance(obj, odmod.ODVariable) else [obj[s] for s in obj]
            for var in variables:
                default = var.value if var.value is not None else var.default
                if default is None:
                    default = "" if var.data_type == odmod.VISIBLE_STRING else 0
                self.values[(index, var.subindex)] = default

    # internal access (no access-type checks: the device itself may write read-only objects)
    def get(self, index: int, subindex: int = 0) -> Value:
        hook = self.read_hooks.get((index, subindex))
        # An object a lab's own EDS lacks reads as 0 internally (over SDO it is still "does not exist").
        return hook() if hook is not None else self.values.get((index, subindex), 0)

    def getter(self, index: int, subindex: int = 0) -> ReadHook:
        """A callable reading the object as ``get`` does, with the lookups done once (the TPDO path).
        Sees the read hook registered at the time of the call; nodes register theirs when built."""
        key = (index, subindex)
        hook = self.read_hooks.get(key)
        if hook is not None:
            return hook
        values = self.values
        return lambda: values.get(key, 0)

    def get_int(self, index: int, subindex: int = 0) -> int:
        v = self.get(index, subindex)
        return int(v) if isinstance(v, int | float) else 0

    def set(self, index: int, subindex: int, value: Value) -> None:
        self.values[(index, subindex)] = value

    # SDO access -------------------------------------------------------------------------------------------------
    def sdo_read(self, index: int, subindex: int) -> bytes:
        var = self.variable(index, subindex)
        if not var.readable:
            raise SdoRefusedError(SdoAbortCode.WRITE_ONLY)
        value = self.get(index, subindex)
        try:
            return bytes(var.encode_raw(value))
        except (ValueError, TypeError):
            raise SdoRefusedError(SdoAbortCode.GENERAL_ERROR) from None

    def sdo_write(self, index: int, subindex: int, data: bytes) -> None:
        var = self.variable(index, subindex)
        if not var.writable:
            raise SdoRefusedError(SdoAbortCode.READ_ONLY)
        if var.data_type in odmod.NUMBER_TYPES:
            need = len(var) // 8
            if len(data) != need:
                raise SdoRefusedError(SdoAbortCode.LENGTH_TOO_HIGH if len(data) > need else SdoAbortCode.LENGTH_TOO_LOW)
        try:
            value: Value = var.decode_raw(data)
        except Exception:
            raise SdoRefusedError(SdoAbortCode.LENGTH_MISMATCH) from None
        self.write_value(index, subindex, value, var)

    def write_value(self, index: int, subindex: int, value: Value, var: Any = None) -> None:
        """Range check, object hook, store (the path of SDO and RPDO writes alike)."""
        if var is None:
            var = self.variable(index, subindex)
        if isinstance(value, int | float):
            if var.min is not None and value < var.min:
                raise SdoRefusedError(SdoAbortCode.VALUE_TOO_LOW)
            if var.max is not None and value > var.max:
                raise SdoRefusedError(SdoAbortCode.VALUE_TOO_HIGH)
        hook = self.write_hooks.get(index)
        if hook is not None:
            hook(index, subindex, value)  # may raise SdoRefusedError
        self.values[(index, subindex)] = value
