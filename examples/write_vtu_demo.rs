//! Writes the level-0 TA mesh as a VTU file with its tissue, compartment and fibre fields,
//! plus the mesh itself as JSON next to it (`<out>.json`) for checking the file.
//!
//! `cargo run --release --example write_vtu_demo -- <out.vtu> [level] [--three-heads]`

use myofem::io::{write_vtu, Field, VtuFrame};
use myofem::mesh::Mesh;
use myofem::ta::{build_ta, TaParams};

/// Cell fields: `material` (Tissue::id), `compartment` (−1 for passive tissue), `fibre`.
pub fn mesh_frame(m: &Mesh) -> VtuFrame {
    VtuFrame {
        points: m.nodes.clone(),
        cells: m.hexes.iter().map(|h| h.nodes).collect(),
        point_fields: Vec::new(),
        cell_fields: vec![
            Field::new(
                "material",
                1,
                m.hexes.iter().map(|h| h.tissue.id() as f64).collect(),
            ),
            Field::new(
                "compartment",
                1,
                m.hexes
                    .iter()
                    .map(|h| h.compartment.map_or(-1.0, |c| c as f64))
                    .collect(),
            ),
            Field::new("fibre", 3, m.hexes.iter().flat_map(|h| h.fibre).collect()),
        ],
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first() else {
        eprintln!("usage: write_vtu_demo <out.vtu> [level] [--three-heads]");
        std::process::exit(2);
    };
    let level = args
        .get(1)
        .filter(|a| !a.starts_with("--"))
        .map(|a| a.parse().expect("level must be 0..3"))
        .unwrap_or(0);
    let three_heads = args.iter().any(|a| a == "--three-heads");
    let ta = build_ta(level, three_heads, &TaParams::default()).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1);
    });
    if let Err(e) = write_vtu(out, &mesh_frame(&ta.mesh)) {
        eprintln!("{e}");
        std::process::exit(1);
    }
    let json = serde_json::to_string(&ta.mesh).expect("mesh serialises");
    std::fs::write(format!("{out}.json"), json).expect("cannot write the JSON mesh");
    println!(
        "{out}: {} points, {} hex8 (level {level})",
        ta.mesh.nodes.len(),
        ta.mesh.hexes.len()
    );
}
