//! Command-line entry: a thin dispatcher over library functions.

mod cli;

use std::error::Error;
use std::path::PathBuf;
use std::process::ExitCode;

/// A command's failure: the library's typed errors, or a message about the arguments.
type CliResult<T> = Result<T, Box<dyn Error>>;

const USAGE: &str = "usage: myofem <command>

commands:
  fmu [--out DIR] [--binaries DIR]... [--rom DIR] [--keep-debug-info] [--no-reference]
                       write DIR/MyoFEM.fmu (default DIR: target/fmu) with the linux64
                       binary built here, stripped (its debug info in DIR/MyoFEM.so.debug),
                       and the cross-check files DIR/MyoFEM_{in,ref}.csv, MyoFEM_ref.opt
                       (the gait-like cycle). --binaries DIR packs DIR/<platform>/MyoFEM.*
                       (win64/MyoFEM.dll, darwin64/MyoFEM.dylib, built on their own
                       machines from the same sources) as binaries/<platform>/ too.
                       The trained reduced models (model.order = reduced) of --rom DIR
                       (default: the source tree's rom/) go to resources/rom/; one
                       trained for no preset's model is refused with its training command
  paper [OPTIONS]      run the paper's three TA experiments natively and print the
                       results next to the targets
      --fidelity F     fast | default | reference: preset of mesh level, solver,
                       integrator, internal step and tolerance (default: default)
      --level N        mesh level 0..3 (default 1, 824 hex8)
      --solver S       newton | broyden (default newton)
      --integrator I   houbolt | quasistatic (default houbolt)
      --max-step S     largest internal time step in s (default: the preset's; 1/300 for default)
      --step-tol MM    local error tolerance of the internal steps in mm
                       (time.tolerance; 0: fixed steps)
      --abs-tol N      absolute residual tolerance in N (default 0.001)
      --json FILE      also write the results as JSON
      --vtu DIR        also write VTU files (passive states, every step of the a = 1
                       isometric run) with .pvd series into DIR
      --config FILE    start from a ModelConfig JSON file (see resources/default_config.json)
                       Whatever the order of the options: --config is the base,
                       --fidelity replaces the preset's fields of it, and --level,
                       --solver, --integrator, --max-step, --step-tol, --abs-tol override
                       both.
  bench [--runs N] [--scenes paper,gait,step] [--settings NAME,..|none] [--rom FILE[@TOL],..] [--out DIR]
                       run time against error over fidelity settings; writes DIR/bench.csv,
                       DIR/bench.json (default DIR: results/bench); --settings runs only the
                       named ones (none: only the reduced models); --rom adds a row per
                       trained reduced model (`train-rom`) on the gait and step scenes,
                       FILE@TOL with error-controlled steps of TOL mm (time.tolerance)
  stress [--level N] [--random-steps N (1000)] [--seed S] [--out DIR]
                       long stability checks (activation jumps, 0.1–5 m/s, steps 1e-5–0.1 s,
                       the whole length range, random input sequences) on level N
                       (default 1); prints the table, writes DIR/stress.json (default
                       DIR: results/stress); exit status 1 if a check fails
  convergence [--levels 0,1,2,3] [--directions] [--lopt] [--config FILE] [--out DIR] [--from JSON]
                       mesh-convergence study: passive and MVC states at +20° and +30°,
                       compartments, observed order and Richardson estimate; --directions
                       also refines level 1 in one direction at a time, --lopt sweeps
                       L_opt over the optimum-angle range; --from re-analyses the levels of
                       an earlier run's JSON and runs only the --levels it lacks; writes DIR/convergence.{txt,json}
                       and, with .venv present, DIR/convergence.png (default DIR:
                       docs/convergence)
  envelope [--presets fast,default,reference] [--reduced P,..] [--tiny P,..] [--no-continuation]
           [--residual-search] [--start-pressure] [--fibre-damping B] [--step-tol MM]
           [--random-steps N (2000)] [--seed S] [--out DIR]
                       stability map: one step with an activation change (0 → a, a → 0,
                       0.9 → 0.1) over lengths, MTU velocities −1…1 m/s and steps 1–20 ms,
                       per preset (those in --reduced, default: default, on a smaller
                       grid, those in --tiny, default: reference, on the reported case
                       only); then random release-while-moving sequences; prints the
                       table, writes DIR/envelope.{txt,csv,json} (default DIR:
                       results/envelope); --no-continuation measures the method without
                       the within-step relaxation and continuation, --residual-search
                       with Newton's line search on |R| on every step (the earlier one),
                       --start-pressure with the start's geometric pressure in the
                       tangent on steps without inertia too (the earlier method),
                       --fibre-damping with materials.fibre_damping = B on the presets,
                       --step-tol with time.tolerance = MM (error-controlled steps)
  train-rom [MODEL OPTIONS] [--trajectories N (4)] [--duration S (1.5)] [--seed S]
            [--modes K (30)] [--pressure-modes KP (10)] [--ecsw-tol T (1e-2)]
            [--frequencies LO,HI (0.2,1.5: Hz of the MTU length sinusoids)] [--out FILE]
                       train a reduced-order model of the configuration (the model options
                       of `paper`: --config, --fidelity, --level, …) on random trajectories
                       of the full model; prints each stage and its cost, then the reduced
                       model against the full one on the gait-like cycle (held out: never
                       trained on); writes FILE (default results/rom/model.rom) and its
                       report FILE.txt
  bench-kernels        time per assembly, factorisation and solve, Newton iterations per
                       load step, on the default (824 hex8) and finest (6368 hex8) meshes";

/// Model configuration from the common command-line options. The order of the options
/// does not matter: the `--config` file (or the default configuration) is the base, a
/// `--fidelity` preset is applied to it, then `--level`, `--solver`, `--integrator`,
/// `--max-step`, `--step-tol` and `--abs-tol`.
fn config_from(args: &[String]) -> CliResult<(myofem::model::ModelConfig, Vec<(String, String)>)> {
    use myofem::params::{Fidelity, IntegratorKind, SolverKind};
    let (mut file, mut fidelity, mut level, mut solver, mut integrator) =
        (None, None, None, None, None);
    let (mut max_step, mut abs_tol, mut step_tol): (Option<f64>, Option<f64>, Option<f64>) =
        (None, None, None);
    let mut rest = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = || it.next().cloned().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--config" => file = Some(val()?),
            "--fidelity" => {
                fidelity = Some(
                    val()?
                        .parse::<Fidelity>()
                        .map_err(|e| format!("--fidelity: {e}"))?,
                )
            }
            "--level" => level = Some(val()?.parse().map_err(|e| format!("--level: {e}"))?),
            "--max-step" => {
                max_step = Some(val()?.parse().map_err(|e| format!("--max-step: {e}"))?)
            }
            "--abs-tol" => abs_tol = Some(val()?.parse().map_err(|e| format!("--abs-tol: {e}"))?),
            "--step-tol" => {
                step_tol = Some(val()?.parse().map_err(|e| format!("--step-tol: {e}"))?)
            }
            "--solver" => {
                solver = Some(
                    val()?
                        .parse::<SolverKind>()
                        .map_err(|e| format!("--solver: {e}"))?,
                )
            }
            "--integrator" => {
                integrator = Some(
                    val()?
                        .parse::<IntegratorKind>()
                        .map_err(|e| format!("--integrator: {e}"))?,
                )
            }
            other if other.starts_with("--") => rest.push((other.to_string(), val()?)),
            other => return Err(format!("unexpected argument '{other}'\n{USAGE}").into()),
        }
    }
    let mut cfg = match file {
        Some(path) => {
            let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
            serde_json::from_str(&text).map_err(|e| format!("{path}: {e}"))?
        }
        None => myofem::model::ModelConfig::default(),
    };
    if let Some(f) = fidelity {
        cfg.apply_fidelity(f);
    }
    if let Some(l) = level {
        cfg.mesh_level = l;
    }
    if let Some(s) = solver {
        cfg.solver.kind = s;
    }
    if let Some(i) = integrator {
        cfg.time.integrator = i;
    }
    if let Some(h) = max_step {
        cfg.time.max_step = h;
    }
    if let Some(t) = step_tol {
        cfg.time.tolerance = t;
    }
    if let Some(t) = abs_tol {
        cfg.solver.abs_tol = t;
    }
    cfg.validate()?;
    Ok((cfg, rest))
}

