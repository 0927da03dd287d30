"""The Cassie model: MJCF, builder, names and indices."""
