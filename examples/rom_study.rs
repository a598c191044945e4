//! The reduced-order model measured against the full model (issue 13): trains a POD
//! basis and ECSW samplings on random training trajectories of the full model, then runs
//! held-out random trajectories and the bench's gait-like cycle on the full model, the
//! projection-only ROM (full assembly) and the hyper-reduced ROM, and prints the table of
//! modes, ECSW tolerance, sampled elements, wall time per step, real-time factor and the
//! worst-case tendon-force and fascicle-length errors against the full model.
//!
//! ```sh
//! cargo run --release --example rom_study -- [--fidelity default] [--level 1] [--train 4] [--duration 1.5]
//!     [--modes 5,10,20,40] [--tols 1e-2,3e-3,1e-3] [--ecsw-modes 20] [--out results/rom]
//! ```
//! Writes OUT/rom_study.{txt,csv,json}; plot with `examples/plot_rom.py`.

use std::io::Write;
use std::time::Instant;

use myofem::model::{ModelConfig, Muscle};
use myofem::rom::reduced::element_force_vol;
use myofem::rom::train::{
    best_approximation, build_basis, full_substeps, gait_trajectory, linear_lifting, max_rel_err,
    mixed_basis, passive_snapshots, pressure_basis, random_trajectory, read_cache, run_full,
    run_rom_planned, train_ecsw, write_cache, RunTrace, Snapshot, Trajectory,
};
use myofem::rom::Rom;

fn list<T: std::str::FromStr>(s: &str) -> Vec<T> {
    s.split(',').filter_map(|v| v.trim().parse().ok()).collect()
}

struct Row {
    kind: String,
    /// Internal sub-steps of the reduced runs: "own" or "full" (the full model's).
    substeps: String,
    k: usize,
    kp: usize,
    sup: bool,
    tol: f64,
    elements: usize,
    ms_per_step: f64,
    rtf: f64,
    force_err: f64,
    fascicle_err: f64,
    hyper_force_err: f64,
    /// The tendon-end element reaction of the reduced states (diagnostic).
    react_force_err: f64,
    hyper_react_force_err: f64,
    /// Largest error indicator over the scenes, each relative to the scene's max |F|.
    indicator: f64,
    /// Fractions of steps above 1 % (output force, element reaction).
    above: (f64, f64),
    volume_error: f64,
    volume_share: f64,
    failures: usize,
}

fn errors(runs: &[RunTrace], full: &[RunTrace]) -> (f64, f64, usize) {
    let mut fe = 0.0f64;
    let mut le = 0.0f64;
    let mut fails = 0;
    for (r, f) in runs.iter().zip(full) {
        if r.failure.is_some() || r.force.len() < f.force.len() {
            fails += 1;
        }
        if r.force.is_empty() {
            fe = f64::INFINITY;
            le = f64::INFINITY;
            continue;
        }
        fe = fe.max(max_rel_err(&r.force, &f.force));
        le = le
            .max(max_rel_err(&r.fascicle_sup, &f.fascicle_sup))
            .max(max_rel_err(&r.fascicle_deep, &f.fascicle_deep));
    }
    (fe, le, fails)
}

/// Fraction of the communication steps of all scenes at which |F − F_full| exceeds 1 %
/// of the scene's max |F_full|, for the output force and for the element reaction
/// (missing steps of a failed run count as exceeding).
fn steps_above_1pc(runs: &[RunTrace], full: &[RunTrace]) -> (f64, f64) {
    let (mut n, mut a, mut b) = (0usize, 0usize, 0usize);
    for (r, f) in runs.iter().zip(full) {
        let fmax = f
            .force
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(1e-300);
        for (i, ff) in f.force.iter().enumerate() {
            n += 1;
            let above = |x: Option<&f64>| x.is_none_or(|x| (x - ff).abs() > 0.01 * fmax);
            a += usize::from(above(r.force.get(i)));
            b += usize::from(above(r.force_reaction.get(i)));
        }
    }
    let n = n.max(1) as f64;
    (a as f64 / n, b as f64 / n)
}