/// A one-line progress bar on stderr.
fn progress_bar(label: &'static str) -> impl FnMut(usize, usize, &str) {
    let t0 = std::time::Instant::now();
    move |done, total, what| {
        let w = 30;
        let fill = (w * done).checked_div(total).unwrap_or(w);
        eprint!(
            "\r{label} [{}{}] {done}/{total} {:>6.1} s  {what:<28}",
            "#".repeat(fill),
            ".".repeat(w - fill),
            t0.elapsed().as_secs_f64()
        );
        if done == total {
            eprintln!();
        }
    }
}

fn paper(args: &[String]) -> CliResult<()> {
    let (cfg, rest) = config_from(args)?;
    let (mut json, mut vtu) = (None, None);
    for (k, v) in rest {
        match k.as_str() {
            "--json" => json = Some(PathBuf::from(v)),
            "--vtu" => vtu = Some(PathBuf::from(v)),
            o => return Err(format!("paper: unknown option '{o}'\n{USAGE}").into()),
        }
    }
    let res = myofem::experiments::run_paper(&cfg, &mut progress_bar("paper"))?;
    print!("{}", cli::paper_table::render_table(&res));
    println!(
        "wall time {:.2} s ({} steps, {} Newton iterations, {} factorisations); the paper needed 11 h (Newton) / 5 h (secant)",
        res.wall_time_s, res.work.steps, res.work.iterations, res.work.factorizations
    );
    if let Some(p) = json {
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
        }
        // The results, and the table rows with their targets and sources.
        let mut v = serde_json::to_value(&res)?;
        v["table"] = serde_json::to_value(cli::paper_table::table(&res))?;
        let text = serde_json::to_string_pretty(&v)?;
        std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))?;
        println!("results written to {}", p.display());
    }
    if let Some(d) = vtu {
        for p in cli::vtu_series::write_vtu_series(&cfg, &d)? {
            println!("VTU series {}", p.display());
        }
    }
    Ok(())
}

