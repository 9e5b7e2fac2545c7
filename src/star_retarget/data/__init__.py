"""Data for training: the procedural shape set of Decision 9."""
