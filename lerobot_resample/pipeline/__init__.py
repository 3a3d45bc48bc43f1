"""Each command's work as a library function: a validated config in, a dataset, checkpoint or summary
out (`augment`, `collect`, `mix`, `train-critic`). The commands in `scripts/` parse flags, call one
of these and print; tests and other programs call them directly."""
