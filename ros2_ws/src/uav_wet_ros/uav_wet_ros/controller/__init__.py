"""The central controller's parts: the join of a world's slot records, checked against the
model."""
