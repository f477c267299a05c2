"""Applications: the workflows behind the commands, batches, simulated lives."""
