"""Post-run safety audit of an MCAP log (`acrobot-hil audit`)."""

from acrobot_hil.audit.context import AuditReport, Check
from acrobot_hil.audit.runner import audit_log

__all__ = ["AuditReport", "Check", "audit_log"]
