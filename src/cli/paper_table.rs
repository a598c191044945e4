//! The paper's results table: each quantity next to its SPEC §3 target and the paper's
//! value (`myofem paper`).

use myofem::experiments::{PaperResults, Sample};

/// One row of the results table: quantity, value, target text, paper value, pass.
#[derive(serde::Serialize)]
pub struct Row {
    pub quantity: String,
    pub value: String,
    pub target: String,
    pub paper: String,
    pub pass: Option<bool>,
}

/// The results next to the targets of SPEC §3.
pub fn table(r: &PaperResults) -> Vec<Row> {
    let mut rows = Vec::new();
    let mut row = |q: &str, v: String, t: &str, p: &str, pass: Option<bool>| {
        rows.push(Row {
            quantity: q.into(),
            value: v,
            target: t.into(),
            paper: p.into(),
            pass,
        })
    };
    let f = r.compartments.both.tendon_force_n;
    row(
        "tendon force +30°, a = 1 (N)",
        format!("{f:.2}"),
        "281.42 ± 10 % (in vivo)",
        "270.16",
        Some((f - 281.42).abs() <= 28.142),
    );
    let fa = r.compartments.deep_only.tendon_force_n;
    let fb = r.compartments.superficial_only.tendon_force_n;
    row(
        "F_A deep half only (N)",
        format!("{fa:.2}"),
        "175.70 ± 15 %",
        "175.70",
        Some((fa - 175.70).abs() <= 0.15 * 175.70),
    );
    row(
        "F_B superficial half only (N)",
        format!("{fb:.2}"),
        "170.98 ± 15 %",
        "170.98",
        Some((fb - 170.98).abs() <= 0.15 * 170.98),
    );
    let c = &r.compartments;
    row(
        "passive force +30° P (N)",
        format!("{:.2}", c.passive_force_n),
        "—",
        "—",
        None,
    );
    row(
        "F_nl on active forces (N)",
        format!("{:.2}", c.f_nl_active_n),
        "< 0",
        "—",
        Some(c.f_nl_active_n < 0.0),
    );
    row(
        "F_nl on total forces (N)",
        format!("{:.2}", c.f_nl_total_n),
        "(< 0 for any model)",
        "−76.52",
        None,
    );
    if let Some(p20) = r.passive.iter().find(|p| p.theta_deg == 20.0) {
        let ls = p20.out.fascicle_superficial_length_m * 1e3;
        let ld = p20.out.fascicle_deep_length_m * 1e3;
        let ps = p20.out.fascicle_superficial_pennation_rad.to_degrees();
        let pd = p20.out.fascicle_deep_pennation_rad.to_degrees();
        row(
            "rest fascicle, superficial, 20° (mm)",
            format!("{ls:.1}"),
            "90 ± 7",
            "—",
            Some((ls - 90.0).abs() <= 7.0),
        );
        row(
            "rest fascicle, deep, 20° (mm)",
            format!("{ld:.1}"),
            "90 ± 7",
            "—",
            Some((ld - 90.0).abs() <= 7.0),
        );
        row(
            "rest pennation, superficial, 20° (deg)",
            format!("{ps:.2}"),
            "10 ± 1",
            "—",
            Some((ps - 10.0).abs() <= 1.0),
        );
        row(
            "rest pennation, deep, 20° (deg)",
            format!("{pd:.2}"),
            "10 ± 1",
            "—",
            Some((pd - 10.0).abs() <= 1.0),
        );
    }
    if let (Some(a), Some(b)) = (r.passive.first(), r.passive.last()) {
        let stroke = (b.mtu_length_m - a.mtu_length_m) * 1e3;
        row(
            "passive MTU stroke −10° → +30° (mm)",
            format!("{stroke:.1}"),
            "28 ± 2",
            "—",
            Some((stroke - 28.0).abs() <= 2.0),
        );
    }
    let verr = r
        .passive
        .iter()
        .map(|p| p.out.volume_error)
        .chain(r.isometric.iter().map(|p| p.out.volume_error))
        .fold(0.0f64, f64::max);
    row(
        "max element volume error |J − 1|",
        format!("{verr:.1e}"),
        "≤ 1e-3",
        "—",
        Some(verr <= 1e-3),
    );
    // Fascicles in contraction: rest → MVC, both halves, against Ito et al. (1998) at +20°
    // (90 ± 7 → 76 ± 7 mm, 10 ± 1 → 12 ± 1°; deep and superficial not separated).
    let rest_mvc = [
        (
            20.0,
            r.passive.iter().find(|p| p.theta_deg == 20.0),
            Some(&r.mvc_20),
        ),
        (
            30.0,
            r.passive.iter().find(|p| p.theta_deg == 30.0),
            r.isometric.last().map(|p| &p.out),
        ),
    ];
    for (theta, rest, mvc) in rest_mvc {
        let (Some(rest), Some(mvc)) = (rest, mvc) else {
            continue;
        };
        if mvc.tendon_force_n == 0.0 {
            continue;
        }
        let rest = &rest.out;
        let lit = theta == 20.0;
        for (half, l0, l1, a0, a1) in [
            (
                "superficial",
                rest.fascicle_superficial_length_m,
                mvc.fascicle_superficial_length_m,
                rest.fascicle_superficial_pennation_rad,
                mvc.fascicle_superficial_pennation_rad,
            ),
            (
                "deep",
                rest.fascicle_deep_length_m,
                mvc.fascicle_deep_length_m,
                rest.fascicle_deep_pennation_rad,
                mvc.fascicle_deep_pennation_rad,
            ),
        ] {
            let dl = (l1 - l0) * 1e3;
            row(
                &format!("fascicle change rest → MVC, {half}, {theta:+.0}° (mm)"),
                format!("{dl:.1} ({:+.1} %)", 100.0 * (l1 / l0 - 1.0)),
                if lit {
                    "−14 (90 → 76, Ito 1998)"
                } else {
                    "< 0 (shortens)"
                },
                "Fig. 9",
                Some(dl < 0.0),
            );
            let da = (a1 - a0).to_degrees();
            row(
                &format!("pennation change rest → MVC, {half}, {theta:+.0}° (deg)"),
                format!("{da:+.2}"),
                if lit {
                    "+2 (10 → 12, Ito 1998)"
                } else {
                    "> 0 (rises)"
                },
                "Fig. 9",
                Some(da > 0.0),
            );
        }
        row(
            &format!("tendon elongation / apo strain at MVC, {theta:+.0}° (mm / %)"),
            format!(
                "{:.1} / {:.1}",
                mvc.tendon_elongation_m * 1e3,
                100.0 * mvc.aponeurosis_central_strain
            ),
            "2.5 % / 7 % at 530 N (M&P 2000)",
            "—",
            None,
        );
    }
    // Regional architecture at rest: deep − superficial half, against the ultrasound of
    // Martin-Rodriguez et al. (2023, J Anat, doi:10.1111/joa.13864; 109 adults,
    // both regions of the TA at rest): the deep region is thicker (men +1.9 mm, women
    // +3.4 mm) and more pennate (+1.1°, +2.2°), the fascicle length similar in both.
    // Half thickness = L sin α of the representative fascicle.
    if let Some(rest) = r.passive.iter().find(|p| p.theta_deg == 20.0) {
        let o = &rest.out;
        let (ls, ld) = (
            o.fascicle_superficial_length_m * 1e3,
            o.fascicle_deep_length_m * 1e3,
        );
        let (a_s, a_d) = (
            o.fascicle_superficial_pennation_rad,
            o.fascicle_deep_pennation_rad,
        );
        let dt = ld * a_d.sin() - ls * a_s.sin();
        let da = (a_d - a_s).to_degrees();
        let dl = 100.0 * (ld / ls - 1.0);
        row(
            "rest +20°, deep − superficial: thickness (mm) / pennation (deg)",
            format!("{dt:+.1} / {da:+.1}"),
            "+1.9…+3.4 / +1.1…+2.2 (MR 2023)",
            "—",
            Some(dt > 0.0 && da > 0.0),
        );
        row(
            "rest +20°, deep / superficial fascicle length (%)",
            format!("{dl:+.1}"),
            "similar (MR 2023)",
            "—",
            Some(dl.abs() < 5.0),
        );
    }
    // force (N) / L_s, L_d (mm) / α_s, α_d (deg) of one sample
    let geometry = |o: &Sample| {
        format!(
            "{:.1} / {:.1}, {:.1} / {:.1}, {:.1}",
            o.tendon_force_n,
            o.fascicle_superficial_length_m * 1e3,
            o.fascicle_deep_length_m * 1e3,
            o.fascicle_superficial_pennation_rad.to_degrees(),
            o.fascicle_deep_pennation_rad.to_degrees()
        )
    };
    const COLUMNS: &str = "force (N) / L_s, L_d (mm) / α_s, α_d (deg)";
    for p in &r.isometric {
        let q = format!("isometric a = {:.1}: {COLUMNS}", p.activation);
        row(&q, geometry(&p.out), "prediction", "Fig. 9", None);
    }
    for p in &r.passive {
        let q = format!("passive {:+.0}°: {COLUMNS}", p.theta_deg);
        row(&q, geometry(&p.out), "—", "Fig. 8", None);
    }
    rows
}

/// Plain-text rendering of [`table`].
pub fn render_table(r: &PaperResults) -> String {
    let rows = table(r);
    let w = rows
        .iter()
        .map(|r| r.quantity.chars().count())
        .max()
        .unwrap_or(10);
    let wv = rows
        .iter()
        .map(|r| r.value.chars().count())
        .max()
        .unwrap_or(10);
    let mut s = format!(
        "{:<w$}  {:<wv$}  {:<24}  {:<8}  result\n",
        "quantity", "value", "target", "paper"
    );
    for r in rows {
        let pass = match r.pass {
            Some(true) => "PASS",
            Some(false) => "MISS",
            None => "",
        };
        s += &format!(
            "{:<w$}  {:<wv$}  {:<24}  {:<8}  {pass}\n",
            r.quantity, r.value, r.target, r.paper
        );
    }
    s
}