/// Worst-case error of the runs' element reaction against the references' (the full
/// model's output, or a reduced run's reaction).
fn reaction_errors(runs: &[RunTrace], refs: &[RunTrace]) -> f64 {
    let mut fe = 0.0f64;
    for (r, f) in runs.iter().zip(refs) {
        if r.force_reaction.is_empty() {
            return f64::INFINITY;
        }
        fe = fe.max(max_rel_err(&r.force_reaction, &f.force_reaction));
    }
    fe
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |name: &str, def: &str| -> String {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
            .unwrap_or_else(|| def.to_string())
    };
    let level: u32 = get("--level", "1").parse().expect("--level");
    let n_train: u64 = get("--train", "4").parse().expect("--train");
    let duration: f64 = get("--duration", "1.5").parse().expect("--duration");
    let test_duration: f64 = get("--test-duration", "1.0")
        .parse()
        .expect("--test-duration");
    let modes: Vec<usize> = list(&get("--modes", "10,20,40"));
    let mixed_modes: Vec<usize> = list(&get("--mixed-modes", "10,20,40"));
    let kps: Vec<usize> = list(&get("--kp", "5,10,20"));
    let sups: Vec<bool> = list::<u8>(&get("--sup", "0,1"))
        .into_iter()
        .map(|v| v != 0)
        .collect();
    let tols: Vec<f64> = list(&get("--tols", "1e-2,1e-3"));
    let ecsw_modes: Vec<usize> = list(&get("--ecsw-modes", "20"));
    let ecsw_kp: Vec<usize> = list(&get("--ecsw-kp", "10"));
    let ecsw_sup = get("--ecsw-sup", "1") != "0";
    let out = std::path::PathBuf::from(get("--out", "results/rom"));
    std::fs::create_dir_all(&out).expect("output directory");
    // Fixed internal steps: the reduced model takes fixed steps of time.max_step, and the
    // full model it is trained on and compared with must take the same ones.
    // `--fidelity F`: the preset the study starts from (default: default), then `--level`.
    let fidelity: myofem::params::Fidelity = get("--fidelity", "default")
        .parse()
        .expect("--fidelity: fast, default or reference");
    let mut cfg = ModelConfig::preset(fidelity);
    cfg.mesh_level = level;
    cfg.time.tolerance = 0.0;
    let h = 0.01;
    let range = (0.296, 0.330);
    let nd = 2;
    let mut log = String::new();
    let mut say = |s: String| {
        println!("{s}");
        log.push_str(&s);
        log.push('\n');
    };
    say(format!(
        "ROM study: level {level}, {:?} {} s internal step, {n_train} training trajectories of {duration} s, length range {:?} m",
        cfg.time.integrator, cfg.time.max_step, range
    ));

    // Training on the full model (cached in OUT/train.bin, held-out runs in
    // OUT/heldout.bin, keyed by the options above: delete them when those change).
    let t0 = Instant::now();
    let train_cache = out.join("train.bin");
    let (snaps, train_steps, train_wall) = match read_cache(&train_cache) {
        Some((snaps, meta)) => {
            let steps = meta[0].force.len();
            (snaps, steps, meta[0].step_wall_s)
        }
        None => {
            let mut snaps: Vec<Snapshot> =
                passive_snapshots(&cfg, &[0.2926, 0.300, 0.310, 0.320, 0.330, 0.335])
                    .expect("passive snapshots");
            let mut train_steps = 0;
            for s in 0..n_train {
                let tr = random_trajectory(&format!("train {s}"), 1000 + s, duration, h, range, nd);
                let r = run_full(&cfg, &tr, Some(&mut snaps)).expect("training run");
                train_steps += r.force.len();
                if let Some(f) = &r.failure {
                    println!(
                        "  training trajectory {s}: stopped after {} steps: {f}",
                        r.force.len()
                    );
                }
            }
            let wall = t0.elapsed().as_secs_f64();
            let meta = RunTrace {
                force: vec![0.0; train_steps],
                step_wall_s: wall,
                ..RunTrace::default()
            };
            write_cache(&train_cache, &snaps, &[meta]).expect("training cache");
            (snaps, train_steps, wall)
        }
    };
    let lift = linear_lifting(&cfg).expect("lifting");
    let kmax = *modes
        .iter()
        .chain(&mixed_modes)
        .chain(&ecsw_modes)
        .max()
        .unwrap_or(&20);
    let t1 = Instant::now();
    let basis = build_basis(&cfg, lift, &snaps, kmax).expect("basis");
    let pod_wall = t1.elapsed().as_secs_f64();
    let e = &basis.energy;
    let tot: f64 = e.iter().sum();
    let captured = |k: usize| e.iter().take(k).sum::<f64>() / tot;
    say(format!(
        "training: {} snapshots ({train_steps} steps of the full model) in {train_wall:.1} s; POD of {} modes in {pod_wall:.1} s; energy captured by 5/10/20/40 modes: {:.6} / {:.6} / {:.6} / {:.6}",
        snaps.len(),
        basis.k(),
        captured(5),
        captured(10),
        captured(20),
        captured(40)
    ));

    // Held-out scenes: random trajectories of other seeds and the gait-like cycle.
    let mut tests: Vec<Trajectory> = (0..2)
        .map(|s| {
            random_trajectory(
                &format!("held-out {s}"),
                9000 + s,
                test_duration,
                h,
                range,
                nd,
            )
        })
        .collect();
    tests.push(gait_trajectory(h));
    let held_cache = out.join("heldout.bin");
    // Snapshots of the held-out full runs (each scene's initial state and its steps).
    let (held_snaps, full): (Vec<Vec<Snapshot>>, Vec<RunTrace>) = match read_cache(&held_cache) {
        Some((all, full)) => {
            let mut it = all.into_iter();
            let per = full
                .iter()
                .map(|f| it.by_ref().take(f.force.len() + 1).collect())
                .collect();
            (per, full)
        }
        None => {
            let mut per = Vec::new();
            let mut full = Vec::new();
            for t in &tests {
                let mut s = Vec::new();
                full.push(run_full(&cfg, t, Some(&mut s)).expect("full run"));
                per.push(s);
            }
            let flat: Vec<Snapshot> = per.iter().flatten().cloned().collect();
            write_cache(&held_cache, &flat, &full).expect("held-out cache");
            (per, full)
        }
    };
    // The caches must come from the current full model: the first steps of the first
    // training trajectory and of the first held-out scene are run again.
    let verify: usize = get("--verify", "5").parse().expect("--verify");
    if verify > 0 {
        let tr0 = random_trajectory("train 0", 1000, duration, h, range, nd);
        let a = cache_mismatch(&cfg, &tr0, verify, &snaps[6..]);
        let b = cache_mismatch(&cfg, &tests[0], verify, &held_snaps[0]);
        say(format!(
            "cache check: the first {verify} steps of training trajectory 0 and of {} re-run on the full model differ from the cached states by {a:.1e} and {b:.1e} (relative to the largest displacement)",
            tests[0].name
        ));
        assert!(
            a <= 1e-9 && b <= 1e-9,
            "the cached full-model runs in {} do not match the current model: delete train.bin and heldout.bin there",
            out.display()
        );
    }
    if args.iter().any(|a| a == "--train-only") {
        println!("training and held-out runs cached in {}", out.display());
        return;
    }
    // `--rom-max-step S`: the reduced models' largest internal step (s), in place of the
    // preset's (the full model keeps its own).
    let rom_cfg = {
        let mut c = cfg.clone();
        if let Ok(s) = get("--rom-max-step", "").parse::<f64>() {
            c.time.max_step = s;
        }
        c
    };
    let steps: usize = full.iter().map(|f| f.force.len()).sum();
    let full_wall: f64 = full.iter().map(|f| f.step_wall_s).sum();
    let ms = |w: f64| 1e3 * w / steps as f64;
    let ne = basis_elements(&cfg);
    let proto = Muscle::new(&cfg).expect("model");
    let sys = &proto.simulation().sys;
    let kp_max = *kps.iter().chain(&ecsw_kp).max().unwrap_or(&10);
    let (pmodes, penergy) = pressure_basis(sys, &snaps, kp_max);
    let ptot: f64 = penergy.iter().sum();
    let pcap = |k: usize| penergy.iter().take(k).sum::<f64>() / ptot;
    say(format!(
        "pressure POD (element pressures of the training snapshots, volume-weighted): {} modes; energy captured by 5/10/20 modes: {:.6} / {:.6} / {:.6}",
        pmodes.len(),
        pcap(5),
        pcap(10),
        pcap(20)
    ));
    say(format!(
        "\nheld-out scenes: {} ({} communication steps of {h} s); errors are the worst case over the scenes of max|x − x_full| / max|x_full|, fascicle over both fascicles",
        tests.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", "),
        steps
    ));

    // 1. Best approximation: the held-out full states projected on the basis.
    say("\nbest approximation of the held-out full states (displacement projected in the mass inner product; tendon force from the tendon-end elements under the snapshot's static load, against the same evaluation of the full state):".into());
    say(format!(
        "{:>4} {:>4} {:>12} {:>12} {:>12} {:>12} {:>12} {:>12} {:>12}",
        "k",
        "kp",
        "F AL elem",
        "F penalty",
        "F exact p",
        "F proj p",
        "F var",
        "|Θ−1| full",
        "|Θ−1| proj"
    ));
    let mut best_rows = Vec::new();
    for &k in &modes {
        let rom = Rom::new(&cfg, basis.truncated(k), None).expect("rom");
        for &kp in &kps {
            let pm = &pmodes[..kp.min(pmodes.len())];
            let mut worst = [0.0f64; 5];
            let (mut th_full, mut th_proj) = (0.0f64, 0.0f64);
            for scene in &held_snaps {
                let pairs: Vec<_> = scene
                    .iter()
                    .map(|s| best_approximation(&rom, pm, s))
                    .collect();
                let scale = pairs
                    .iter()
                    .fold(0.0f64, |m, (f, _)| m.max(f.al.abs()))
                    .max(1e-300);
                let vscale = pairs
                    .iter()
                    .fold(0.0f64, |m, (f, _)| m.max(f.variational.abs()))
                    .max(1e-300);
                for (f, p) in &pairs {
                    let d = [
                        p.al - f.al,
                        p.penalty - f.al,
                        p.exact_pressure - f.al,
                        p.projected_pressure - f.al,
                    ];
                    for (w, v) in worst.iter_mut().zip(d) {
                        *w = w.max(v.abs() / scale);
                    }
                    worst[4] = worst[4].max((p.variational - f.variational).abs() / vscale);
                    th_full = th_full.max(f.max_volume_error);
                    th_proj = th_proj.max(p.max_volume_error);
                }
            }
            say(format!(
                "{k:>4} {kp:>4} {:>12.3e} {:>12.3e} {:>12.3e} {:>12.3e} {:>12.3e} {th_full:>12.2e} {th_proj:>12.2e}",
                worst[0], worst[1], worst[2], worst[3], worst[4]
            ));
            best_rows.push((k, kp, worst, th_full, th_proj));
        }
    }

    if args.iter().any(|a| a == "--best-only") {
        return;
    }
    let full_vol = full_volume_error(&held_snaps, sys);
    let steps_csv = std::cell::RefCell::new(String::from(
        "model,substeps,k,kp,supremizers,ecsw_tol,scene,step,t,activation,mtu_length,force_full,force,force_reaction,fascicle_sup_full,fascicle_sup,fascicle_deep_full,fascicle_deep\n",
    ));
    let mut rows = vec![Row {
        kind: "full".into(),
        substeps: "own".into(),
        k: 0,
        kp: 0,
        sup: false,
        tol: 0.0,
        elements: ne,
        ms_per_step: ms(full_wall),
        rtf: steps as f64 * h / full_wall,
        force_err: 0.0,
        fascicle_err: 0.0,
        hyper_force_err: 0.0,
        react_force_err: 0.0,
        hyper_react_force_err: 0.0,
        indicator: 0.0,
        above: (0.0, 0.0),
        volume_error: full_vol.0,
        volume_share: full_vol.1,
        failures: full.iter().filter(|f| f.failure.is_some()).count(),
    }];
    // `--init projected`: every reduced run starts from the full model's initial
    // equilibrium of its scene projected on the bases, not from its own equilibrium.
    let projected_init = get("--init", "own") == "projected";
    // `--fresh-tangent`: the reduced models take a fresh tangent at the predictor and at
    // every Newton iteration, instead of keeping the factorised one across iterations and
    // steps (Broyden, chord predictor; `Rom::reuse_tangent`, the default).
    let reuse_tangent = !args.iter().any(|a| a == "--fresh-tangent");
    // `--substeps own,full`: the reduced runs are made with their own internal steps
    // (`own`, the preset's 5 ms, halved on a failure of the reduced Newton) and/or on the
    // sub-steps the full model took on the same communication step, cut-backs included
    // (`full`; computed once and kept in OUT/heldout_substeps.txt: one line per scene and
    // step, the lengths in s). Each variant gives its own rows.
    let variants: Vec<String> = get("--substeps", "own")
        .split(',')
        .map(|v| v.trim().to_string())
        .collect();
    assert!(
        variants.iter().all(|v| v == "own" || v == "full"),
        "--substeps takes own and/or full"
    );
    let plans: Option<Vec<Vec<Vec<f64>>>> = variants.iter().any(|v| v == "full").then(|| {
        let path = out.join("heldout_substeps.txt");
        let parse = |text: &str| -> Option<Vec<Vec<Vec<f64>>>> {
            let mut per = vec![Vec::new(); tests.len()];
            for line in text.lines() {
                let mut it = line.split(',');
                let scene: usize = it.next()?.parse().ok()?;
                let steps: Vec<f64> = it
                    .next()?
                    .split(';')
                    .map(|v| v.parse().ok())
                    .collect::<Option<_>>()?;
                per.get_mut(scene)?.push(steps);
            }
            per.iter()
                .zip(&tests)
                .all(|(p, t)| p.len() == t.inputs.len())
                .then_some(per)
        };
        if let Some(p) = std::fs::read_to_string(&path)
            .ok()
            .as_deref()
            .and_then(parse)
        {
            return p;
        }
        let t0 = Instant::now();
        let per: Vec<Vec<Vec<f64>>> = tests
            .iter()
            .map(|t| full_substeps(&cfg, t).expect("full sub-steps"))
            .collect();
        let mut text = String::new();
        for (i, p) in per.iter().enumerate() {
            for steps in p {
                let v: Vec<String> = steps.iter().map(|x| format!("{x:e}")).collect();
                text.push_str(&format!("{i},{}\n", v.join(";")));
            }
        }
        std::fs::write(&path, text).expect("sub-step file");
        println!(
            "full-model sub-steps of the held-out scenes in {:.1} s",
            t0.elapsed().as_secs_f64()
        );
        per
    });
    if let Some(p) = &plans {
        let n: usize = p.iter().flatten().map(|s| s.len()).sum();
        let cut = p.iter().flatten().filter(|s| s.len() > 2).count();
        say(format!(
            "the full model's sub-steps on the held-out scenes: {n} in {steps} communication steps, {cut} of which were cut back (more than 2 sub-steps)"
        ));
    }
    let run_all = |rom: &mut Rom, on_full: bool| -> (Vec<RunTrace>, f64) {
        let runs: Vec<RunTrace> = tests
            .iter()
            .zip(&held_snaps)
            .enumerate()
            .map(|(i, (t, hs))| {
                let start = projected_init.then(|| &hs[0]);
                let plan = plans.as_ref().filter(|_| on_full).map(|p| &p[i][..]);
                run_rom_planned(rom, t, start, plan).unwrap_or_else(|e| RunTrace {
                    failure: Some(e.to_string()),
                    ..RunTrace::default()
                })
            })
            .collect();
        for (r, t) in runs.iter().zip(&tests) {
            if let Some(f) = &r.failure {
                println!("    {}: failed after {} steps: {f}", t.name, r.force.len());
            }
        }
        let w = runs.iter().map(|r| r.step_wall_s).sum();
        (runs, w)
    };
    let row_of = |variant: &str,
                  kind: &str,
                  k: usize,
                  kp: usize,
                  sup: bool,
                  tol: f64,
                  elements: usize,
                  runs: &[RunTrace],
                  w: f64,
                  reference: Option<&[RunTrace]>|
     -> Row {
        // Per-step outputs of every run against the full model (OUT/rom_steps.csv).
        let mut sc = steps_csv.borrow_mut();
        for (i, ((r, f), t)) in runs.iter().zip(&full).zip(&tests).enumerate() {
            for (j, u) in t.inputs.iter().enumerate().take(r.force.len()) {
                sc.push_str(&format!(
                    "{kind},{variant},{k},{kp},{},{tol},{i},{j},{},{},{},{},{},{},{},{},{},{}\n",
                    sup as u8,
                    (j + 1) as f64 * h,
                    u.activation,
                    u.mtu_length,
                    f.force[j],
                    r.force[j],
                    r.force_reaction[j],
                    f.fascicle_sup[j],
                    r.fascicle_sup[j],
                    f.fascicle_deep[j],
                    r.fascicle_deep[j]
                ));
            }
        }
        drop(sc);
        let (fe, le, fails) = errors(runs, &full);
        let hyper = reference.map_or(0.0, |r| errors(runs, r).0);
        let react_force_err = reaction_errors(runs, &full);
        let hyper_react_force_err = reference.map_or(0.0, |r| reaction_errors(runs, r));
        let indicator = runs
            .iter()
            .zip(&full)
            .map(|(r, f)| {
                let fmax = f
                    .force
                    .iter()
                    .fold(0.0f64, |m, v| m.max(v.abs()))
                    .max(1e-300);
                r.indicator.iter().fold(0.0f64, |m, v| m.max(*v)) / fmax
            })
            .fold(0.0f64, f64::max);
        let fold = |f: &dyn Fn(&RunTrace) -> &Vec<f64>| {
            runs.iter()
                .flat_map(|r| f(r).iter().copied())
                .fold(0.0f64, f64::max)
        };
        let row = Row {
            kind: kind.into(),
            substeps: variant.into(),
            k,
            kp,
            sup,
            tol,
            elements,
            ms_per_step: ms(w),
            rtf: steps as f64 * h / w,
            force_err: fe,
            fascicle_err: le,
            hyper_force_err: hyper,
            react_force_err,
            hyper_react_force_err,
            indicator,
            above: steps_above_1pc(runs, &full),
            volume_error: fold(&|r| &r.volume_error),
            volume_share: fold(&|r| &r.volume_share),
            failures: fails,
        };
        println!(
            "  {kind} ({variant} sub-steps) k = {k}, kp = {kp}, sup {sup}, tol {tol:e}: force {fe:.3e} (vs projection {hyper:.3e}), element reaction {react_force_err:.3e} (vs projection {hyper_react_force_err:.3e}), fascicle {le:.3e}, indicator {indicator:.2e}, max|Θ−1| {:.2e}, vol share {:.2e}, {:.2} ms/step",
            row.volume_error, row.volume_share, row.ms_per_step
        );
        row
    };

    for variant in &variants {
        let on_full = variant == "full";
        let variant = variant.as_str();
        // 2. The penalty form (the first stage), projection only.
        for &k in &modes {
            let mut rom = Rom::new(&rom_cfg, basis.truncated(k), None).expect("rom");
            rom.reuse_tangent = reuse_tangent;
            let (runs, w) = run_all(&mut rom, on_full);
            rows.push(row_of(
                variant, "penalty", k, 0, false, 0.0, ne, &runs, w, None,
            ));
        }
        // 3. The mixed form, projection only (every element), without and with supremizers.
        let mut mixed_runs = Vec::new();
        for &k in &mixed_modes {
            for &kp in &kps {
                for &sup in &sups {
                    let b = mixed_basis(
                        sys,
                        &basis.truncated(k),
                        &pmodes[..kp.min(pmodes.len())],
                        sup,
                    );
                    let kk = b.k();
                    let mut rom = Rom::new(&rom_cfg, b, None).expect("rom");
                    rom.reuse_tangent = reuse_tangent;
                    let (runs, w) = run_all(&mut rom, on_full);
                    rows.push(row_of(
                        variant, "mixed", kk, kp, sup, 0.0, ne, &runs, w, None,
                    ));
                    mixed_runs.push(((k, kp, sup), runs));
                }
            }
        }
        // 4. Mixed ECSW, trained on every 4th training snapshot; the hyper-reduction error is
        //    against the mixed projection of the same bases.
        let ecsw_snaps: Vec<Snapshot> = snaps.iter().step_by(4).cloned().collect();
        for &k in &ecsw_modes {
            for &kp in &ecsw_kp {
                let b = mixed_basis(
                    sys,
                    &basis.truncated(k),
                    &pmodes[..kp.min(pmodes.len())],
                    ecsw_sup,
                );
                let kk = b.k();
                let reference = match mixed_runs.iter().find(|(key, _)| *key == (k, kp, ecsw_sup)) {
                    Some((_, r)) => r.clone(),
                    None => {
                        let mut rom = Rom::new(&rom_cfg, b.clone(), None).expect("rom");
                        rom.reuse_tangent = reuse_tangent;
                        let (runs, w) = run_all(&mut rom, on_full);
                        rows.push(row_of(
                            variant, "mixed", kk, kp, ecsw_sup, 0.0, ne, &runs, w, None,
                        ));
                        runs
                    }
                };
                let proj = Rom::new(&rom_cfg, b.clone(), None).expect("rom");
                for &tol in &tols {
                    let rep = train_ecsw(&proj, &ecsw_snaps, tol);
                    println!(
                        "  ECSW k = {kk}, kp = {kp}, tol {tol:e}: {} elements ({} fixed), NNLS residual {:.2e} in {} iterations, {:.1} s",
                        rep.sampling.elements.len(), rep.fixed, rep.relative_residual, rep.iterations, rep.wall_s
                    );
                    let mut rom = Rom::new(&rom_cfg, b.clone(), Some(&rep.sampling)).expect("rom");
                    rom.reuse_tangent = reuse_tangent;
                    let (runs, w) = run_all(&mut rom, on_full);
                    let wk = &rom.work;
                    println!(
                        "    work per internal step: {:.2} evaluations, {:.2} tangents, {:.2} iterations; {} cut-backs",
                        wk.evaluations as f64 / wk.steps.max(1) as f64,
                        wk.tangents as f64 / wk.steps.max(1) as f64,
                        wk.iterations as f64 / wk.steps.max(1) as f64,
                        wk.cutbacks
                    );
                    rows.push(row_of(
                        variant,
                        "mixed-ecsw",
                        kk,
                        kp,
                        ecsw_sup,
                        tol,
                        rep.sampling.elements.len(),
                        &runs,
                        w,
                        Some(&reference),
                    ));
                }
            }
        }
    }
    say("\nreduced runs against the full model on the same inputs (k counts the displacement modes with any supremizers; F is the reduced model's tendon-force output, the variationally consistent ℓᵀ(f + M ü); F react is the x-reaction of its tendon-end elements, the full model's way of reading the force, a diagnostic; substeps own: the reduced model's own internal steps, full: the full model's sub-steps of the same step, cut-backs included; F hyper is the ECSW run against the projection of the same bases and sub-steps; F >1% and Freact >1% are the fractions of all steps at which the error exceeds 1 % of the scene's max |F|; max|Θ−1| over all elements and steps; vol share = max over steps of |Σ U_vol| / Σ |U| of the element strain energy):".into());
    say(format!(
        "{:<11} {:>8} {:>4} {:>4} {:>4} {:>8} {:>9} {:>10} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8} {:>8} {:>10} {:>10} {:>10} {:>6}",
        "model", "substeps", "k", "kp", "sup", "ECSW tol", "elements", "ms/step", "RTF", "F err", "Freact err", "L err", "F hyper", "Freact hyp", "F >1%", "Freact>1%", "indicator", "max|Θ−1|", "vol share", "fails"
    ));
    let mut csv = String::from(
        "model,substeps,k,kp,supremizers,ecsw_tol,elements,ms_per_step,rtf,force_err,reaction_force_err,fascicle_err,hyper_force_err,hyper_reaction_force_err,steps_force_above_1pc,steps_reaction_force_above_1pc,indicator,max_volume_error,volume_share,failures\n",
    );
    let dash = |v: usize| {
        if v == 0 {
            "-".to_string()
        } else {
            v.to_string()
        }
    };
    for r in &rows {
        say(format!(
            "{:<11} {:>8} {:>4} {:>4} {:>4} {:>8} {:>9} {:>10.3} {:>8.2} {:>10.2e} {:>10.2e} {:>10.2e} {:>10.2e} {:>10.2e} {:>8.3} {:>8.3} {:>10.2e} {:>10.2e} {:>10.2e} {:>6}",
            r.kind,
            r.substeps,
            dash(r.k),
            dash(r.kp),
            if r.kp == 0 { "-" } else if r.sup { "yes" } else { "no" },
            if r.tol == 0.0 {
                "-".into()
            } else {
                format!("{:.0e}", r.tol)
            },
            r.elements,
            r.ms_per_step,
            r.rtf,
            r.force_err,
            r.react_force_err,
            r.fascicle_err,
            r.hyper_force_err,
            r.hyper_react_force_err,
            r.above.0,
            r.above.1,
            r.indicator,
            r.volume_error,
            r.volume_share,
            r.failures
        ));
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.kind,
            r.substeps,
            r.k,
            r.kp,
            r.sup as u8,
            r.tol,
            r.elements,
            r.ms_per_step,
            r.rtf,
            r.force_err,
            r.react_force_err,
            r.fascicle_err,
            r.hyper_force_err,
            r.hyper_react_force_err,
            r.above.0,
            r.above.1,
            r.indicator,
            r.volume_error,
            r.volume_share,
            r.failures
        ));
    }
    let mut bcsv = String::from("k,kp,force_err_al,force_err_penalty,force_err_exact_pressure,force_err_projected_pressure,force_err_variational,volume_error_full,volume_error_projected\n");
    for (k, kp, w, a, b) in &best_rows {
        bcsv.push_str(&format!(
            "{k},{kp},{},{},{},{},{},{a},{b}\n",
            w[0], w[1], w[2], w[3], w[4]
        ));
    }
    std::fs::write(out.join("rom_study.csv"), csv).expect("csv");
    std::fs::write(out.join("rom_best.csv"), bcsv).expect("csv");
    std::fs::write(out.join("rom_steps.csv"), steps_csv.into_inner()).expect("csv");
    let mut f = std::fs::File::create(out.join("rom_study.txt")).expect("txt");
    f.write_all(log.as_bytes()).expect("txt");
    println!(
        "wrote {}",
        out.join("rom_study.{txt,csv}, rom_best.csv").display()
    );
}

