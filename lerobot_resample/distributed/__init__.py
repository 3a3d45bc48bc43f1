"""Scale-out on Ray: `augment`'s rollouts and `eval`'s batches on N actors, and their settings (`--ray.*`)."""
