"""CAN captures in and out: /can/frames of a log as candump, ASC, BLF, TRC or CSV (python-can's writers),
and a capture (python-can's readers) decoded back into the topics `acrobot-hil run` writes.

Imported only by `acrobot-hil log export|import`: it loads python-can, numpy and the recorder.
"""

from acrobot_hil.capture.export import ExportResult, export_log
from acrobot_hil.capture.formats import FORMATS, CaptureError, CaptureFormat, format_for
from acrobot_hil.capture.frames import LogFrame, frames_from_log
from acrobot_hil.capture.importer import ImportResult, import_capture

__all__ = [
    "FORMATS",
    "CaptureError",
    "CaptureFormat",
    "ExportResult",
    "ImportResult",
    "LogFrame",
    "export_log",
    "format_for",
    "frames_from_log",
    "import_capture",
]