/// Largest |Θ_e − 1| of the held-out full states and the largest volumetric share of
/// their element strain energy (as [`Rom::volume_diagnostics`], under the static load).
fn full_volume_error(scenes: &[Vec<Snapshot>], sys: &myofem::assembly::FeSystem) -> (f64, f64) {
    let mut m = 0.0f64;
    let mut share = 0.0f64;
    let mut f = myofem::element::hex8::Vec24::zeros();
    for s in scenes.iter().flatten() {
        let mut u = vec![0.0; 3 * sys.mesh.nodes.len()];
        for (i, &g) in sys.dofs.free_dofs.iter().enumerate() {
            u[g] = s.u_free[i];
        }
        // The prescribed dofs: only the tendon end moves (1 mm per unit d along x).
        if let Some(ends) = sys.mesh.node_set("tendon_end") {
            for &n in ends {
                u[3 * n] = s.d;
            }
        }
        let load = myofem::assembly::Load {
            activation: s.activation.clone(),
            r0: s.r0.clone(),
            rate: None,
            inertia: None,
        };
        let (mut uv, mut ut) = (0.0, 0.0);
        for e in 0..sys.mesh.hexes.len() {
            let x = sys.element_x(e, &u);
            m = m.max((sys.refs[e].volume_ratio(&x) - 1.0).abs());
            if let Ok(o) =
                element_force_vol(sys, e, &x, &load, s.lambda[e], &sys.vol[e], &mut f, None)
            {
                uv += o.vol_energy;
                ut += (o.energy - o.vol_energy).abs() + o.vol_energy.abs();
            }
        }
        share = share.max(uv.abs() / ut.max(1e-300));
    }
    (m, share)
}

