//! `servo bench --quick`: every figure of the speed table (the simulator's,
//! the rendered camera's, the sweep's throughput), with its spread and the
//! machine, as `servo.bench/1` JSON and as the README's markdown table.

use serde_json::Value;

use crate::servo;

#[test]
fn a_quick_bench_prints_every_figure_with_its_spread_and_the_machine() {
    let output = servo(&["bench", "--quick", "--json"]);
    assert_eq!(output.status.code(), Some(0), "{output:?}");
    let report: Value = serde_json::from_slice(&output.stdout).expect("one JSON object");
    assert_eq!(report["schema"], "servo.bench/1");
    assert_eq!(report["scenario"], "default");
    assert!(report["machine"]["cores"].as_u64().unwrap() >= 1);
    assert!(!report["machine"]["cpu"].as_str().unwrap().is_empty());
    let mut figures = vec![
        &report["physics_step_us"],
        &report["closed_loop_tick_us"],
        &report["ik_tick_us"],
        &report["real_time_factor"],
        &report["render_and_detect_ms"],
        &report["rendered_real_time_factor"],
        &report["sweep"]["one_core_episodes_per_s"],
        &report["sweep"]["all_cores_episodes_per_s"],
        &report["sweep"]["speedup"],
    ];
    assert_eq!(report["rendered_scenario"], "rendered");
    assert_eq!(report["sweep"]["episodes"], 4);
    assert_eq!(
        report["sweep"]["cores"].as_u64(),
        report["machine"]["cores"].as_u64()
    );
    let vision = report["vision"].as_array().unwrap();
    let points: Vec<u64> = vision
        .iter()
        .map(|v| v["points"].as_u64().unwrap())
        .collect();
    assert_eq!(points, [4, 8, 16]);
    for v in vision {
        figures.push(&v["update_us"]);
        figures.push(&v["first_frame_us"]);
    }
    for f in figures {
        let x = |k: &str| f[k].as_f64().unwrap_or_else(|| panic!("{k} in {f}"));
        assert!(
            x("min") > 0.0 && x("min") <= x("median") && x("median") <= x("max"),
            "{f}"
        );
    }

    let table = servo(&["bench", "--quick"]);
    let text = String::from_utf8(table.stdout).unwrap();
    assert!(text.starts_with("machine: "), "{text}");
    assert!(text.contains("load average at start"), "{text}");
    assert!(
        text.contains("| physics step of the arm alone, us |"),
        "{text}"
    );
    assert!(text.contains("| real-time factor of `default`"), "{text}");
    assert!(
        text.contains("| render plus detect, one 640x480 frame of `rendered`"),
        "{text}"
    );
    assert!(text.contains("| sweep speedup, "), "{text}");
}