fn fmu(args: &[String]) -> CliResult<()> {
    let mut out = PathBuf::from("target/fmu");
    let mut opts = myofem::fmi::package::Options::default();
    let mut reference = true;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = it.next().ok_or("--out needs a directory")?.into(),
            "--binaries" => opts
                .binaries
                .push(it.next().ok_or("--binaries needs a directory")?.into()),
            "--keep-debug-info" => opts.keep_debug_info = true,
            "--rom" => opts.rom_dir = Some(it.next().ok_or("--rom needs a directory")?.into()),
            "--no-reference" => reference = false,
            other => return Err(format!("fmu: unknown argument '{other}'\n{USAGE}").into()),
        }
    }
    let path = myofem::fmi::package::write_fmu_with(&out, &opts)?;
    println!("{}", path.display());
    if reference {
        for p in myofem::fmi::crosscheck::write_cross_check(&out)? {
            println!("{}", p.display());
        }
    }
    Ok(())
}

fn bench(args: &[String]) -> CliResult<()> {
    use cli::bench::{bench_scene, csv, render};
    use myofem::params::Fidelity;
    use myofem::scenes::{Scene, Setting};
    let (mut runs, mut out) = (3usize, PathBuf::from("results/bench"));
    let mut scenes = vec![Scene::ActivationStep, Scene::Gait, Scene::Paper];
    let mut roms = Vec::new();
    let mut only: Option<Vec<String>> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = || it.next().cloned().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--runs" => runs = val()?.parse().map_err(|e| format!("--runs: {e}"))?,
            "--out" => out = val()?.into(),
            "--settings" => {
                only = Some(
                    val()?
                        .split(',')
                        .filter(|v| !v.is_empty() && *v != "none")
                        .map(String::from)
                        .collect(),
                )
            }
            "--rom" => {
                for item in val()?.split(',') {
                    // FILE or FILE@TOL: TOL (mm) the reduced model's time.tolerance.
                    let (f, tol) = match item.split_once('@') {
                        Some((f, t)) => {
                            let tol: f64 = t.parse().map_err(|_| {
                                format!("--rom {item}: '{t}' is not a tolerance in mm")
                            })?;
                            if !(tol.is_finite() && tol >= 0.0) {
                                return Err(
                                    format!("--rom {item}: the tolerance must be ≥ 0").into()
                                );
                            }
                            (f, Some(tol))
                        }
                        None => (item, None),
                    };
                    let path = PathBuf::from(f);
                    let mut trained = myofem::rom::TrainedRom::read(&path)?;
                    let stem = path.file_stem().map_or(f.into(), |s| s.to_string_lossy());
                    let mut name = format!("rom {stem}");
                    if let Some(tol) = tol {
                        let mut cfg: myofem::model::ModelConfig =
                            serde_json::from_str(&trained.config)?;
                        cfg.time.tolerance = tol;
                        trained.config = serde_json::to_string(&cfg)?;
                        name = format!("rom {stem} tol {tol} mm");
                    }
                    roms.push((name, trained));
                }
            }
            "--scenes" => {
                scenes = val()?
                    .split(',')
                    .map(|s| match s {
                        "paper" => Ok(Scene::Paper),
                        "gait" => Ok(Scene::Gait),
                        "step" => Ok(Scene::ActivationStep),
                        o => Err(format!("--scenes: unknown '{o}' (paper, gait, step)")),
                    })
                    .collect::<Result<_, _>>()?
            }
            o => return Err(format!("bench: unknown argument '{o}'\n{USAGE}").into()),
        }
    }
    let reference = Setting::preset(Fidelity::Reference);
    let mut rows = Vec::new();
    for sc in scenes {
        let mut settings = myofem::scenes::settings_for(sc);
        if let Some(names) = &only {
            if let Some(n) = names
                .iter()
                .find(|n| !settings.iter().any(|s| &s.name == *n))
            {
                return Err(format!(
                    "bench: no setting '{n}' (settings: {})",
                    settings
                        .iter()
                        .map(|s| s.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
                .into());
            }
            settings.retain(|s| names.contains(&s.name));
        }
        // The paper protocol is long: one timed run of it.
        let n = if sc == Scene::Paper { 1 } else { runs };
        rows.extend(bench_scene(
            sc,
            &settings,
            &reference,
            &roms,
            n,
            &mut |what| eprintln!("bench: {what}"),
        )?);
        print!("{}", render(&rows));
        // Written after every scene, so that a long run leaves its results as it goes.
        std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
        std::fs::write(out.join("bench.csv"), csv(&rows))?;
        let json = serde_json::to_string_pretty(&rows)?;
        std::fs::write(out.join("bench.json"), json)?;
    }
    println!("written {}/bench.csv and bench.json", out.display());
    Ok(())
}

fn stress(args: &[String]) -> CliResult<()> {
    let mut cfg = myofem::model::ModelConfig::default();
    let (mut n, mut seed, mut out) = (
        1000usize,
        0x9E37_79B9_7F4A_7C15u64,
        PathBuf::from("results/stress"),
    );
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = || it.next().cloned().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--level" => cfg.mesh_level = val()?.parse().map_err(|e| format!("--level: {e}"))?,
            "--random-steps" => n = val()?.parse().map_err(|e| format!("--random-steps: {e}"))?,
            "--seed" => seed = val()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--out" => out = val()?.into(),
            o => return Err(format!("stress: unknown argument '{o}'\n{USAGE}").into()),
        }
    }
    cfg.validate()?;
    let rows = cli::stress::run_all(&cfg, n, seed, &mut |r| {
        eprintln!("stress: {} done in {:.1} s", r.check, r.wall_s)
    })?;
    print!("{}", cli::stress::render(&rows));
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let json = serde_json::to_string_pretty(&rows)?;
    std::fs::write(out.join("stress.json"), json)?;
    println!("written {}/stress.json", out.display());
    match rows.iter().filter(|r| r.failure.is_some()).count() {
        0 => Ok(()),
        k => Err(format!("stress: {k} check(s) failed").into()),
    }
}

