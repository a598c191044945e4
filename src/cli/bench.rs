//! Run time against error: fixed scenes run at several fidelity settings, each compared
//! with a reference run (finer mesh, tight tolerance, small step). `myofem bench`
//! prints the table and writes it as CSV and JSON; `examples/plot_bench.py` draws the
//! Pareto plot (error against time).

use serde::{Deserialize, Serialize};
use std::time::Instant;

use myofem::model::{Inputs, ModelConfig, ModelError, Muscle};
use myofem::rom::TrainedRom;
use myofem::scenes::{max_rel_err, Scene, Setting, Trace};
use myofem::solver::linear::SparseCholesky;
use myofem::ta::ankle::mtu_length_mm;
/// One row of the run-time / error table.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BenchRow {
    pub scene: String,
    pub setting: String,
    pub mesh_level: u32,
    pub solver: String,
    pub integrator: String,
    pub max_step_s: f64,
    pub abs_tol_n: f64,
    pub wall_median_s: f64,
    pub runs: usize,
    pub realtime_factor: f64,
    pub iterations: u64,
    pub factorizations: u64,
    /// Largest |F − F_ref| over the trace, relative to max |F_ref|.
    pub force_error: f64,
    /// Largest |L − L_ref| over the trace, relative to max L_ref.
    pub fascicle_error: f64,
    /// Why the setting could not run the scene, if it could not.
    pub failure: Option<String>,
}

/// The solver column of the reduced models' rows.
const ROM_SOLVER: &str = "rom";

/// One row of the table: the median of `times` against `reference`; a setting that
/// failed the scene (`failure`) stays in the table with infinite errors and no time.
#[allow(clippy::too_many_arguments)]
fn row(
    scene: Scene,
    setting: &str,
    c: &ModelConfig,
    solver: String,
    mut times: Vec<f64>,
    runs: usize,
    trace: &Trace,
    reference: &Trace,
    failure: Option<String>,
) -> BenchRow {
    let (med, force_error, fascicle_error) = if failure.is_some() || times.is_empty() {
        let inf = [f64::INFINITY];
        (
            f64::NAN,
            max_rel_err(&inf, &reference.force),
            max_rel_err(&inf, &reference.fascicle),
        )
    } else {
        times.sort_by(f64::total_cmp);
        (
            times[times.len() / 2],
            max_rel_err(&trace.force, &reference.force),
            max_rel_err(&trace.fascicle, &reference.fascicle),
        )
    };
    // The reduced rows' solves stop at their own tolerance.
    let abs_tol_n = if solver == ROM_SOLVER {
        c.solver.reduced_abs_tol
    } else {
        c.solver.abs_tol
    };
    BenchRow {
        scene: scene.name().into(),
        setting: setting.into(),
        mesh_level: c.mesh_level,
        solver,
        integrator: c.time.integrator.to_string(),
        max_step_s: c.time.max_step,
        abs_tol_n,
        wall_median_s: med,
        runs,
        realtime_factor: scene.duration() / med,
        iterations: trace.work.iterations,
        factorizations: trace.work.factorizations,
        force_error,
        fascicle_error,
        failure,
    }
}

/// A trained reduced model run on the scene's inputs: tendon force and superficial
/// fascicle length per step, as [`Scene::run`] gives them for the full model (None for
/// the paper protocol, which the reduced model does not run).
pub fn rom_trace(
    scene: Scene,
    trained: &TrainedRom,
) -> Option<Result<(Trace, ModelConfig), ModelError>> {
    let (n, u) = scene.trace_inputs()?;
    let run = || -> Result<(Trace, ModelConfig), ModelError> {
        let cfg: ModelConfig = serde_json::from_str(&trained.config)
            .map_err(|e| ModelError::InvalidParameter(format!("reduced-model file: {e}")))?;
        let mut rom = trained.rom(&cfg)?;
        let h = 0.01;
        rom.initialize(&u(0.0))?;
        let mut tr = Trace::default();
        for k in 0..n {
            let t = k as f64 * h;
            rom.step(t, h, &u(t))?;
            tr.force.push(rom.tendon_force());
            tr.fascicle.push(rom.fascicle_lengths().0);
        }
        tr.work.steps = n as u64;
        tr.work.iterations = rom.work.iterations as u64;
        tr.work.factorizations = rom.work.tangents as u64;
        Ok((tr, cfg))
    };
    Some(run())
}

