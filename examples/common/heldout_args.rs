//! Command-line helpers of the held-out studies (`heldout_reference`, `qs_tolerance`).

/// The value after `--name` in `args`, if the option is given (a missing value panics
/// with the option's name).
pub fn option(args: &[String], name: &str) -> Option<String> {
    args.iter().position(|a| a == name).map(|i| {
        args.get(i + 1)
            .unwrap_or_else(|| panic!("{name}: a value"))
            .clone()
    })
}

/// The held-out seeds: the first argument when it is not an option (e.g. `2001,2002`),
/// else those of `rom_heldout`, 2000–2003.
pub fn seeds(args: &[String]) -> Vec<u64> {
    args.first()
        .filter(|a| !a.starts_with("--"))
        .cloned()
        .unwrap_or_else(|| "2000,2001,2002,2003".into())
        .split(',')
        .map(|s| s.parse().expect("seed"))
        .collect()
}