fn convergence(args: &[String]) -> CliResult<()> {
    use cli::convergence_table::render;
    use myofem::convergence::{analyse, lopt_sweep, run_level};
    let flags = ["--directions", "--lopt"];
    let valued: Vec<String> = args
        .iter()
        .filter(|a| !flags.contains(&a.as_str()))
        .cloned()
        .collect();
    let (cfg, rest) = config_from(&valued)?;
    let mut levels: Vec<u32> = vec![0, 1, 2, 3];
    let mut levels_given = false;
    let (mut directions, mut lopt) = (false, false);
    let mut out = PathBuf::from("docs/convergence");
    let mut from: Option<PathBuf> = None;
    for (k, v) in rest {
        match k.as_str() {
            "--levels" => {
                levels = v
                    .split(',')
                    .map(|x| x.trim().parse().map_err(|e| format!("--levels: {e}")))
                    .collect::<Result<_, _>>()?;
                levels_given = true;
            }
            "--out" => out = PathBuf::from(v),
            "--from" => from = Some(PathBuf::from(v)),
            o => return Err(format!("convergence: unknown option '{o}'\n{USAGE}").into()),
        }
    }
    for a in args {
        directions |= a == "--directions";
        lopt |= a == "--lopt";
    }
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut bar = progress_bar("convergence");
    let mut done = 0;
    let mut rows = Vec::new();
    let mut have: Vec<u32> = Vec::new();
    if let Some(f) = &from {
        // The levels of an earlier run (its JSON) are re-analysed instead of run again;
        // with --levels, the listed levels it lacks are run and added.
        let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)?;
        rows = serde_json::from_value(v["study"]["levels"].clone())?;
        have = rows
            .iter()
            .map(|r: &myofem::convergence::LevelResult| {
                r.label.trim_start_matches('L').parse::<u32>()
            })
            .collect::<Result<_, _>>()?;
        if !levels_given {
            levels = have.clone();
        }
    }
    let missing: Vec<u32> = levels
        .iter()
        .copied()
        .filter(|l| !have.contains(l))
        .collect();
    let total = missing.len() + if directions { 5 } else { 0 } + usize::from(lopt);
    for &l in &missing {
        bar(done, total, &format!("level {l}"));
        let mut c = cfg.clone();
        c.mesh_level = l;
        c.divisions = None;
        rows.push(run_level(&c, &format!("L{l}")).map_err(|e| e.to_string())?);
        have.push(l);
        done += 1;
    }
    // Rows in the order of --levels (levels of the JSON not listed are dropped).
    let mut ordered = Vec::new();
    for &l in &levels {
        let i = have
            .iter()
            .position(|&h| h == l)
            .expect("every listed level was run or read");
        ordered.push(rows[i].clone());
    }
    let rows = ordered;
    let study = analyse(rows, &levels);
    let mut text = format!(
        "Mesh convergence (quasi-static MVC: activation ramped to 1 in 10 steps, held until the force settles), levels {levels:?}; \
         order and Richardson from the three finest (n_y = {:?}, h ∝ 1/n_y)\n\n{}",
        study.n_y,
        render(&study)
    );
    let mut json = serde_json::json!({ "study": study });
    if directions {
        use myofem::ta::geometry::Divisions;
        let base = Divisions::of_level(1)?;
        let mut dirs = Vec::new();
        let doubled = |pick: fn(&mut Divisions) -> &mut usize| {
            let mut d = base;
            *pick(&mut d) *= 2;
            d
        };
        let variants = [
            ("L1", base),
            ("2×n_s", doubled(|d| &mut d.n_s)),
            ("2×n_y", doubled(|d| &mut d.n_y)),
            ("2×n_z", doubled(|d| &mut d.n_z)),
            ("2×n_t", doubled(|d| &mut d.n_t)),
        ];
        for (name, d) in variants {
            bar(done, total, &format!("directions {name}"));
            let mut c = cfg.clone();
            c.divisions = Some(d);
            dirs.push(run_level(&c, name).map_err(|e| e.to_string())?);
            done += 1;
        }
        let d = analyse(dirs, &[1; 5]);
        text.push_str(&format!(
            "\nOne direction at a time from level 1 (n_s, n_y, n_z, n_t = {}, {}, {}, {})\n\n{}",
            base.n_s,
            base.n_y,
            base.n_z,
            base.n_t,
            render(&myofem::convergence::Study {
                richardson: Vec::new(),
                ..d.clone()
            })
        ));
        json["directions"] = serde_json::to_value(&d.levels).map_err(|e| e.to_string())?;
    }
    if lopt {
        bar(done, total, "L_opt sweep");
        let thetas = [10.0, cfg.geometry.opt_theta_deg, 15.0];
        let rows = lopt_sweep(&cfg, &thetas).map_err(|e| e.to_string())?;
        done += 1;
        text.push_str(&format!(
            "\nF_AB at +30° against L_opt (level {}; L_opt = passive fascicle length at the \
             optimum angle, Raiteri et al. 2023: 10–15° plantar flexion)\n\n{:>12}{:>12}{:>12}\n",
            cfg.mesh_level, "θ_opt (°)", "L_opt (mm)", "F_AB (N)"
        ));
        for (t, l, f) in &rows {
            text.push_str(&format!("{t:>12.1}{l:>12.2}{f:>12.2}\n"));
        }
        json["lopt"] = serde_json::to_value(&rows).map_err(|e| e.to_string())?;
    }
    bar(done, total, "done");
    eprintln!();
    print!("{text}");
    std::fs::write(out.join("convergence.txt"), &text).map_err(|e| e.to_string())?;
    let j = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    std::fs::write(out.join("convergence.json"), j).map_err(|e| e.to_string())?;
    println!(
        "written {0}/convergence.txt, {0}/convergence.json",
        out.display()
    );
    let py = PathBuf::from(".venv/bin/python");
    if py.exists() {
        let png = out.join("convergence.png");
        let st = std::process::Command::new(&py)
            .arg("examples/plot_convergence.py")
            .arg(out.join("convergence.json"))
            .arg(&png)
            .status()
            .map_err(|e| format!("plot: {e}"))?;
        if !st.success() {
            return Err("plot_convergence.py failed".into());
        }
    } else {
        println!("no .venv: run tools/venv.sh, then .venv/bin/python examples/plot_convergence.py {}/convergence.json {}/convergence.png", out.display(), out.display());
    }
    Ok(())
}

