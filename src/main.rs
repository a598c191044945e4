//! Command-line entry: a thin dispatcher over library functions.

use std::path::PathBuf;
use std::process::ExitCode;

const USAGE: &str = "usage: myofem <command>\n\ncommands:\n  fmu [--out DIR]   write MyoFEM.fmu (default DIR: target/fmu)";

fn fmu(args: &[String]) -> Result<(), String> {
    let mut out = PathBuf::from("target/fmu");
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = it.next().ok_or("--out needs a directory")?.into(),
            other => return Err(format!("fmu: unknown argument '{other}'\n{USAGE}")),
        }
    }
    let path = myofem::fmi::package::write_fmu(&out)?;
    println!("{}", path.display());
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let r = match args.first().map(String::as_str) {
        Some("fmu") => fmu(&args[1..]),
        _ => Err(USAGE.to_string()),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}
