//! The command line: `--help` after any command prints the usage and succeeds; a wrong
//! argument fails with a message naming it.

use std::process::Command;

fn myofem(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_myofem"))
        .args(args)
        .output()
        .expect("the myofem binary runs")
}

#[test]
fn help_after_a_command_prints_the_usage() {
    for args in [&["--help"][..], &["paper", "--help"], &["envelope", "-h"]] {
        let out = myofem(args);
        assert!(out.status.success(), "{args:?}: {:?}", out.status);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("paper [OPTIONS]") && text.contains("envelope"),
            "{args:?}: {text}"
        );
    }
}

#[test]
fn an_unknown_argument_is_named_in_the_error() {
    let out = myofem(&["envelope", "--no-such-option"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown argument '--no-such-option'"), "{err}");
    let out = myofem(&["envelope", "--fibre-damping", "lots"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--fibre-damping"));
}