fn envelope(args: &[String]) -> CliResult<()> {
    use cli::envelope::{csv, render, sweep, Grid};
    use myofem::params::Fidelity;
    let mut presets = Fidelity::ALL.to_vec();
    let mut reduced = vec![Fidelity::Default];
    let mut tiny = vec![Fidelity::Reference];
    let (mut continuation, mut out) = (true, PathBuf::from("results/envelope"));
    let mut potential_search = true;
    let mut edits = cli::envelope::Edits::default();
    let (mut n, mut seed) = (2000usize, 0x5EED_1234_u64);
    let list = |v: String| -> Result<Vec<Fidelity>, String> {
        v.split(',')
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<Fidelity>().map_err(|e| e.to_string()))
            .collect()
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = || it.next().cloned().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--presets" => presets = list(val()?)?,
            "--reduced" => reduced = list(val()?)?,
            "--tiny" => tiny = list(val()?)?,
            "--no-continuation" => continuation = false,
            "--residual-search" => potential_search = false,
            "--start-pressure" => edits.start_pressure = true,
            "--fibre-damping" => {
                edits.fibre_damping = Some(
                    val()?
                        .parse()
                        .map_err(|e| format!("--fibre-damping: {e}"))?,
                )
            }
            "--step-tol" => {
                edits.step_tol = Some(val()?.parse().map_err(|e| format!("--step-tol: {e}"))?)
            }
            "--random-steps" => n = val()?.parse().map_err(|e| format!("--random-steps: {e}"))?,
            "--seed" => seed = val()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--out" => out = val()?.into(),
            o => return Err(format!("envelope: unknown argument '{o}'\n{USAGE}").into()),
        }
    }
    if presets.is_empty() && n == 0 {
        return Err("envelope: nothing to run (--presets is empty and --random-steps 0)".into());
    }
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut rows = Vec::new();
    let mut text = String::new();
    for p in presets {
        let grid = if tiny.contains(&p) {
            Grid::tiny()
        } else if reduced.contains(&p) {
            Grid::reduced()
        } else {
            Grid::full()
        };
        let t0 = std::time::Instant::now();
        rows.extend(
            sweep(
                p,
                &grid,
                continuation,
                potential_search,
                &edits,
                &mut progress_bar_owned(p.name()),
            )
            .map_err(|e| e.to_string())?,
        );
        eprintln!(
            "envelope: {} in {:.1} s",
            p.name(),
            t0.elapsed().as_secs_f64()
        );
        text = render(&rows);
        // Written after every preset, so that a long run leaves its results as it goes.
        std::fs::write(out.join("envelope.txt"), &text).map_err(|e| e.to_string())?;
        std::fs::write(out.join("envelope.csv"), csv(&rows)).map_err(|e| e.to_string())?;
        let json = serde_json::to_string_pretty(&rows).map_err(|e| e.to_string())?;
        std::fs::write(out.join("envelope.json"), json).map_err(|e| e.to_string())?;
    }
    if n > 0 {
        let cfg = myofem::model::ModelConfig::preset(Fidelity::Fast);
        let row = cli::stress::release_sequence(&cfg, n, seed, continuation)
            .map_err(|e| e.to_string())?;
        let r = cli::stress::render(std::slice::from_ref(&row));
        text += &format!("\nrandom release-while-moving sequence, preset fast\n{r}");
        std::fs::write(out.join("envelope.txt"), &text).map_err(|e| e.to_string())?;
        std::fs::write(
            out.join("random.json"),
            serde_json::to_string_pretty(&row).map_err(|e| e.to_string())?,
        )
        .map_err(|e| e.to_string())?;
    }
    print!("{text}");
    println!("written {}/envelope.txt, .csv, .json", out.display());
    Ok(())
}

