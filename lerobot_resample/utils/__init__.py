"""Helpers every layer uses: atomic file writes, output locks, phase timers, checkpoint paths and
`--<name>.path` flags, names and folders checked before they become paths (repo ids, Hub ids,
symlinks), and the trust checks of inputs (a checkpoint's config and processor files, a dataset's
files, devices) that run before anything of them is loaded, and console scripts forked from a warm
interpreter (`launcher`), which experiment stages and the tests run commands through."""
