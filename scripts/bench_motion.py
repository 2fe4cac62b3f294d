"""Compares our motion generation (core/benches/motion.rs) with numpy/scipy on the same inputs.

Reads what the bench exported: mask.pgm (the 648 x 314 intention mask, binary PGM), ranges.u16 (the
laser's 16 x 1800 range image in millimetres, 0 = no return), rays.csv (each ray's direction in
the vehicle frame), case.json (camera, laser, grid, config, curvatures, and our pixel->cell
table, cells, score map, candidate scores and best index). Both sides compute, per frame:

  1. intention cells: every cell that one of its pixels sees with mask value > 127, through a
     pixel->cell table built once from the camera (pixel centre back-projected to the ground;
     cells no pixel centre falls in take the pixel that sees their centre);
  2. obstacle cells: each return's point, origin + direction * range (ray directions built once),
     and the cells holding a point with z in [obstacle_min_height_m, obstacle_max_height_m];
  3. the score map: (intention_weight * intention - obstacle_weight * obstacles) convolved with
     a Gaussian of sigma_m truncated at 3 sigma, zero outside the grid, peak 1 (scipy's
     gaussian_filter normalises its kernel to sum 1, so its result is scaled back);
  4. the candidate scores: for each curvature, the arc sampled every arc_step_m up to
     arc_length_m or until it leaves the grid, bilinear samples summed times arc_step_m; the
     best index is the highest score, ties to the straighter curve.

The tables (1, 2) and the arc sample points (4) are built once, outside the timed part, on both
sides. The peer builds its own pixel table from the camera and its own ray directions from the
laser, and the check compares them with ours. (Ours folds the height and grid tests of each ray
into an interval of ranges once; the peer tests every point, as numpy code would.)
Run through scripts/bench-motion.sh.
"""

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter

REPEATS = 1000
TRUNCATE_SIGMAS = 3.0
RELATIVE_TOLERANCE = 1e-9


