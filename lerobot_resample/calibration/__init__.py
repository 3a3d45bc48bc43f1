"""Trigger points along recorded demos: each demo replayed exactly from its reset seed (its
observations checked against the recording) for the simulator's contact cue, and the trigger
threshold calibrated on them. The I/O side of `algorithm.triggers`: it reads datasets and runs envs."""
