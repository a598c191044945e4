"""Compare stability maps (the CSV files of `myofem envelope`) case by case.

    python examples/compare_envelope.py REFERENCE.csv BASE.csv [OTHER.csv ...]

For every map after REFERENCE, over the cases inside the declared ranges that all the
maps share: the total factorisations, how many cases are cheaper / dearer than in BASE,
and the distance of the force at the end of the step from REFERENCE's (median, 90th
percentile, largest, mean, in N). REFERENCE is meant to be the same grid on
error-controlled internal steps (`--step-tol`), so that the distance says how far a
method's fixed steps land from a time-accurate answer. Only the standard library.
"""

import csv
import statistics
import sys

KEY = ("preset", "a_from", "a_to", "length_m", "velocity", "step_s")


def load(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    missing = [k for k in KEY + ("inside", "factorizations", "force_end") if k not in rows[0]]
    if missing:
        sys.exit(f"{path}: not an envelope map (no column {', '.join(missing)})")
    return {tuple(r[k] for k in KEY): r for r in rows}


def quantile(sorted_values, q):
    """Nearest-rank quantile of an ascending list."""
    i = min(len(sorted_values) - 1, max(0, round(q * (len(sorted_values) - 1))))
    return sorted_values[i]


def main(argv):
    if len(argv) < 3:
        sys.exit(__doc__)
    ref_path, paths = argv[1], argv[2:]
    ref = load(ref_path)
    maps = [load(p) for p in paths]
    keys = [k for k in ref if ref[k]["inside"] == "true" and all(k in m for m in maps)]
    if not keys:
        sys.exit("the maps share no case inside the ranges")
    base = maps[0]
    print(f"{len(keys)} cases inside the ranges; force distance from {ref_path}")
    print(f"{'map':<60} {'factorisations':>14} {'cheaper':>8} {'dearer':>7}"
          f" {'dF med':>7} {'p90':>7} {'max':>7} {'mean':>7}")
    for path, m in zip(paths, maps):
        fact = sum(int(m[k]["factorizations"]) for k in keys)
        cheaper = sum(int(m[k]["factorizations"]) < int(base[k]["factorizations"]) for k in keys)
        dearer = sum(int(m[k]["factorizations"]) > int(base[k]["factorizations"]) for k in keys)
        d = sorted(abs(float(m[k]["force_end"]) - float(ref[k]["force_end"])) for k in keys)
        print(f"{path:<60} {fact:>14} {cheaper:>8} {dearer:>7} {statistics.median(d):>7.2f}"
              f" {quantile(d, 0.9):>7.2f} {d[-1]:>7.2f} {statistics.fmean(d):>7.2f}")


if __name__ == "__main__":
    main(sys.argv)
