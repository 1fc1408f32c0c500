"""The one closed-loop core: plant step, measurement pipeline, actuation pipeline (scalar or batch via ``xp``)."""
