//! Packs the FMU: `modelDescription.xml`, `binaries/linux64/MyoFEM.so`, `resources/`.

use std::io::Write;
use std::path::{Path, PathBuf};

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, ZipWriter};

use super::variables::{GUID, MODEL_DESCRIPTION_XML, VARIABLES};
use crate::model::ModelConfig;

const LIB_NAME: &str = "libmyofem.so";

/// The cdylib built with the running executable (`target/<profile>/libmyofem.so`; test
/// binaries in `target/<profile>/deps/` look one folder up).
fn find_library() -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate the executable: {e}"))?;
    let dir = exe
        .parent()
        .ok_or_else(|| format!("{} has no parent folder", exe.display()))?;
    let mut candidates = vec![dir.join(LIB_NAME)];
    if dir.file_name().is_some_and(|n| n == "deps") {
        if let Some(up) = dir.parent() {
            candidates.push(up.join(LIB_NAME));
        }
    }
    candidates
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .ok_or_else(|| {
            format!(
                "{} not found next to {} (build it first with `cargo build --release`)",
                LIB_NAME,
                exe.display()
            )
        })
}

fn readme() -> String {
    let mut s = String::from(
        "MyoFEM - finite-element model of the human tibialis anterior\n\
         (after Lemos, Rokne, Baranoski, Kawakami & Kurihara 2005), FMI 2.0 co-simulation.\n\n\
         Inputs: muscle-tendon length and velocity, activation, per-compartment drives.\n\
         Outputs: tendon force and stiffness, fascicle lengths and pennation angles,\n\
         solver diagnostics. SI units at the interface; material parameters in MPa, t/mm3.\n\
         default_config.json holds the default model configuration.\n\nVariables:\n",
    );
    for v in VARIABLES {
        s.push_str(&format!(
            "  {:<40} vr {:>3}  {:?} {}\n",
            v.name,
            v.vr,
            v.causality,
            if v.unit.is_empty() { "" } else { v.unit }
        ));
    }
    s
}

/// Writes `out_dir/MyoFEM.fmu` and returns its path.
pub fn write_fmu(out_dir: &Path) -> Result<PathBuf, String> {
    let lib_path = find_library()?;
    let lib =
        std::fs::read(&lib_path).map_err(|e| format!("cannot read {}: {e}", lib_path.display()))?;
    // The library must be the one this description belongs to.
    if !lib.windows(GUID.len()).any(|w| w == GUID.as_bytes()) {
        return Err(format!(
            "{} does not contain GUID {GUID}: it is stale, rebuild with `cargo build --release`",
            lib_path.display()
        ));
    }
    let config = serde_json::to_string_pretty(&ModelConfig::default())
        .map_err(|e| format!("cannot serialise the default config: {e}"))?;

    std::fs::create_dir_all(out_dir)
        .map_err(|e| format!("cannot create {}: {e}", out_dir.display()))?;
    let path = out_dir.join("MyoFEM.fmu");
    let tmp = out_dir.join("MyoFEM.fmu.partial");
    let file =
        std::fs::File::create(&tmp).map_err(|e| format!("cannot create {}: {e}", tmp.display()))?;
    let mut zip = ZipWriter::new(file);
    let opts = SimpleFileOptions::default().compression_method(CompressionMethod::Deflated);
    let readme = readme();
    let entries: [(&str, &[u8], u32); 4] = [
        (
            "modelDescription.xml",
            MODEL_DESCRIPTION_XML.as_bytes(),
            0o644,
        ),
        ("binaries/linux64/MyoFEM.so", &lib, 0o755),
        ("resources/README.txt", readme.as_bytes(), 0o644),
        ("resources/default_config.json", config.as_bytes(), 0o644),
    ];
    let zerr = |e: &dyn std::fmt::Display| format!("writing {}: {e}", tmp.display());
    for (name, data, mode) in entries {
        zip.start_file(name, opts.unix_permissions(mode))
            .map_err(|e| zerr(&e))?;
        zip.write_all(data).map_err(|e| zerr(&e))?;
    }
    zip.finish().map_err(|e| zerr(&e))?;
    std::fs::rename(&tmp, &path)
        .map_err(|e| format!("cannot move {} to {}: {e}", tmp.display(), path.display()))?;
    Ok(path)
}
