from lerobot_resample.algorithm.sources import failure_sources, probe_seeds


def test_failure_sources_are_the_failed_probe_seeds_in_probe_order_and_differ_from_uniform():
    seeds = probe_seeds(100_000, 8)
    assert seeds == list(range(100_000, 100_008))
    succeeded = {100_000, 100_002, 100_003, 100_006}
    outcomes = [(s, s in succeeded) for s in seeds]
    sources = failure_sources(outcomes, 3)
    assert sources == (100_001, 100_004, 100_005)
    assert sources != tuple(seeds[:3])  # what --source=all would run
    assert failure_sources(outcomes, 3) == sources  # the same probe, the same sources
    assert failure_sources(outcomes, 10) == (100_001, 100_004, 100_005, 100_007)  # all there are


def test_failure_sources_of_a_base_that_never_fails_or_always_fails():
    seeds = probe_seeds(7, 4)
    assert failure_sources([(s, True) for s in seeds], 2) == ()
    # Negative control: where every probe fails, the sources are the uniform range itself.
    assert failure_sources([(s, False) for s in seeds], 2) == (7, 8)
