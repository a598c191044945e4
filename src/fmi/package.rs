//! Packs the FMU: `modelDescription.xml`, `binaries/linux64/MyoFEM.so` (stripped; its
//! debug info goes next to the `.fmu`, not into it), binaries of other platforms when
//! given, `documentation/index.html` and `resources/`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, ZipWriter};

use super::variables::{DOCUMENTATION_HTML, GUID, MODEL_DESCRIPTION_XML, VARIABLES};
use crate::model::ModelConfig;
use crate::ta::ankle;

/// The platforms of FMI 2.0 and the file name of the binary each expects.
pub const PLATFORMS: [(&str, &str); 6] = [
    ("linux64", "MyoFEM.so"),
    ("linux32", "MyoFEM.so"),
    ("win64", "MyoFEM.dll"),
    ("win32", "MyoFEM.dll"),
    ("darwin64", "MyoFEM.dylib"),
    ("darwin32", "MyoFEM.dylib"),
];

/// How to pack.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Folders laid out like the FMU's `binaries/` (`win64/MyoFEM.dll`,
    /// `darwin64/MyoFEM.dylib`, …), built on their own machines, packed next to the
    /// linux64 binary built here. Each binary must hold this description's GUID.
    pub binaries: Vec<PathBuf>,
    /// Keep the debug info in the packed binary (it is stripped by default).
    pub keep_debug_info: bool,
    /// The trained reduced models packed into `resources/rom/` (every `.rom` file and its
    /// `.rom.txt` report); `None`: the source tree's `rom/`.
    pub rom_dir: Option<PathBuf>,
}

/// The source tree's folder of shipped reduced models.
pub const SHIPPED_ROM_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/rom");

const LIB_NAME: &str = "libmyofem.so";

/// Why the FMU could not be written.
#[derive(Debug)]
pub enum PackageError {
    /// A file operation failed: what was being done, and on which path.
    Io {
        action: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    /// The running executable has no folder (cannot happen on a normal file system).
    NoFolder(PathBuf),
    /// `libmyofem.so` is not next to the executable.
    NoLibrary {
        exe: PathBuf,
    },
    /// The library holds another GUID: it was built from another description.
    StaleLibrary(PathBuf),
    /// `objcopy` could not be run, or failed.
    Objcopy {
        args: String,
        detail: String,
    },
    /// `--binaries DIR` names the linux64 folder, which is built here.
    Linux64Given(PathBuf),
    /// `--binaries`: a platform folder lacks its binary.
    MissingBinary {
        platform: String,
        path: PathBuf,
        source: std::io::Error,
    },
    /// A binary of another platform built from another description.
    OtherGuid(PathBuf),
    /// The same platform binary given twice.
    GivenTwice(String),
    /// `--binaries DIR` has no platform folder.
    NoPlatform(PathBuf),
    Config(serde_json::Error),
    /// A reduced-model file that cannot be read, or that was trained for no preset's
    /// model (mesh, geometry, materials changed since): the command that retrains it.
    BadRom {
        path: PathBuf,
        detail: String,
    },
    Zip {
        path: PathBuf,
        detail: String,
    },
}

impl std::fmt::Display for PackageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use PackageError::*;
        match self {
            Io {
                action,
                path,
                source,
            } => write!(f, "cannot {action} {}: {source}", path.display()),
            NoFolder(exe) => write!(f, "{} has no parent folder", exe.display()),
            NoLibrary { exe } => write!(
                f,
                "{LIB_NAME} not found next to {} (build it first with `cargo build --release`)",
                exe.display()
            ),
            StaleLibrary(p) => write!(
                f,
                "{} does not contain GUID {GUID}: it is stale, rebuild with `cargo build --release`",
                p.display()
            ),
            Objcopy { args, detail } => write!(f, "objcopy {args}: {detail}"),
            Linux64Given(d) => write!(
                f,
                "--binaries {}: linux64 is the binary built here; give other platforms only",
                d.display()
            ),
            MissingBinary {
                platform,
                path,
                source,
            } => write!(f, "--binaries: {platform} needs {}: {source}", path.display()),
            OtherGuid(p) => write!(
                f,
                "{} does not contain GUID {GUID}: it was built from another description",
                p.display()
            ),
            GivenTwice(name) => write!(f, "{name} given twice"),
            NoPlatform(d) => write!(
                f,
                "--binaries {}: no platform folder (win64, darwin64, …) with its MyoFEM binary",
                d.display()
            ),
            Config(e) => write!(f, "cannot serialise the default config: {e}"),
            BadRom { path, detail } => write!(f, "reduced model {}: {detail}", path.display()),
            Zip { path, detail } => write!(f, "writing {}: {detail}", path.display()),
        }
    }
}

impl std::error::Error for PackageError {}

/// `PackageError::Io` for `action` on `path`.
fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> PackageError {
    let path = path.to_path_buf();
    move |source| PackageError::Io {
        action,
        path,
        source,
    }
}

