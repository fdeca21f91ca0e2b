//! A scenario file with `--set` overrides: the first line of the input holds the
//! overrides (separated by `;`), the rest is the file. The file is written to a
//! scratch directory and loaded the way `servo run FILE` loads it, so `base`
//! chains (to shipped scenarios or to the file itself) are followed too.
//! Loading must never panic: every input is a scenario or a typed error.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (first, file) = text.split_once('\n').unwrap_or(("", text));
    let overrides: Vec<String> = first
        .split(';')
        .filter(|s| !s.is_empty())
        .map(str::to_owned)
        .collect();
    let dir = std::env::temp_dir().join(format!("servo-fuzz-scenario-{}", std::process::id()));
    if std::fs::create_dir_all(&dir).is_err() {
        return;
    }
    let path = dir.join("fuzz.toml");
    if std::fs::write(&path, file).is_err() {
        return;
    }
    let _ = servo_scenario::load(path.to_str().unwrap_or("fuzz.toml"), &overrides);
});
