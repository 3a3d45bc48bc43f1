"""The `lerobot-resample` commands: entry points that parse draccus flags, call one library function
(`pipeline/`, `evaluation/`, `branching.exactness`, `experiment/`) and print its summary."""
