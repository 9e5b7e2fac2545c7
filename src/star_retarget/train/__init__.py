"""Training: the shape-encoder pretraining of Decision 9."""
