//! An installed or moved binary: the shipped scenarios and arm travel inside it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh directory for this test.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("servo25d-e2e-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `binary` in `cwd` with an empty cache home, so nothing is found from an earlier run.
fn run_in(binary: &Path, cwd: &Path, cache: &Path, args: &[&str]) -> Output {
    Command::new(binary)
        .args(args)
        .current_dir(cwd)
        .env("XDG_CACHE_HOME", cache)
        .output()
        .expect("the copied servo runs")
}

#[test]
fn a_copied_binary_runs_the_default_scenario_from_elsewhere() {
    let root = scratch("install");
    let bin = root.join("bin");
    let elsewhere = root.join("elsewhere");
    let cache = root.join("cache");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::create_dir_all(&elsewhere).unwrap();
    let servo = bin.join("servo");
    std::fs::copy(env!("CARGO_BIN_EXE_servo"), &servo).unwrap();

    let out = run_in(
        &servo,
        &elsewhere,
        &cache,
        &["run", "default", "--json", "--set", "duration_s=2.0"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Two seconds are too short to converge: a timeout, exit 1, with a summary.
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect(&stderr);
    assert_eq!(summary["scenario"], "default");
    assert_eq!(summary["stop_reason"], "timeout");
    // The arm it ran is the embedded copy, written under the cache home.
    assert!(
        std::fs::read_dir(cache.join("servo25d")).unwrap().count() == 1,
        "the shipped files were not written under XDG_CACHE_HOME"
    );

    let out = run_in(&servo, &elsewhere, &cache, &["scenario", "list"]);
    let names = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(names.lines().any(|l| l == "default") && names.lines().any(|l| l == "mount-80"));
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn an_exported_scenario_runs_as_the_shipped_one() {
    let root = scratch("export");
    let cache = root.join("cache");
    let dir = root.join("mine");
    let servo = Path::new(env!("CARGO_BIN_EXE_servo"));
    let out = run_in(
        servo,
        &root,
        &cache,
        &["scenario", "export", "latency-drops", dir.to_str().unwrap()],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for file in ["latency-drops.toml", "default.toml", "servo_arm.urdf"] {
        assert!(dir.join(file).is_file(), "{file} not exported");
    }
    let summary = |scenario: &str| {
        let out = run_in(
            servo,
            &root,
            &cache,
            &["run", scenario, "--json", "--set", "duration_s=1.0"],
        );
        let summary: serde_json::Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&out.stderr)));
        // Everything but the wall clock is the run's own.
        crate::without_wall_clock(summary)
    };
    let exported = dir.join("latency-drops.toml");
    assert_eq!(
        summary(exported.to_str().unwrap()),
        summary("latency-drops")
    );
    std::fs::remove_dir_all(root).unwrap();
}
