"""Every scoring mode on the same recorded triggers: does each objective move the choice?

    .venv/bin/python benchmarks/selection_modes.py --recovery-root <augment output>

`augment` stores the (K, H) coverage of every scored trigger in `meta/resample_augment.json`.
This replays each `--score` mode on those triggers (`algorithm.scoring.selection_diagnostics`)
and prints, per mode, how often the top-ranked candidate is not the one that recovers most
(argmax mean c over the recovery segment) and not the one that deviates most (argmin mean c over
the exploratory segment), with the selected candidates' mean c on both segments next to the mean
over all K. A mode in which both shares are well above 0 uses both objectives.
"""

import argparse
import json
from pathlib import Path

from lerobot_resample.algorithm.scoring import SCORE_MODES, coverage_traces, selection_diagnostics
from lerobot_resample.datasets.outputs import AUGMENT_SIDECAR


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recovery-root", type=Path, required=True)
    args = parser.parse_args()
    record = json.loads((args.recovery_root / "meta" / AUGMENT_SIDECAR).read_text())
    traces = coverage_traces(record["scored_triggers"])
    h_e = record["config"]["exploratory_steps"]
    k, h = traces[0].shape
    print(f"{len(traces)} scored triggers (K={k}, H={h}, H_e={h_e}) from {args.recovery_root}")
    print(
        "| mode | top != argmax recovery | top != argmax deviation | c_e selected / all | c_r selected / all |"
    )
    print("|---|---|---|---|---|")
    for mode in SCORE_MODES:
        d = selection_diagnostics(traces, h_e, mode)
        print(
            f"| {mode} | {d['not_argmax_recovery']:.0%} | {d['not_argmax_deviation']:.0%} | "
            f"{d['selected_c_exploratory']:.3f} / {d['all_c_exploratory']:.3f} | "
            f"{d['selected_c_recovery']:.3f} / {d['all_c_recovery']:.3f} |"
        )


if __name__ == "__main__":
    main()
