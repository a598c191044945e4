"""The worst steps of one reduced model against the full model, from the per-step CSV
that `cargo run --release --example rom_study` writes (OUT/rom_steps.csv), with the
sub-steps the full model took on each (OUT/heldout_substeps.txt, written when the study
ran with `--substeps full` or `own,full`).

    python3 examples/rom_steps.py results/rom1 mixed 30 10 > docs/rom/rom_worst_steps.txt

Arguments: the study's output directory, the model kind (penalty, mixed, mixed-ecsw),
k (displacement modes with supremizers), kp; optional: the ECSW tolerance, the number of
steps listed per scene and sub-step variant (default 4).
"""

import collections
import csv
import os
import sys


def main(out: str, kind: str, k: str, kp: str, tol: str = "0", n: int = 4) -> None:
    rows = [
        r
        for r in csv.DictReader(open(os.path.join(out, "rom_steps.csv")))
        if r["model"] == kind and r["k"] == k and r["kp"] == kp and float(r["ecsw_tol"]) == float(tol)
    ]
    if not rows:
        sys.exit(f"no rows of {kind} k={k} kp={kp} tol={tol} in {out}/rom_steps.csv")
    subs = collections.defaultdict(list)
    path = os.path.join(out, "heldout_substeps.txt")
    if os.path.exists(path):
        for line in open(path):
            scene, steps = line.strip().split(",")
            subs[int(scene)].append([float(v) for v in steps.split(";")])
    by = collections.defaultdict(list)
    for r in rows:
        by[(r["substeps"], int(r["scene"]))].append(r)
    print(f"{kind}, k = {k}, kp = {kp}" + (f", ECSW tol {tol}" if kind == "mixed-ecsw" else ""))
    print("error = |F − F_full| / max|F_full| of the scene; a: activation before → during the step;")
    print("full sub-steps: the internal steps the full model took (ms; two of 5 ms unless it cut back)")
    for (variant, scene), rs in sorted(by.items()):
        rs.sort(key=lambda r: int(r["step"]))
        fmax = max(abs(float(r["force_full"])) for r in rs)
        err = [abs(float(r["force"]) - float(r["force_full"])) / fmax for r in rs]
        cut = [len(subs[scene][j]) > 2 for j in range(len(rs))] if subs.get(scene) else []
        on_cut = max((e for e, c in zip(err, cut) if c), default=float("nan"))
        off_cut = max((e for e, c in zip(err, cut) if not c), default=float("nan"))
        print(
            f"\nsub-steps {variant}, scene {scene}: worst {100 * max(err):.2f} %, first step "
            f"{100 * err[0]:.2f} %; over the full model's cut-back steps {100 * on_cut:.2f} %, "
            f"over the others {100 * off_cut:.2f} % ({sum(cut)} of {len(rs)} steps cut back)"
        )
        print(f"{'step':>5} {'error %':>8} {'a':>13} {'L mm':>7} {'F full':>8} {'F':>8} {'F react':>8}  full sub-steps")
        for j in sorted(range(len(rs)), key=lambda j: -err[j])[:n]:
            r = rs[j]
            a0 = float(rs[j - 1]["activation"]) if j > 0 else 0.0
            sub = " ".join(f"{1e3 * v:g}" for v in subs[scene][j]) if subs.get(scene) else "-"
            print(
                f"{j:>5} {100 * err[j]:>8.2f} {a0:>6.3f}→{float(r['activation']):<6.3f} "
                f"{1e3 * float(r['mtu_length']):>7.1f} {float(r['force_full']):>8.2f} "
                f"{float(r['force']):>8.2f} {float(r['force_reaction']):>8.2f}  {sub}"
            )


if __name__ == "__main__":
    a = sys.argv[1:]
    main(*a[:5], *([int(a[5])] if len(a) > 5 else []))
