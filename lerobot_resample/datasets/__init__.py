"""LeRobotDataset I/O: frames written like LeRobot's sim datasets, outputs that are never half
written (staging, locks, free space, the output rules), the crash-safe rollout journal, the demos +
recovery mix, the `resample.origin` provenance column, the Hub card and push, and LeRobot's dataset
reads made cheaper with the same tensors (`fast_reads`)."""