/// Runs `scene` at every setting (median of `runs` wall times) against `reference`, then
/// every trained reduced model of `roms` (name, model) on the same inputs.
pub fn bench_scene(
    scene: Scene,
    settings: &[Setting],
    reference: &Setting,
    roms: &[(String, TrainedRom)],
    runs: usize,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<BenchRow>, ModelError> {
    progress(&format!("{}: reference ({})", scene.name(), reference.name));
    let reference_trace = scene.run(&reference.config)?;
    let mut rows = Vec::new();
    for (name, trained) in roms {
        let mut times = Vec::new();
        let mut last = None;
        for i in 0..runs {
            progress(&format!("{}: {name} run {}/{runs}", scene.name(), i + 1));
            let t0 = Instant::now();
            let Some(r) = rom_trace(scene, trained) else {
                break;
            };
            times.push(t0.elapsed().as_secs_f64());
            last = Some(r);
        }
        let Some(r) = last else { continue };
        let (trace, c, failure) = match r {
            Ok((t, c)) => (t, c, None),
            Err(e) => {
                progress(&format!("{}: {name} failed: {e}", scene.name()));
                (
                    Trace::default(),
                    ModelConfig::default(),
                    Some(e.to_string()),
                )
            }
        };
        let n = times.len();
        rows.push(row(
            scene,
            name,
            &c,
            ROM_SOLVER.into(),
            times,
            n,
            &trace,
            &reference_trace,
            failure,
        ));
    }
    for s in settings {
        let mut times = Vec::new();
        let mut trace = Trace::default();
        let mut failure = None;
        for i in 0..runs {
            progress(&format!(
                "{}: {} run {}/{runs}",
                scene.name(),
                s.name,
                i + 1
            ));
            let t0 = Instant::now();
            match scene.run(&s.config) {
                Ok(t) => trace = t,
                Err(e) => {
                    // A setting that fails the scene is a result too: it stays in the
                    // table with infinite error.
                    progress(&format!("{}: {} failed: {e}", scene.name(), s.name));
                    failure = Some(e.to_string());
                    break;
                }
            }
            times.push(t0.elapsed().as_secs_f64());
        }
        let c = &s.config;
        rows.push(row(
            scene,
            &s.name,
            c,
            c.solver.kind.to_string(),
            times,
            runs,
            &trace,
            &reference_trace,
            failure,
        ));
    }
    Ok(rows)
}

/// The columns of the bench tables: text-table header, CSV name, text-table width (0: CSV
/// only), left aligned.
const COLUMNS: [(&str, &str, usize, bool); 14] = [
    ("scene", "scene", 16, true),
    ("setting", "setting", 22, true),
    ("level", "mesh_level", 5, false),
    ("solver", "solver", 8, false),
    ("integrator", "integrator", 12, false),
    ("dt_ms", "max_step_s", 7, false),
    ("tol_N", "abs_tol_n", 8, false),
    ("wall_s", "wall_median_s", 9, false),
    ("runs", "runs", 0, false),
    ("RT_x", "realtime_factor", 9, false),
    ("iters", "iterations", 7, false),
    ("facts", "factorizations", 7, false),
    ("F_err", "force_error", 9, false),
    ("L_err", "fascicle_error", 9, false),
];

/// The cells of one row, in the order of `COLUMNS`: as text-table text and as CSV text.
fn cells(r: &BenchRow) -> [(String, String); 14] {
    let both = |x: &dyn std::fmt::Display| (x.to_string(), x.to_string());
    [
        both(&r.scene),
        both(&r.setting),
        both(&r.mesh_level),
        both(&r.solver),
        both(&r.integrator),
        (
            format!("{:.2}", r.max_step_s * 1e3),
            r.max_step_s.to_string(),
        ),
        (format!("{:.0e}", r.abs_tol_n), r.abs_tol_n.to_string()),
        (
            format!("{:.3}", r.wall_median_s),
            r.wall_median_s.to_string(),
        ),
        both(&r.runs),
        (
            format!("{:.2}", r.realtime_factor),
            r.realtime_factor.to_string(),
        ),
        both(&r.iterations),
        both(&r.factorizations),
        (format!("{:.2e}", r.force_error), r.force_error.to_string()),
        (
            format!("{:.2e}", r.fascicle_error),
            r.fascicle_error.to_string(),
        ),
    ]
}

fn table_line<'a>(texts: impl Iterator<Item = &'a str>) -> String {
    let padded: Vec<String> = COLUMNS
        .iter()
        .zip(texts)
        .filter(|((.., w, _), _)| *w > 0)
        .map(|(&(.., w, left), t)| match left {
            true => format!("{t:<w$}"),
            false => format!("{t:>w$}"),
        })
        .collect();
    padded.join(" ") + "\n"
}

/// Text table of bench rows.
pub fn render(rows: &[BenchRow]) -> String {
    let mut s = table_line(COLUMNS.iter().map(|c| c.0));
    for r in rows {
        let c = cells(r);
        s += &table_line(c.iter().map(|(t, _)| t.as_str()));
    }
    s
}

