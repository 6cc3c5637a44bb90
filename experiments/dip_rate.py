"""How often a learned policy dips: dip events per million frames, over seeds' training evaluations.

    python experiments/dip_rate.py "label=outputs/<run>/seed_*" [...] [--ratio 0.8] [--learned 0.9] [--metric eval/success]

For each seed, from its first training evaluation at ``--learned`` or more on, a dip event is a run of
consecutive evaluations below ``--ratio`` of the seed's best. The rate is the events over the frames
after learning, summed over the seeds of a label. If dips come at a constant rate r, a last quarter of
L frames holds with probability about exp(-r L): the number printed for each label's mean last quarter.
``--metric eval/select_candidate``: the same count for the learner's own policy in a run with
``run.select_episodes`` (its success on the paired test's fresh scenarios), where ``eval/success`` is the kept one's.
"""

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from formation.evaluation.curves import read_scalar, seed_groups  # noqa: E402
from formation.runs.provenance import table_header  # noqa: E402


def dip_events(frames: list[float], success: list[float], ratio: float, learned: float) -> tuple[list[float], float]:
    """``(frames at which each dip event starts, frames observed after learning)`` of one seed."""
    best = max(success)
    start = next((i for i, v in enumerate(success) if v >= learned), None)
    if start is None:
        return [], 0.0
    events, inside = [], False
    for f, v in zip(frames[start:], success[start:]):
        low = v < ratio * best
        if low and not inside:
            events.append(f)
        inside = low
    return events, frames[-1] - frames[start]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("groups", nargs="+", help="LABEL=GLOB of seed run directories")
    parser.add_argument("--ratio", type=float, default=0.8)
    parser.add_argument("--learned", type=float, default=0.9)
    parser.add_argument("--metric", default="eval/success", help="the scalar to count dips of (eval/select_candidate: the learner's)")
    args = parser.parse_args(argv)
    print(table_header(), end="")  # the table is meant for `> docs/notes/<note>/<table>.md`
    print("| runs | seeds | dip events (frames, M) | frames after learning (M) | dips per M frames | P(last quarter holds), per seed |")
    print("|---|---:|---|---:|---:|---:|")
    for label, runs in seed_groups(args.groups).items():
        starts, exposure, quarters = [], 0.0, []
        for run in runs:
            frames, success = read_scalar(run, args.metric)
            if not frames:
                raise SystemExit(f"error: {run} has no training evaluations (logs/train/scalars/{args.metric}.csv)")
            events, observed = dip_events(frames, success, args.ratio, args.learned)
            starts += events
            exposure += observed
            quarters.append(0.25 * frames[-1])
        rate = len(starts) / max(exposure / 1e6, 1e-9)
        hold = math.exp(-rate * (sum(quarters) / len(quarters)) / 1e6)
        print(
            f"| {label} | {len(runs)} | {len(starts)} ({', '.join(f'{s / 1e6:.2f}' for s in sorted(starts))}) "
            f"| {exposure / 1e6:.2f} | {rate:.2f} | {hold:.2f} |"
        )


if __name__ == "__main__":
    main()
