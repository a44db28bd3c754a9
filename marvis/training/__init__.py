"""Training, evaluation and the checkpoint format."""