/// CSV of bench rows.
pub fn csv(rows: &[BenchRow]) -> String {
    let names: Vec<&str> = COLUMNS.iter().map(|c| c.1).collect();
    let mut s = names.join(",") + "\n";
    for r in rows {
        let c: Vec<String> = cells(r).into_iter().map(|(_, v)| v).collect();
        s += &(c.join(",") + "\n");
    }
    s
}

/// Cost of the building blocks on one mesh level: assembly of the residual with and
/// without the tangent, numeric factorisation, solve (ms, median of `n` repetitions),
/// and Newton iterations per load step of a passive stretch in 2 mm steps.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct KernelRow {
    pub mesh_level: u32,
    pub hexes: usize,
    pub free_dofs: usize,
    pub matrix_nnz: usize,
    pub factor_nnz: usize,
    pub assemble_tangent_ms: f64,
    pub assemble_residual_ms: f64,
    pub factorize_ms: f64,
    pub solve_ms: f64,
    pub newton_iterations_per_load_step: f64,
}

fn median_ms(n: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..n)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[n / 2]
}

pub fn kernel_costs(level: u32, n: usize) -> Result<KernelRow, Box<dyn std::error::Error>> {
    let cfg = ModelConfig {
        mesh_level: level,
        ..ModelConfig::default()
    };
    let mut m = Muscle::new(&cfg)?;
    // A deformed, active state: +20°, then activation for 50 ms.
    let u = Inputs {
        mtu_length: mtu_length_mm(20.0) * 1e-3,
        mtu_velocity: 0.0,
        activation: 0.0,
        drives: vec![1.0, 1.0],
    };
    m.initialize(&u)?;
    let steps = m.last_report().substeps.max(1);
    let iters_per_step = m.last_report().iterations as f64 / steps as f64;
    for k in 0..5 {
        m.step(
            k as f64 * 0.01,
            0.01,
            &Inputs {
                activation: 0.5,
                ..u.clone()
            },
        )?;
    }
    // The kernels run on a copy of the muscle's system in that state, with a
    // factorisation of their own.
    let sim = m.simulation();
    let mut sys = sim.sys.clone();
    sys.parallel = false;
    let mut chol = SparseCholesky::new(&sys.pattern)?;
    let load = sim.static_load();
    let nf = sys.n_free();
    let mut r = vec![0.0; nf];
    let x = sim.u.clone();
    let t_k = median_ms(n, || {
        sys.evaluate(&x, &load, &mut r, true, None)
            .expect("evaluate");
    });
    let t_r = median_ms(n, || {
        sys.evaluate(&x, &load, &mut r, false, None)
            .expect("evaluate");
    });
    sys.evaluate(&x, &load, &mut r, true, None)?;
    let values = sys.values.clone();
    let t_f = median_ms(n, || {
        chol.factorize(&values).expect("factorize");
    });
    let t_s = median_ms(n, || {
        let mut b = r.clone();
        chol.solve(&mut b);
    });
    Ok(KernelRow {
        mesh_level: level,
        hexes: sys.mesh.hexes.len(),
        free_dofs: nf,
        matrix_nnz: sys.pattern.nnz(),
        factor_nnz: chol.factor_nnz().unwrap_or(0),
        assemble_tangent_ms: t_k,
        assemble_residual_ms: t_r,
        factorize_ms: t_f,
        solve_ms: t_s,
        newton_iterations_per_load_step: iters_per_step,
    })
}

pub fn render_kernels(rows: &[KernelRow]) -> String {
    const HEAD: [(&str, usize); 10] = [
        ("level", 5),
        ("hex8", 6),
        ("dofs", 7),
        ("nnz(K)", 9),
        ("nnz(L)", 10),
        ("assemble K", 12),
        ("residual", 12),
        ("factorize", 11),
        ("solve", 9),
        ("Newton/step", 11),
    ];
    let line = |cells: [String; 10]| {
        let padded: Vec<String> = cells
            .iter()
            .zip(HEAD)
            .map(|(c, (_, w))| format!("{c:>w$}"))
            .collect();
        padded.join(" ") + "\n"
    };
    let mut s = line(HEAD.map(|(h, _)| h.to_string()));
    let ms = |x: f64, digits: usize| format!("{x:.digits$} ms");
    for r in rows {
        s += &line([
            r.mesh_level.to_string(),
            r.hexes.to_string(),
            r.free_dofs.to_string(),
            r.matrix_nnz.to_string(),
            r.factor_nnz.to_string(),
            ms(r.assemble_tangent_ms, 2),
            ms(r.assemble_residual_ms, 2),
            ms(r.factorize_ms, 2),
            ms(r.solve_ms, 3),
            format!("{:.2}", r.newton_iterations_per_load_step),
        ]);
    }
    s
}
