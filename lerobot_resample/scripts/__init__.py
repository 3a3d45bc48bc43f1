"""The `lerobot-resample` commands: thin draccus wrappers over the library, one module each."""
