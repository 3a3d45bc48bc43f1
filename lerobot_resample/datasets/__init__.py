"""LeRobotDataset I/O: frames written like LeRobot's sim datasets, outputs that are never half
written, the crash-safe rollout journal, and the demos + recovery mix."""
