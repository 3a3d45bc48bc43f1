"""RESample's core: the exploration loop (paper Alg. 1), candidate branches from one snapshot,
coverage scoring and selection (eqs. 4-6), interaction triggers, and the policy as a branchable
controller. Pure of file I/O: `pipeline/` loads the models and writes the datasets, `calibration/`
replays the demos."""
