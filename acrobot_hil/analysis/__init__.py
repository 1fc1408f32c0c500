"""Post-run analysis of MCAP logs: section III of the paper (Kapitza effective potential)."""
