//! Writes the level-0 TA mesh as a VTU file with its tissue, compartment and fibre fields,
//! plus the mesh itself as JSON next to it (`<out>.json`) for checking the file.
//!
//! `cargo run --release --example write_vtu_demo -- <out.vtu> [level] [--three-heads]`

use myofem::ta::{build_ta, TaParams};

use cli::vtu::{mesh_frame, write_vtu};

/// The binary's VTU writer.
#[allow(dead_code)]
#[path = "../src/cli"]
mod cli {
    pub mod vtu;
}

fn fail(e: impl std::fmt::Display) -> ! {
    eprintln!("{e}");
    std::process::exit(1)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first() else {
        eprintln!("usage: write_vtu_demo <out.vtu> [level] [--three-heads]");
        std::process::exit(2);
    };
    let level = match args.get(1).filter(|a| !a.starts_with("--")) {
        Some(a) => a
            .parse()
            .unwrap_or_else(|_| fail(format!("level '{a}' must be 0, 1, 2 or 3"))),
        None => 0,
    };
    let three_heads = args.iter().any(|a| a == "--three-heads");
    let ta = build_ta(level, three_heads, &TaParams::default()).unwrap_or_else(|e| fail(e));
    let frame = mesh_frame(&ta.mesh, &ta.mesh.nodes).unwrap_or_else(|e| fail(e));
    write_vtu(out, &frame).unwrap_or_else(|e| fail(e));
    let json = serde_json::to_string(&ta.mesh).expect("mesh serialises");
    std::fs::write(format!("{out}.json"), json)
        .unwrap_or_else(|e| fail(format!("cannot write {out}.json: {e}")));
    println!(
        "{out}: {} points, {} hex8 (level {level})",
        ta.mesh.nodes.len(),
        ta.mesh.hexes.len()
    );
}
