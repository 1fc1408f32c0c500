"""CANopen codec (CiA 301 / CiA 402) shared by the controller side and the emulator.

Pure CiA 301 (COB-IDs, NMT, heartbeat, SYNC, SDO, PDO, EMCY) and CiA 402
definitions; no threads and no I/O except ``SdoClient`` (blocking, for
configuration only). Object dictionaries come from EDS files via the
``canopen`` library (``load_od``); the shipped device descriptions are
``eds/drive.eds`` and ``eds/encoder.eds`` beside this file, read by both ends
(a lab replaces them with its devices' EDS through ``bus.drive_eds`` /
``bus.encoder_eds``).

The package is called ``cia`` rather than ``canopen`` so that it never shadows
the ``canopen`` distribution, which ``od.py`` imports.
"""

from acrobot_hil.cia import cia402, sdo
from acrobot_hil.cia.cia402 import (
    CONTROLWORD,
    AbortConnectionOption,
    Command,
    Mode,
    Obj,
    QuickStopOption,
    State,
    apply_command,
    decode_controlword,
    decode_statusword,
)
from acrobot_hil.cia.cob import (
    NMT_COB_ID,
    SYNC_COB_ID,
    TRUTH_COB_ID_BASE,
    Function,
    classify,
    cob_id,
    rpdo_cob_id,
    tpdo_cob_id,
)
from acrobot_hil.cia.emcy import Emcy, EmcyCode, decode_emcy, emcy_message, emcy_name
from acrobot_hil.cia.nmt import (
    NmtCommand,
    NmtState,
    bootup_message,
    decode_heartbeat,
    decode_heartbeat_consumer_entry,
    decode_nmt,
    heartbeat_consumer_entry,
    heartbeat_message,
    nmt_message,
)
from acrobot_hil.cia.od import OdError, find_variable, load_od, pdo_entry
from acrobot_hil.cia.pdo import (
    COB_ID_INVALID,
    DataType,
    PdoEntry,
    PdoMap,
    decode_mapping_value,
    mapping_value,
    parse_entry_spec,
)
from acrobot_hil.cia.scaling import DeviceUnits
from acrobot_hil.cia.sdo import SdoAbortCode, SdoError
from acrobot_hil.cia.sdo_client import SdoClient
from acrobot_hil.cia.sync import SyncCounter, decode_sync, sync_message

__all__ = [
    "COB_ID_INVALID",
    "CONTROLWORD",
    "NMT_COB_ID",
    "SYNC_COB_ID",
    "TRUTH_COB_ID_BASE",
    "AbortConnectionOption",
    "Command",
    "DataType",
    "DeviceUnits",
    "Emcy",
    "EmcyCode",
    "Function",
    "Mode",
    "NmtCommand",
    "NmtState",
    "Obj",
    "OdError",
    "PdoEntry",
    "PdoMap",
    "QuickStopOption",
    "SdoAbortCode",
    "SdoClient",
    "SdoError",
    "State",
    "SyncCounter",
    "apply_command",
    "bootup_message",
    "cia402",
    "classify",
    "cob_id",
    "decode_controlword",
    "decode_emcy",
    "decode_heartbeat",
    "decode_heartbeat_consumer_entry",
    "decode_mapping_value",
    "decode_nmt",
    "decode_statusword",
    "decode_sync",
    "emcy_message",
    "emcy_name",
    "find_variable",
    "heartbeat_consumer_entry",
    "heartbeat_message",
    "load_od",
    "mapping_value",
    "nmt_message",
    "parse_entry_spec",
    "pdo_entry",
    "rpdo_cob_id",
    "sdo",
    "sync_message",
    "tpdo_cob_id",
]