def build_table(camera, grid):
    """Pixel indices and the cell each one marks (row-major), as ours: pixel centres, then the
    cell centres of cells no pixel centre falls in."""
    w, h = camera["width"], camera["height"]
    fx, fy, cx, cy = camera["fx"], camera["fy"], camera["cx"], camera["cy"]
    rot = np.array(camera["vehicle_from_camera_rotation"])
    origin = np.array(camera["vehicle_from_camera_translation"])
    rows, cols, cell = grid["rows"], grid["cols"], grid["cell_size_m"]
    x_min, y_min = grid["x_min_m"], grid["y_min_m"]
    x_max, y_max = x_min + rows * cell, y_min + cols * cell

    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    d_cam = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
    d = d_cam @ rot.T
    down = d[:, 2] < -1e-9
    t = np.where(down, -origin[2] / np.where(down, d[:, 2], -1.0), np.nan)
    x = origin[0] + d[:, 0] * t
    y = origin[1] + d[:, 1] * t
    inside = down & (x >= x_min) & (x < x_max) & (y >= y_min) & (y < y_max)
    pixels = np.flatnonzero(inside)
    r = np.minimum(((x[pixels] - x_min) * (1.0 / cell)).astype(np.int64), rows - 1)
    c = np.minimum(((y[pixels] - y_min) * (1.0 / cell)).astype(np.int64), cols - 1)
    cells = r * cols + c

    has_pixel = np.zeros(rows * cols, dtype=bool)
    has_pixel[cells] = True
    missing = np.flatnonzero(~has_pixel)
    centres = np.stack(
        [x_min + (missing // cols + 0.5) * cell, y_min + (missing % cols + 0.5) * cell, np.zeros(len(missing))], axis=-1
    )
    p_cam = (centres - origin) @ rot
    front = p_cam[:, 2] > 1e-3
    z = np.where(front, p_cam[:, 2], 1.0)
    pu = fx * p_cam[:, 0] / z + cx
    pv = fy * p_cam[:, 1] / z + cy
    seen = front & (pu >= 0) & (pv >= 0) & (pu < w) & (pv < h)
    extra_pixels = pv[seen].astype(np.int64) * w + pu[seen].astype(np.int64)
    return np.concatenate([pixels, extra_pixels]), np.concatenate([cells, missing[seen]])


def build_rays(laser):
    """Each ray's vehicle-frame direction, beam by beam, bin by bin (as Laser::beam_direction_vehicle)."""
    elevations = np.array(laser["beam_elevations_rad"])
    bins = laser["azimuth_bins"]
    azimuths = -np.pi + 2.0 * np.pi * (np.arange(bins) + 0.5) / bins
    e, a = np.meshgrid(elevations, azimuths, indexing="ij")
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)
    return d @ np.array(laser["vehicle_from_laser_rotation"]).T


def read_pgm(path):
    """A binary 8-bit PGM (P5) as a flat array, row by row."""
    data = Path(path).read_bytes()
    magic, width, height, maxval, pixels = data.split(maxsplit=4)
    if magic != b"P5" or int(maxval) != 255 or len(pixels) != int(width) * int(height):
        sys.exit(f"ERROR: {path}: not an 8-bit binary PGM")
    return np.frombuffer(pixels, dtype=np.uint8)


def build_arcs(grid, config, curvatures):
    """Bilinear taps of every arc sample (rows, cols, weights) and each arc's first tap."""
    rows, cols, cell = grid["rows"], grid["cols"], grid["cell_size_m"]
    x_min, y_min = grid["x_min_m"], grid["y_min_m"]
    x_max, y_max = x_min + rows * cell, y_min + cols * cell
    step = config["arc_step_m"]
    steps = int(np.floor(config["arc_length_m"] / step + 1e-9))
    s = np.arange(1, steps + 1) * step
    taps, starts = [], []
    for k in curvatures:
        if abs(k) < 1e-12:
            x, y = s, np.zeros_like(s)
        else:
            x, y = np.sin(k * s) / k, (1.0 - np.cos(k * s)) / k
        inside = (x >= x_min) & (x < x_max) & (y >= y_min) & (y < y_max)
        n_in = len(s) if inside.all() else int(np.argmin(inside))
        starts.append(sum(len(t[0]) for t in taps))
        fr = np.clip((x[:n_in] - x_min) * (1.0 / cell) - 0.5, 0, rows - 1)
        fc = np.clip((y[:n_in] - y_min) * (1.0 / cell) - 0.5, 0, cols - 1)
        r0, c0 = np.floor(fr).astype(np.int64), np.floor(fc).astype(np.int64)
        taps.append((r0, np.minimum(r0 + 1, rows - 1), c0, np.minimum(c0 + 1, cols - 1), fr - r0, fc - c0))
    cat = [np.concatenate([t[i] for t in taps]) for i in range(6)]
    return cat, np.array(starts), np.array([len(t[0]) for t in taps])


def kernel_sum(sigma_cells):
    radius = int(TRUNCATE_SIGMAS * sigma_cells + 0.5)
    k = np.arange(-radius, radius + 1)
    return np.exp(-0.5 * k * k / (sigma_cells * sigma_cells)).sum()


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--inputs", required=True, help="folder the bench exported to")
    parser.add_argument("--criterion", required=True, help="criterion's output folder (<target>/criterion)")
    args = parser.parse_args()
    inputs = Path(args.inputs)
    case = json.loads((inputs / "case.json").read_text())
    camera, grid, config, ours = case["camera"], case["grid"], case["config"], case["ours"]
    curvatures = np.array(case["curvatures_per_m"])
    mask = read_pgm(inputs / "mask.pgm")
    laser = case["laser"]
    ranges = np.fromfile(inputs / "ranges.u16", dtype="<u2")
    if len(ranges) != laser["beams"] * laser["bins"] or laser["bins"] != laser["azimuth_bins"]:
        sys.exit(f"ERROR: {inputs / 'ranges.u16'}: {len(ranges)} ranges, not a full {laser['beams']} x {laser['azimuth_bins']} image")
    rays = np.loadtxt(inputs / "rays.csv", delimiter=",", skiprows=1, dtype=np.double)
    rows, cols, cell = grid["rows"], grid["cols"], grid["cell_size_m"]
    x_min, y_min = grid["x_min_m"], grid["y_min_m"]
    x_max, y_max = x_min + rows * cell, y_min + cols * cell

    table_pixels, table_cells = build_table(camera, grid)
    ours_pairs = {(pixel, cell) for pixel, cell in ours["table"]}
    peer_pairs = set(zip(table_pixels.tolist(), table_cells.tolist()))
    table_diff = len(ours_pairs ^ peer_pairs)
    (r0, r1, c0, c1, tr, tc), starts, counts = build_arcs(grid, config, curvatures)
    scale = kernel_sum(config["sigma_m"] / cell) ** 2
    zmin, zmax = config["obstacle_min_height_m"], config["obstacle_max_height_m"]
    w_int, w_obs, step = config["intention_weight"], config["obstacle_weight"], config["arc_step_m"]
    ray_err = np.max(np.abs(build_rays(laser) - rays))
    dx, dy, dz = rays[:, 0].copy(), rays[:, 1].copy(), rays[:, 2].copy()
    ox, oy, oz = laser["vehicle_from_laser_translation"]
    order = np.lexsort((np.abs(curvatures),))
    inv_cell = 1.0 / cell

    def frame():
        intention = np.zeros(rows * cols, dtype=bool)
        intention[table_cells[mask[table_pixels] > 127]] = True
        returned = ranges > 0
        r = ranges[returned] * 1e-3
        px, py, pz = ox + dx[returned] * r, oy + dy[returned] * r, oz + dz[returned] * r
        keep = (pz >= zmin) & (pz <= zmax) & (px >= x_min) & (px < x_max) & (py >= y_min) & (py < y_max)
        r = np.minimum(((px[keep] - x_min) * inv_cell).astype(np.int64), rows - 1)
        c = np.minimum(((py[keep] - y_min) * inv_cell).astype(np.int64), cols - 1)
        obstacles = np.zeros(rows * cols, dtype=bool)
        obstacles[r * cols + c] = True
        signed = (w_int * intention - w_obs * obstacles).reshape(rows, cols)
        score_map = gaussian_filter(signed, config["sigma_m"] / cell, mode="constant", cval=0.0, truncate=TRUNCATE_SIGMAS)
        score_map *= scale
        near = score_map[r0, c0] * (1.0 - tc) + score_map[r0, c1] * tc
        far = score_map[r1, c0] * (1.0 - tc) + score_map[r1, c1] * tc
        samples = near * (1.0 - tr) + far * tr
        sums = np.add.reduceat(samples, starts) if len(samples) else np.zeros(len(curvatures))
        scores = np.where(counts > 0, sums, 0.0) * step
        # Highest score; among equal scores the straightest (then the lower index).
        best = order[np.argmax(scores[order])]
        return intention, obstacles, score_map, scores, int(best)

    intention, obstacles, score_map, scores, best = frame()
    frame()
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        frame()
        times.append(time.perf_counter() - start)
    peer_s = statistics.median(times)

    estimates = Path(args.criterion) / "motion" / "plan_648x314_n23" / "new" / "estimates.json"
    try:
        ours_s = json.loads(estimates.read_text())["median"]["point_estimate"] * 1e-9
    except (OSError, KeyError, ValueError) as e:
        sys.exit(f"ERROR: {estimates}: no criterion median ({e}); did the bench run?")

    ours_scores = np.array(ours["scores"])
    ours_map = np.array(ours["score_map"]).reshape(rows, cols)
    map_err = np.max(np.abs(score_map - ours_map)) / max(np.max(np.abs(ours_map)), 1e-300)
    score_err = np.max(np.abs(scores - ours_scores)) / max(np.max(np.abs(ours_scores)), 1e-300)
    intention_diff = int(np.sum(intention != np.array(ours["intention"], dtype=bool)))
    obstacle_diff = int(np.sum(obstacles != np.array(ours["obstacles"], dtype=bool)))
    print(f"frame: {camera['width']}x{camera['height']} mask, {laser['beams']}x{laser['bins']} range image "
          f"({int(np.sum(ranges > 0))} returns), {rows}x{cols} cells, {len(curvatures)} curves")
    print(f"pixel->cell table: ours {len(ours_pairs)} pairs, peer {len(peer_pairs)}, differing {table_diff}")
    print(f"ray directions: ours and the peer's differ by at most {ray_err:.1e}")
    print(f"cells: {int(intention.sum())} intention ({intention_diff} differ), {int(obstacles.sum())} obstacle ({obstacle_diff} differ)")
    print(f"score map max relative difference {map_err:.2e}; candidate scores {score_err:.2e}")
    print(f"best index: ours {ours['best_index']}, peer {best}")
    peer_fastest_s = min(times)
    print(f"per frame: ours {ours_s * 1e6:.1f} us (criterion median), numpy/scipy {peer_s * 1e6:.1f} us "
          f"(median of {REPEATS}); peer/ours {peer_s / ours_s:.1f}x "
          f"(the peer's fastest run {peer_fastest_s * 1e6:.1f} us: {peer_fastest_s / ours_s:.1f}x)")
    failures = []
    if ray_err > 1e-12:
        failures.append("the ray directions differ")
    if table_diff or intention_diff or obstacle_diff:
        failures.append("the cells differ")
    if map_err > RELATIVE_TOLERANCE or score_err > RELATIVE_TOLERANCE:
        failures.append(f"scores differ by more than {RELATIVE_TOLERANCE} relative")
    if best != ours["best_index"]:
        failures.append("the best index differs")
    if failures:
        sys.exit("ERROR: " + "; ".join(failures))
    print(f"same cells, same best index, scores agree to {RELATIVE_TOLERANCE} relative")


if __name__ == "__main__":
    main()
