"""Each command's work as a library function: a validated config in, a dataset, checkpoint or summary
out (`augment`, `collect`, `evaluate`, `mix`, `train_critic`). The commands in `scripts/` parse flags,
call one of these and print; tests and other programs call them directly, as
`lerobot_resample.augment(...)` and the rest (docs/python-api.md)."""