/// Re-runs the first `n` steps of `traj` on the full model and returns the largest
/// difference from the cached snapshots (the initial state and the steps) relative to
/// the largest cached displacement: a cache written by another version of the full model
/// shows up here.
fn cache_mismatch(cfg: &ModelConfig, traj: &Trajectory, n: usize, cached: &[Snapshot]) -> f64 {
    let short = Trajectory {
        inputs: traj.inputs.iter().take(n).cloned().collect(),
        ..traj.clone()
    };
    let mut now = Vec::new();
    if run_full(cfg, &short, Some(&mut now)).is_err() || cached.len() < now.len() {
        return f64::INFINITY;
    }
    let mut scale = 0.0f64;
    let mut diff = 0.0f64;
    for (a, b) in now.iter().zip(cached) {
        if a.u_free.len() != b.u_free.len() {
            return f64::INFINITY;
        }
        for (x, y) in a.u_free.iter().zip(&b.u_free) {
            scale = scale.max(y.abs());
            diff = diff.max((x - y).abs());
        }
        diff = diff.max((a.d - b.d).abs());
    }
    diff / scale.max(1e-300)
}

fn basis_elements(cfg: &ModelConfig) -> usize {
    myofem::model::Muscle::new(cfg)
        .map(|m| m.simulation().sys.mesh.hexes.len())
        .unwrap_or(0)
}