/// The cdylib built with the running executable (`target/<profile>/libmyofem.so`; test
/// binaries in `target/<profile>/deps/` look one folder up).
fn find_library() -> Result<PathBuf, PackageError> {
    let exe = std::env::current_exe().map_err(io("locate", Path::new("the executable")))?;
    let dir = exe
        .parent()
        .ok_or_else(|| PackageError::NoFolder(exe.clone()))?;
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
        .ok_or_else(|| PackageError::NoLibrary { exe: exe.clone() })
}

fn readme() -> String {
    let mut s = String::from(
        "MyoFEM - finite-element model of the human tibialis anterior\n\
         (after Lemos, Rokne, Baranoski, Kawakami & Kurihara 2005), FMI 2.0 co-simulation.\n\n\
         Inputs: muscle-tendon length and velocity, activation, per-compartment drives.\n\
         Outputs: tendon force and stiffness, fascicle lengths and pennation angles,\n\
         solver diagnostics. SI units at the interface; material parameters in MPa, t/mm3.\n\
         default_config.json holds the default model configuration, ankle_mtu_length.json\n\
         the ankle angle to muscle-tendon length table. ../documentation/index.html\n\
         describes every variable, the presets and the limits.\n\nVariables:\n",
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

/// `resources/ankle_mtu_length.json`: the ankle angle → L_MT and moment-arm table the model
/// uses (`crate::ta::ankle`), for importers that drive the FMU from an ankle angle.
pub fn ankle_table_json() -> String {
    let v = serde_json::json!({
        "description": "Tibialis anterior muscle-tendon length and moment arm against the ankle angle \
            (plantarflexion positive), OpenSim gait2392 geometry, subtalar angle 0. MyoFEM \
            interpolates it by a monotone piecewise cubic (PCHIP) and extrapolates linearly.",
        "theta_deg": ankle::THETA_DEG,
        "l_mt_mm": ankle::L_MT_MM,
        "moment_arm_mm": ankle::MOMENT_ARM_MM,
    });
    serde_json::to_string_pretty(&v).unwrap_or_default()
}

/// The library with its debug info moved to `debug_file` (`objcopy --only-keep-debug`,
/// then `--strip-debug --add-gnu-debuglink`, so that debuggers find it again).
fn stripped(lib: &Path, debug_file: &Path, work: &Path) -> Result<Vec<u8>, PackageError> {
    let run = |args: &[&std::ffi::OsStr]| -> Result<(), PackageError> {
        let fail = |detail: String| PackageError::Objcopy {
            args: format!("{args:?}"),
            detail,
        };
        let out = Command::new("objcopy").args(args).output().map_err(|e| {
            fail(format!(
                "cannot run objcopy (binutils) to strip the binary: {e}"
            ))
        })?;
        if out.status.success() {
            Ok(())
        } else {
            Err(fail(format!(
                "failed: {}",
                String::from_utf8_lossy(&out.stderr)
            )))
        }
    };
    let os = |p: &Path| p.as_os_str().to_owned();
    run(&["--only-keep-debug".as_ref(), &os(lib), &os(debug_file)])?;
    let link = format!("--add-gnu-debuglink={}", debug_file.display());
    run(&["--strip-debug".as_ref(), link.as_ref(), &os(lib), &os(work)])?;
    let b = std::fs::read(work).map_err(io("read", work))?;
    let _ = std::fs::remove_file(work);
    Ok(b)
}

/// The binaries of other platforms in `dirs`: (`binaries/<platform>/<file>`, bytes).
fn other_binaries(dirs: &[PathBuf]) -> Result<Vec<(String, Vec<u8>)>, PackageError> {
    let mut out: Vec<(String, Vec<u8>)> = Vec::new();
    for d in dirs {
        let entries = std::fs::read_dir(d).map_err(io("read --binaries", d))?;
        let mut found = 0;
        for e in entries.flatten() {
            let platform = e.file_name().to_string_lossy().into_owned();
            let Some(&(_, file)) = PLATFORMS.iter().find(|(p, _)| *p == platform) else {
                continue;
            };
            if platform == "linux64" {
                return Err(PackageError::Linux64Given(d.clone()));
            }
            let path = e.path().join(file);
            let bytes = match std::fs::read(&path) {
                Ok(b) => b,
                Err(source) => {
                    return Err(PackageError::MissingBinary {
                        platform,
                        path,
                        source,
                    })
                }
            };
            if !bytes.windows(GUID.len()).any(|w| w == GUID.as_bytes()) {
                return Err(PackageError::OtherGuid(path));
            }
            let name = format!("binaries/{platform}/{file}");
            if out.iter().any(|(n, _)| *n == name) {
                return Err(PackageError::GivenTwice(name));
            }
            out.push((name, bytes));
            found += 1;
        }
        if found == 0 {
            return Err(PackageError::NoPlatform(d.clone()));
        }
    }
    Ok(out)
}

/// The `.rom` files of `dir` and their reports, as (name in the FMU, bytes), each checked:
/// readable, and trained for the model (mesh, geometry, materials) of one of the presets,
/// or refused with the command that retrains it.
fn shipped_roms(dir: &Path) -> Result<Vec<(String, Vec<u8>)>, PackageError> {
    use crate::model::ModelConfig;
    use crate::params::Fidelity;
    use crate::rom::{model_hash, TrainedRom};
    let paths = crate::rom::file::rom_files(dir).map_err(io("read the reduced models in", dir))?;
    let presets: Vec<(Fidelity, u64)> = Fidelity::ALL
        .into_iter()
        .map(|f| (f, model_hash(&ModelConfig::preset(f))))
        .collect();
    let mut out = Vec::new();
    for p in paths {
        let bytes = std::fs::read(&p).map_err(io("read", &p))?;
        let bad = |detail: String| PackageError::BadRom {
            path: p.clone(),
            detail,
        };
        let t = TrainedRom::from_bytes(&bytes).map_err(|e| bad(e.to_string()))?;
        if !presets.iter().any(|&(_, h)| h == t.hash) {
            let command = t
                .report
                .lines()
                .find_map(|l| l.strip_prefix("command: "))
                .unwrap_or("myofem train-rom");
            return Err(bad(format!(
                "trained for model hash {:016x}, which is no preset's model now ({}): the mesh, \
                 geometry or materials changed since; retrain it with `{command}`",
                t.hash,
                presets
                    .iter()
                    .map(|(f, h)| format!("{f} {h:016x}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let name = p
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let report = p.with_file_name(format!("{name}.txt"));
        if let Ok(text) = std::fs::read(&report) {
            out.push((format!("resources/rom/{name}.txt"), text));
        }
        out.push((format!("resources/rom/{name}"), bytes));
    }
    Ok(out)
}

/// Writes `out_dir/MyoFEM.fmu` (and, stripped out of it, `out_dir/MyoFEM.so.debug`) and
/// returns its path.
pub fn write_fmu(out_dir: &Path) -> Result<PathBuf, PackageError> {
    write_fmu_with(out_dir, &Options::default())
}

/// [`write_fmu`] with options.
pub fn write_fmu_with(out_dir: &Path, opts: &Options) -> Result<PathBuf, PackageError> {
    let lib_path = find_library()?;
    let lib = std::fs::read(&lib_path).map_err(io("read", &lib_path))?;
    // The library must be the one this description belongs to.
    if !lib.windows(GUID.len()).any(|w| w == GUID.as_bytes()) {
        return Err(PackageError::StaleLibrary(lib_path));
    }
    let others = other_binaries(&opts.binaries)?;
    let rom_dir = opts
        .rom_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from(SHIPPED_ROM_DIR));
    let roms = shipped_roms(&rom_dir)?;
    let config =
        serde_json::to_string_pretty(&ModelConfig::default()).map_err(PackageError::Config)?;

    std::fs::create_dir_all(out_dir).map_err(io("create", out_dir))?;
    let lib = if opts.keep_debug_info {
        lib
    } else {
        let debug = out_dir.join("MyoFEM.so.debug");
        stripped(&lib_path, &debug, &out_dir.join("MyoFEM.so.stripped"))?
    };
    let path = out_dir.join("MyoFEM.fmu");
    let tmp = out_dir.join("MyoFEM.fmu.partial");
    let file = std::fs::File::create(&tmp).map_err(io("create", &tmp))?;
    let mut zip = ZipWriter::new(file);
    let zopts = SimpleFileOptions::default().compression_method(CompressionMethod::Deflated);
    let readme = readme();
    let ankle = ankle_table_json();
    let mut entries: Vec<(String, &[u8], u32)> = vec![
        (
            "modelDescription.xml".into(),
            MODEL_DESCRIPTION_XML.as_bytes(),
            0o644,
        ),
        ("binaries/linux64/MyoFEM.so".into(), &lib, 0o755),
    ];
    for (name, bytes) in &others {
        entries.push((name.clone(), bytes, 0o755));
    }
    entries.extend([
        (
            "documentation/index.html".into(),
            DOCUMENTATION_HTML.as_bytes(),
            0o644,
        ),
        ("resources/README.txt".into(), readme.as_bytes(), 0o644),
        (
            "resources/default_config.json".into(),
            config.as_bytes(),
            0o644,
        ),
        (
            "resources/ankle_mtu_length.json".into(),
            ankle.as_bytes(),
            0o644,
        ),
    ]);
    for (name, bytes) in &roms {
        entries.push((name.clone(), bytes, 0o644));
    }
    let zerr = |e: &dyn std::fmt::Display| PackageError::Zip {
        path: tmp.clone(),
        detail: e.to_string(),
    };
    for (name, data, mode) in entries {
        zip.start_file(name, zopts.unix_permissions(mode))
            .map_err(|e| zerr(&e))?;
        zip.write_all(data).map_err(|e| zerr(&e))?;
    }
    zip.finish().map_err(|e| zerr(&e))?;
    std::fs::rename(&tmp, &path).map_err(io("move into place", &tmp))?;
    Ok(path)
}