/// [`progress_bar`] for a label known at run time.
fn progress_bar_owned(label: &str) -> impl FnMut(usize, usize) {
    let label: &'static str = Box::leak(label.to_string().into_boxed_str());
    let mut bar = progress_bar(label);
    move |done, total| bar(done, total, "")
}

fn bench_kernels() -> CliResult<()> {
    let rows = [1, 3]
        .iter()
        .map(|&l| cli::bench::kernel_costs(l, 21))
        .collect::<Result<Vec<_>, _>>()?;
    print!("{}", cli::bench::render_kernels(&rows));
    Ok(())
}

fn train_rom(args: &[String]) -> CliResult<()> {
    use myofem::rom::file::{train, TrainOptions};
    use myofem::rom::train::{gait_trajectory, max_rel_err, run_full, run_rom};
    let (cfg, rest) = config_from(args)?;
    let mut opts = TrainOptions::default();
    let mut out = PathBuf::from("results/rom/model.rom");
    for (k, v) in rest {
        let bad = |e: &dyn std::fmt::Display| format!("{k}: {e}");
        match k.as_str() {
            "--trajectories" => opts.trajectories = v.parse().map_err(|e| bad(&e))?,
            "--duration" => opts.duration = v.parse().map_err(|e| bad(&e))?,
            "--seed" => opts.seed = v.parse().map_err(|e| bad(&e))?,
            "--modes" => opts.modes = v.parse().map_err(|e| bad(&e))?,
            "--pressure-modes" => opts.pressure_modes = v.parse().map_err(|e| bad(&e))?,
            "--ecsw-tol" => opts.ecsw_tol = v.parse().map_err(|e| bad(&e))?,
            "--frequencies" => {
                let (lo, hi) = v.split_once(',').ok_or_else(|| bad(&"give LO,HI in Hz"))?;
                let (lo, hi): (f64, f64) = (
                    lo.trim().parse().map_err(|e| bad(&e))?,
                    hi.trim().parse().map_err(|e| bad(&e))?,
                );
                if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo <= hi) {
                    return Err(bad(&format!("need 0 < LO <= HI, got {lo}, {hi}")).into());
                }
                opts.frequencies = (lo, hi);
            }
            "--out" => out = PathBuf::from(v),
            o => return Err(format!("train-rom: unknown option '{o}'\n{USAGE}").into()),
        }
    }
    if !(opts.duration > 0.0 && opts.modes > 0 && opts.ecsw_tol > 0.0) {
        return Err("train-rom: --duration, --modes and --ecsw-tol must be positive".into());
    }
    eprintln!(
        "train-rom: mesh level {}, {} trajectories of {} s, {} + {} modes, ECSW tol {:e}",
        cfg.mesh_level,
        opts.trajectories,
        opts.duration,
        opts.modes,
        opts.pressure_modes,
        opts.ecsw_tol
    );
    let trained = train(&cfg, &opts, &mut |s| eprintln!("train-rom: {s}"))?;
    // Held out: the gait-like cycle, on fixed internal steps for both models.
    let mut fixed = cfg.clone();
    fixed.time.tolerance = 0.0;
    let h = 0.01;
    let gait = gait_trajectory(h);
    let full = run_full(&fixed, &gait, None)?;
    let mut rom = trained.rom(&fixed)?;
    let red = run_rom(&mut rom, &gait)?;
    let n = red.force.len().max(1) as f64;
    let fe = max_rel_err(&red.force, &full.force);
    let check = format!(
        "held-out gait cycle (1 s, 100 steps of 10 ms): tendon force {:.2} % off the full model \
         (max |F − F_full| / max |F_full|), {:.2} ms per step against {:.2} ms \
         ({:.2}× / {:.2}× real time){}",
        100.0 * fe,
        1e3 * red.step_wall_s / n,
        1e3 * full.step_wall_s / n,
        n * h / red.step_wall_s.max(1e-12),
        n * h / full.step_wall_s.max(1e-12),
        [("reduced", &red.failure), ("full", &full.failure)]
            .iter()
            .filter_map(|(w, f)| f.as_ref().map(|f| format!("; {w} run stopped: {f}")))
            .collect::<String>()
    );
    eprintln!("train-rom: {check}");
    let mut trained = trained;
    trained.report.push_str(&check);
    trained.report.push('\n');
    trained
        .report
        .push_str(&format!("command: myofem train-rom {}\n", args.join(" ")));
    if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    trained.write(&out)?;
    let report = PathBuf::from(format!("{}.txt", out.display()));
    std::fs::write(&report, &trained.report).map_err(|e| format!("{}: {e}", report.display()))?;
    print!("{}", trained.report);
    println!("written {} and {}", out.display(), report.display());
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `--help` / `-h` anywhere (also after a command): the usage on stdout, success.
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!("{USAGE}");
        return ExitCode::SUCCESS;
    }
    let r = match args.first().map(String::as_str) {
        Some("fmu") => fmu(&args[1..]),
        Some("paper") => paper(&args[1..]),
        Some("bench") => bench(&args[1..]),
        Some("bench-kernels") => bench_kernels(),
        Some("stress") => stress(&args[1..]),
        Some("convergence") => convergence(&args[1..]),
        Some("envelope") => envelope(&args[1..]),
        Some("train-rom") => train_rom(&args[1..]),
        _ => Err(USAGE.into()),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}
