"""Every command's settings, as draccus dataclasses with a `validate()` that refuses bad input before
any model loads (`augment`, `check-env`, `collect`, `eval`, `experiment`, `mix`, `train-critic`,
`triggers`). The engine's own settings sit with the engine (`distributed.config.RayConfig`)."""
