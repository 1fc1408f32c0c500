"""Post-run safety audit of an MCAP log (`acrobot-hil audit`)."""

from acrobot_hil.audit.checks import AuditReport, Check, audit_log

__all__ = ["AuditReport", "Check", "audit_log"]
