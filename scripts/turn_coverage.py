"""How often the training drives turn at each junction, and both ways: the data's side of
route-following. A network can only learn to read the route where the same place is seen
with different turns; where a junction approach is only ever turned one way, remembering the
place fits the labels as well.

Reads each drive's `poses.csv` (native drive folders, `deepgoal simulate`). A turn event is a
heading change above --turn-rad over --over-m of travel (its apex: the middle pose); events
within --radius-m of each other on approaches within 0.8 rad are the same (junction,
approach). Prints the events, the pairs and how many were turned both ways, and how the test
drive's turns relate to the training ones.

    python3 scripts/turn_coverage.py --train /tmp/varied/train_* --test /tmp/varied/test_00

Needs numpy (the .venv of scripts/bench-motion.sh has it).
"""

import argparse
import collections

import numpy as np

APPROACH_RAD = 0.8


def turn_events(drive, over_m, turn_rad):
    poses = np.genfromtxt(f"{drive}/poses.csv", delimiter=",", names=True)
    xy = np.stack([poses["x_m"], poses["y_m"]], axis=1)
    yaw = np.unwrap(poses["yaw_rad"])
    travel = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    events, i = [], 0
    while i < len(xy):
        j = np.searchsorted(travel, travel[i] + over_m)
        if j >= len(xy):
            break
        change = yaw[j] - yaw[i]
        if abs(change) > turn_rad:
            events.append((xy[(i + j) // 2], np.sign(change), yaw[i]))
            i = j
        else:
            i += 1
    return events


def same_place(pair, apex, approach, radius_m):
    turned = np.angle(np.exp(1j * (pair["approach"] - approach)))
    return np.linalg.norm(pair["apex"] - apex) < radius_m and abs(turned) < APPROACH_RAD


def find_pair(pairs, apex, approach, radius_m):
    return next((p for p in pairs if same_place(p, apex, approach, radius_m)), None)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train", nargs="+", required=True, help="training drive folders")
    parser.add_argument("--test", nargs="*", default=[], help="held-out drive folders")
    parser.add_argument("--over-m", type=float, default=20.0)
    parser.add_argument("--turn-rad", type=float, default=0.8)
    parser.add_argument("--radius-m", type=float, default=12.0)
    args = parser.parse_args()

    pairs = []
    events = 0
    for drive in args.train:
        for apex, sign, approach in turn_events(drive, args.over_m, args.turn_rad):
            events += 1
            pair = find_pair(pairs, apex, approach, args.radius_m)
            if pair is None:
                pairs.append({"apex": apex, "approach": approach, "turns": [sign]})
            else:
                pair["turns"].append(sign)
    both = sum(1 for p in pairs if len(set(p["turns"])) > 1)
    visits = sorted(collections.Counter(len(p["turns"]) for p in pairs).items())
    print(f"{events} turn events in {len(args.train)} training drives at {len(pairs)} (junction, approach) pairs")
    print(f"turned both ways at {both} pairs; visits per pair (visits, pairs): {visits}")
    for drive in args.test:
        seen = collections.Counter()
        for apex, sign, approach in turn_events(drive, args.over_m, args.turn_rad):
            pair = find_pair(pairs, apex, approach, args.radius_m)
            if pair is None:
                seen["never turned at in training"] += 1
            elif all(t == sign for t in pair["turns"]):
                seen["turned the same way only"] += 1
            elif all(t != sign for t in pair["turns"]):
                seen["turned the other way only"] += 1
            else:
                seen["turned both ways"] += 1
        print(f"{drive}: {sum(seen.values())} turns; at their (junction, approach) in training: {dict(seen)}")


if __name__ == "__main__":
    main()
