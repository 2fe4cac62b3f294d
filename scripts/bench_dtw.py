"""Compares our DTW (core/benches/dtw.rs) with dtaidistance's C implementation on the same inputs.

Reads the cases the bench exported (cases.csv: id, poses and route CSVs, band half-width, our
distance) and the bench's criterion medians, runs dtaidistance.dtw_ndim.distance(use_c=True) on
the same points, checks that both give the same distance and prints both times. Run through
scripts/bench-dtw.sh.
"""

import argparse
import csv
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from dtaidistance import dtw, dtw_ndim

REPEATS = 10
RELATIVE_TOLERANCE = 1e-6


def require_c_library():
    """dtaidistance silently falls back to pure Python without its C extension; refuse that."""
    if dtw.dtw_cc is None:
        sys.exit(
            "ERROR: dtaidistance's C extension (dtaidistance.dtw_cc) is not available, so the peer "
            "would run in pure Python and the comparison would be meaningless.\n"
            "Run `python -c 'from dtaidistance import dtw; dtw.try_import_c(verbose=True)'` for details."
        )


def peer_window(half_width):
    """Our band |i - j| <= W (equal lengths) is dtaidistance's |i - j| < window."""
    return None if half_width == "full" else int(half_width) + 1


def median_s(run):
    run()
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def ours_median_s(criterion_dir, bench):
    path = Path(criterion_dir) / "dtw" / bench / "new" / "estimates.json"
    try:
        return json.loads(path.read_text())["median"]["point_estimate"] * 1e-9
    except (OSError, KeyError, ValueError) as e:
        sys.exit(f"ERROR: {path}: no criterion median ({e}); did the bench run?")


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--inputs", required=True, help="folder the bench exported its cases to")
    parser.add_argument("--criterion", required=True, help="criterion's output folder (<target>/criterion)")
    args = parser.parse_args()
    require_c_library()

    with open(Path(args.inputs) / "cases.csv", newline="") as f:
        cases = list(csv.DictReader(f))
    print(f"{'case':<14} {'ours ms':>9} {'dtaidistance ms':>16} {'peer/ours':>10}  {'ours distance':>22} {'peer distance':>22}")
    failed = False
    for case in cases:
        poses = np.ascontiguousarray(np.loadtxt(case["poses_csv"], delimiter=",", skiprows=1, dtype=np.double))
        route = np.ascontiguousarray(np.loadtxt(case["route_csv"], delimiter=",", skiprows=1, dtype=np.double))
        window = peer_window(case["window"])
        peer = dtw_ndim.distance(poses, route, window=window, use_c=True)
        peer_s = median_s(lambda: dtw_ndim.distance(poses, route, window=window, use_c=True))
        ours = float(case["distance"])
        ours_s = ours_median_s(args.criterion, f"squared_{case['id']}")
        same = abs(ours - peer) <= RELATIVE_TOLERANCE * max(abs(ours), abs(peer))
        failed |= not same
        print(
            f"{case['id']:<14} {ours_s * 1e3:>9.2f} {peer_s * 1e3:>16.2f} {peer_s / ours_s:>9.2f}x  "
            f"{ours:>22.15e} {peer:>22.15e}{'' if same else '  MISMATCH'}"
        )
    path_s = ours_median_s(args.criterion, "path_n20000_w200")
    print(f"ours with warping path (dtw, Euclidean), n20000_w200: {path_s * 1e3:.2f} ms")
    if failed:
        sys.exit(f"ERROR: distances differ by more than {RELATIVE_TOLERANCE} relative")
    print(f"all distances agree to {RELATIVE_TOLERANCE} relative")


if __name__ == "__main__":
    main()
