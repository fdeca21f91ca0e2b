//! `servo sweep`, `servo sweep merge`, `servo report` and `servo run --episode`:
//! resuming after a kill, shards (explicit, Slurm, Kubernetes) against the
//! unsharded run, bad --vary, the manifest check, the Parquet file read
//! back (against the all-in-memory table, and each id once), one writer per
//! directory, and the same sweep run through the library (`servo-batch`),
//! stopped by its flag and resumed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;
use servo_sweep::store::{Manifest, MANIFEST_SCHEMA};

use crate::servo;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("servo-e2e-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A small sweep: short kinematic episodes, two laws, a mount rotation and a tie.
const SET: [&str; 3] = ["mode=\"kinematic\"", "duration_s=2.0", "teach_frames=10"];
const VARY: [&str; 2] = ["mount=rotation(0,60)", "camera.noise_px=uniform(0,0.5)"];
const CONTROLLERS: [&str; 2] = [
    "robust,controller.theta_0_max_deg=ref(mount.angle_deg)+5",
    "ibvs,controller.z_guess_m=0.45",
];
const SEED: u64 = 5;

/// The small sweep's `servo sweep` arguments.
fn sweep_args(out: &Path, runs: &str) -> Vec<String> {
    let seed = SEED.to_string();
    let mut args = vec!["sweep", "default", "--runs", runs, "--seed", &seed];
    for (flag, values) in [
        ("--set", &SET[..]),
        ("--vary", &VARY),
        ("--controller", &CONTROLLERS),
    ] {
        for value in values {
            args.extend([flag, *value]);
        }
    }
    args.push("--out");
    args.iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect()
}

/// The small sweep's manifest, as a front end other than the command line builds it.
fn manifest(runs: u64) -> Manifest {
    let strings = |values: &[&str]| values.iter().map(|s| s.to_string()).collect();
    Manifest {
        schema: MANIFEST_SCHEMA.to_owned(),
        servo_version: env!("CARGO_PKG_VERSION").to_owned(),
        scenario: "default".to_owned(),
        runs,
        seed: SEED,
        set: strings(&SET),
        vary: strings(&VARY),
        controllers: strings(&CONTROLLERS),
        shard: None,
    }
}

/// The small sweep with dynamic episodes (about 0.2 s each), slow enough on
/// one thread for a test to act while it runs.
fn dynamic_args(out: &Path, runs: &str) -> Vec<String> {
    let mut a = sweep_args(out, runs);
    let mode = a.iter().position(|s| s == "mode=\"kinematic\"").unwrap();
    a[mode] = "mode=\"dynamic\"".into();
    a
}

fn run_ok(args: &[String], envs: &[(&str, &str)]) -> std::process::Output {
    let output = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(args)
        .envs(envs.iter().copied())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("servo runs");
    assert_eq!(
        output.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// The records of a sweep directory by id, with the wall-clock fields removed.
fn records(dir: &Path) -> Vec<(u64, Value)> {
    std::fs::read_to_string(dir.join("episodes.jsonl"))
        .expect("episodes.jsonl")
        .lines()
        .map(|line| {
            let mut record: Value = serde_json::from_str(line).expect("a JSON line");
            record["summary"] = crate::without_wall_clock(record["summary"].take());
            (record["id"].as_u64().expect("an id"), record)
        })
        .collect()
}

/// Each id exactly once, then the records in id order.
fn by_id(records: Vec<(u64, Value)>) -> BTreeMap<u64, Value> {
    let mut out = BTreeMap::new();
    for (id, record) in records {
        assert!(
            out.insert(id, record).is_none(),
            "episode {id} appears twice"
        );
    }
    out
}

#[test]
fn a_killed_sweep_rerun_gives_the_uninterrupted_results_each_id_once() {
    let (whole, killed) = (temp("whole"), temp("killed"));
    // Dynamic episodes on one thread, so that the kill lands mid-way.
    let args = |out: &Path| dynamic_args(out, "8");
    run_ok(&args(&whole), &[]);
    let expected = by_id(records(&whole));
    assert_eq!(expected.len(), 16);

    let at_kill = crate::killed_after_three_lines(&args(&killed), &killed.join("episodes.jsonl"));
    assert!(
        at_kill < 16,
        "the kill came after the end ({at_kill} lines)"
    );

    let output = run_ok(&args(&killed), &[]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("16 of 16 episodes"), "{stdout}");
    assert!(stdout.contains(&format!("{at_kill} earlier")), "{stdout}");
    assert_eq!(by_id(records(&killed)), expected);
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&killed);
}

#[test]
fn three_shards_explicit_slurm_and_kubernetes_merge_into_the_unsharded_run() {
    let base = temp("shards");
    let whole = base.join("whole");
    run_ok(&sweep_args(&whole, "9"), &[]);
    let shard = |name: &str| base.join(name);
    let mut first = sweep_args(&shard("s0"), "9");
    first.extend(["--shard".into(), "0/3".into()]);
    run_ok(&first, &[]);
    let auto = |name: &str, envs: &[(&str, &str)]| {
        let mut a = sweep_args(&shard(name), "9");
        a.extend(["--shard".into(), "auto".into()]);
        run_ok(&a, envs);
    };
    // A Slurm array `--array=1-5:2`: task 3 is the second task, index 1.
    auto(
        "s1",
        &[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ],
    );
    auto(
        "s2",
        &[("JOB_COMPLETION_INDEX", "2"), ("SERVO_SHARD_COUNT", "3")],
    );
    let parts: Vec<BTreeMap<u64, Value>> = ["s0", "s1", "s2"]
        .iter()
        .map(|s| by_id(records(&shard(s))))
        .collect();
    for (i, part) in parts.iter().enumerate() {
        assert!(
            part.keys().all(|id| id % 3 == i as u64),
            "shard {i}: {:?}",
            part.keys()
        );
    }
    let union: Vec<(u64, Value)> = parts.into_iter().flatten().collect();
    let expected = by_id(records(&whole));
    assert_eq!(expected.len(), 18);
    assert_eq!(by_id(union), expected);

    let merged = base.join("merged");
    let dirs: Vec<String> = ["s0", "s1", "s2"]
        .iter()
        .map(|s| shard(s).display().to_string())
        .collect();
    let mut merge = vec!["sweep".to_owned(), "merge".to_owned()];
    merge.extend(dirs.iter().cloned());
    merge.extend(["--out".to_owned(), merged.display().to_string()]);
    let output = run_ok(&merge, &[]);
    assert!(String::from_utf8_lossy(&output.stdout).contains("18 of 18 episodes"));
    assert_eq!(by_id(records(&merged)), expected);

    // The report reads the shards together, and pairs two laws case by case
    // (the score's duration from the sweep's scenario and its --sets).
    let report = base.join("report");
    let mut args = vec!["report".to_owned()];
    args.extend(dirs);
    args.extend(["--out".to_owned(), report.display().to_string()]);
    args.extend(["--pair".to_owned(), "robust,ibvs".to_owned()]);
    run_ok(&args, &[]);
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("18 of 18 episodes finished."), "{md}");
    assert!(
        md.contains("\nrobust | 9 |") && md.contains("\nibvs | 9 |"),
        "{md}"
    );
    assert!(md.contains("## Paired comparisons"), "{md}");
    assert!(md.contains("\nrobust | ibvs | 9 | "), "{md}");
    for png in [
        "converged_vs_angle.png",
        "time_to_converge_vs_angle.png",
        "final_error_histogram.png",
        "fov_losses_vs_angle.png",
    ] {
        let bytes = std::fs::read(report.join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{png}");
    }
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn an_episode_reruns_alone_to_the_same_summary() {
    let out = temp("episode");
    run_ok(&sweep_args(&out, "3"), &[]);
    let expected = by_id(records(&out));
    for id in [0u64, 5] {
        let spec = format!("{}:{id}", out.display());
        let output = servo(&["run", "--episode", &spec, "--json"]);
        let summary: Value = serde_json::from_slice(&output.stdout).expect("a JSON summary");
        let summary = crate::without_wall_clock(summary);
        assert_eq!(summary, expected[&id]["summary"], "episode {id}");
    }
    let missing = servo(&["run", "--episode", &format!("{}:6", out.display())]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("episode 6 is not in the sweep"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_sweeps_exit_2_naming_what_is_wrong() {
    let out = temp("bad");
    let out_s = out.display().to_string();
    for (vary, expect) in [
        ("camera.noise_px=uniform(0)", "takes 2 numbers"),
        ("camera.noise_px=beta(1,2)", "`beta` is not a distribution"),
        ("camera.noise_px", "expected KEY=DIST"),
        (
            "controller.theta_0_max_deg=ref(mount.angle_deg)+3",
            "not written by an earlier --vary",
        ),
    ] {
        let o = servo(&[
            "sweep", "default", "--runs", "2", "--vary", vary, "--out", &out_s,
        ]);
        assert_eq!(o.status.code(), Some(2), "{vary}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            stderr.contains(&format!("--vary {vary}")) && stderr.contains(expect),
            "{vary}: {stderr}"
        );
    }
    assert!(!out.exists(), "a refused sweep writes nothing");
    // A directory holds one sweep: another command line is refused, naming the difference.
    run_ok(&sweep_args(&out, "2"), &[]);
    let o = servo(
        &sweep_args(&out, "3")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--runs: 3 vs 2"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_parquet_file_reads_back_with_typed_columns_one_row_an_episode() {
    use arrow::array::{Array, BooleanArray, Float64Array, StringArray, UInt64Array};
    use arrow::datatypes::DataType;
    let out = temp("parquet");
    run_ok(&sweep_args(&out, "4"), &[]);
    let file = std::fs::File::open(out.join("episodes.parquet")).expect("episodes.parquet");
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let batches: Vec<_> = reader.collect::<Result<_, _>>().unwrap();
    let batch = arrow::compute::concat_batches(&batches[0].schema(), &batches).unwrap();
    assert_eq!(batch.num_rows(), 8);
    let schema = batch.schema();
    for (name, data_type) in [
        ("id", DataType::UInt64),
        ("controller", DataType::Utf8),
        ("mount.angle_deg", DataType::Float64),
        ("mount.axis.x", DataType::Float64),
        ("controller.theta_0_max_deg", DataType::Float64),
        ("seed", DataType::Int64),
        ("stop_reason", DataType::Utf8),
        ("converged", DataType::Boolean),
        ("time_to_converge_s", DataType::Float64),
        ("final_error_window_m", DataType::Float64),
        ("fault_kind", DataType::Utf8),
    ] {
        assert_eq!(
            schema.field_with_name(name).unwrap().data_type(),
            &data_type,
            "{name}"
        );
    }
    let column = |name: &str| batch.column(schema.index_of(name).unwrap()).clone();
    let ids = column("id");
    let ids = ids.as_any().downcast_ref::<UInt64Array>().unwrap();
    let angles = column("mount.angle_deg");
    let angles = angles.as_any().downcast_ref::<Float64Array>().unwrap();
    let bounds = column("controller.theta_0_max_deg");
    let bounds = bounds.as_any().downcast_ref::<Float64Array>().unwrap();
    let controllers = column("controller");
    let controllers = controllers.as_any().downcast_ref::<StringArray>().unwrap();
    let converged = column("converged");
    let converged = converged.as_any().downcast_ref::<BooleanArray>().unwrap();
    let expected = by_id(records(&out));
    for row in 0..batch.num_rows() {
        let record = &expected[&ids.value(row)];
        assert_eq!(
            angles.value(row),
            record["params"]["mount.angle_deg"].as_f64().unwrap()
        );
        assert_eq!(
            controllers.value(row),
            record["controller"].as_str().unwrap()
        );
        assert_eq!(
            converged.value(row),
            record["summary"]["converged"].as_bool().unwrap()
        );
        // The tie is the robust variant's alone: null for ibvs.
        assert_eq!(bounds.is_null(row), controllers.value(row) == "ibvs");
        if !bounds.is_null(row) {
            assert!((bounds.value(row) - angles.value(row) - 5.0).abs() < 1e-9);
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// `episodes.jsonl` of `dir` as written, but for the values of the
/// wall-clock fields, which differ from run to run by nature: each becomes `0`.
fn jsonl_without_wall_clock(dir: &Path) -> String {
    let mut text = std::fs::read_to_string(dir.join("episodes.jsonl")).expect("episodes.jsonl");
    for field in servo_sim::summary::WALL_CLOCK_FIELDS {
        let key = format!("\"{field}\":");
        let mut out = String::with_capacity(text.len());
        let mut rest = text.as_str();
        while let Some(at) = rest.find(&key) {
            let value = at + key.len();
            let end = value
                + rest[value..]
                    .find([',', '}'])
                    .expect("a value ends the field");
            out.push_str(&rest[..value]);
            out.push('0');
            rest = &rest[end..];
        }
        out.push_str(rest);
        text = out;
    }
    text
}

/// The small sweep of `runs` cases run through the library on one thread (as
/// `servo sweep` with `RAYON_NUM_THREADS=1`), stopped by `stop` as the
/// progress hook decides from the episodes finished so far.
fn library_sweep(
    dir: &Path,
    runs: u64,
    stop_after: Option<u64>,
) -> (servo_batch::SweepOutcome, u64) {
    use std::sync::atomic::{AtomicU64, Ordering};
    let stop = servo_sim::StopFlag::new();
    let told = AtomicU64::new(0);
    let progress = |_: &servo_sweep::Record, _: u64| {
        let told = told.fetch_add(1, Ordering::Relaxed) + 1;
        if stop_after == Some(told) {
            stop.request();
        }
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a thread pool");
    let outcome = pool.install(|| {
        servo_batch::SweepRun::open(dir, &manifest(runs), None)
            .expect("the sweep opens")
            .run(&progress, &stop)
            .expect("the sweep runs")
    });
    (outcome, told.into_inner())
}

#[test]
fn a_sweep_through_the_library_writes_the_episodes_jsonl_of_servo_sweep() {
    let base = temp("library");
    let (binary, library) = (base.join("binary"), base.join("library"));
    run_ok(&sweep_args(&binary, "3"), &[("RAYON_NUM_THREADS", "1")]);
    let (outcome, told) = library_sweep(&library, 3, None);
    assert!(outcome.complete());
    assert_eq!((outcome.finished, outcome.fresh, told), (6, 6, 6));
    let expected = jsonl_without_wall_clock(&binary);
    assert_eq!(expected.lines().count(), 6);
    // Byte for byte, field order and line order included, but for the wall clock.
    assert_eq!(jsonl_without_wall_clock(&library), expected);
    let manifest = |dir: &Path| std::fs::read_to_string(dir.join("sweep.json")).unwrap();
    assert_eq!(manifest(&library), manifest(&binary));
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn the_librarys_stop_flag_leaves_the_rest_pending_for_the_next_run() {
    let base = temp("library-stop");
    let (binary, library) = (base.join("binary"), base.join("library"));
    run_ok(&sweep_args(&binary, "3"), &[("RAYON_NUM_THREADS", "1")]);
    // Raised when the second episode finishes: the rest do not start.
    let (stopped, told) = library_sweep(&library, 3, Some(2));
    assert!(!stopped.complete());
    assert_eq!((stopped.finished, stopped.fresh, told), (2, 2, 2));
    assert_eq!(records(&library).len(), 2);
    let (resumed, told) = library_sweep(&library, 3, None);
    assert!(resumed.complete());
    assert_eq!(
        (resumed.finished, resumed.fresh, resumed.earlier, told),
        (6, 4, 2, 4)
    );
    assert_eq!(
        jsonl_without_wall_clock(&library),
        jsonl_without_wall_clock(&binary)
    );
    let _ = std::fs::remove_dir_all(&base);
}

/// A Parquet file's columns, read back: name, type and values as JSON.
fn parquet_columns(path: &Path) -> Vec<(String, arrow::datatypes::DataType, Vec<Value>)> {
    use arrow::array::{Array, BooleanArray, Float64Array, Int64Array, StringArray, UInt64Array};
    use serde_json::json;
    let file = std::fs::File::open(path).expect("episodes.parquet");
    let builder =
        parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap();
    let schema = builder.schema().clone();
    let batches: Vec<_> = builder.build().unwrap().map(Result::unwrap).collect();
    let batch = arrow::compute::concat_batches(&schema, &batches).unwrap();
    schema
        .fields()
        .iter()
        .zip(batch.columns())
        .map(|(field, array)| {
            let any = array.as_any();
            let values = (0..array.len())
                .map(|row| {
                    if array.is_null(row) {
                        Value::Null
                    } else if let Some(a) = any.downcast_ref::<UInt64Array>() {
                        json!(a.value(row))
                    } else if let Some(a) = any.downcast_ref::<Int64Array>() {
                        json!(a.value(row))
                    } else if let Some(a) = any.downcast_ref::<Float64Array>() {
                        json!(a.value(row))
                    } else if let Some(a) = any.downcast_ref::<BooleanArray>() {
                        json!(a.value(row))
                    } else {
                        json!(any.downcast_ref::<StringArray>().unwrap().value(row))
                    }
                })
                .collect();
            (field.name().clone(), field.data_type().clone(), values)
        })
        .collect()
}

/// The old all-in-memory writer's table of `records`: every record read at
/// once and typed together ([`servo_sweep::table::columns`]), as
/// [`parquet_columns`] gives a file.
fn in_memory_columns(
    records: &[servo_sweep::Record],
) -> Vec<(String, arrow::datatypes::DataType, Vec<Value>)> {
    use arrow::datatypes::DataType;
    use servo_sweep::table::Column;
    let json = |v: Vec<Option<Value>>| v.into_iter().map(Option::unwrap_or_default).collect();
    servo_sweep::table::columns(records)
        .into_iter()
        .map(|(name, column)| {
            let (data_type, values) = match column {
                Column::U64(v) => (DataType::UInt64, v.into_iter().map(Value::from).collect()),
                Column::I64(v) => (
                    DataType::Int64,
                    json(v.into_iter().map(|x| x.map(Value::from)).collect()),
                ),
                Column::F64(v) => (
                    DataType::Float64,
                    json(v.into_iter().map(|x| x.map(Value::from)).collect()),
                ),
                Column::Bool(v) => (
                    DataType::Boolean,
                    json(v.into_iter().map(|x| x.map(Value::from)).collect()),
                ),
                Column::Str(v) => (
                    DataType::Utf8,
                    json(v.into_iter().map(|x| x.map(Value::from)).collect()),
                ),
            };
            (name, data_type, values)
        })
        .collect()
}

/// The records of a sweep directory's `episodes.jsonl`, as the library reads them.
fn library_records(dir: &Path, episodes: u64) -> Vec<servo_sweep::Record> {
    servo_sweep::record::records(&dir.join("episodes.jsonl"), episodes)
        .unwrap()
        .map(Result::unwrap)
        .collect()
}

#[test]
fn the_streaming_parquet_file_holds_the_rows_of_the_all_in_memory_writer() {
    let out = temp("streaming");
    run_ok(&sweep_args(&out, "4"), &[]);
    let columns = parquet_columns(&out.join("episodes.parquet"));
    assert_eq!(columns[0].2.len(), 8);
    // Same names, types and values, row for row (in file order, as before).
    assert_eq!(columns, in_memory_columns(&library_records(&out, 8)));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_jsonl_with_an_id_twice_gives_a_parquet_file_with_it_once() {
    // Two writers of a servo without the lock, or a copy by hand: episode 1
    // twice, its second record changed so that the two can be told apart.
    let out = temp("duplicate-ids");
    run_ok(&sweep_args(&out, "2"), &[]);
    let jsonl = out.join("episodes.jsonl");
    let text = std::fs::read_to_string(&jsonl).unwrap();
    let first = text
        .lines()
        .find(|l| l.starts_with("{\"id\":1,"))
        .unwrap()
        .to_owned();
    let mut second: Value = serde_json::from_str(&first).unwrap();
    second["summary"]["sim_time_s"] = Value::from(-1.0);
    std::fs::write(&jsonl, format!("{text}{second}\n")).unwrap();
    assert_eq!(records(&out).len(), 5);
    // The rerun finds the sweep finished and writes its Parquet file again.
    let rerun = run_ok(&sweep_args(&out, "2"), &[]);
    assert!(String::from_utf8_lossy(&rerun.stdout).contains("4 of 4 episodes"));
    let columns = parquet_columns(&out.join("episodes.parquet"));
    let column = |name: &str| &columns.iter().find(|c| c.0 == name).unwrap().2;
    let mut ids: Vec<u64> = column("id").iter().map(|v| v.as_u64().unwrap()).collect();
    ids.sort();
    assert_eq!(ids, [0, 1, 2, 3]);
    // The first record of id 1 is its row.
    let row = column("id").iter().position(|v| v == 1).unwrap();
    let expected: Value = serde_json::from_str(&first).unwrap();
    assert_eq!(column("sim_time_s")[row], expected["summary"]["sim_time_s"]);
    // The rows are those of the file without the second record.
    let once: Vec<servo_sweep::Record> = library_records(&out, 4).into_iter().take(4).collect();
    assert_eq!(columns, in_memory_columns(&once));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_second_writer_is_refused_naming_the_first_and_a_killed_ones_lock_is_taken_over() {
    let out = temp("two-writers");
    // 48 dynamic episodes on one thread (about 2 s): the first still runs
    // when the second starts, on a loaded machine too.
    let args = dynamic_args(&out, "24");
    let mut first = crate::spawn_on_one_thread(&args);
    let lock = out.join("writer.lock");
    while !lock.exists() {
        assert!(
            first.try_wait().unwrap().is_none(),
            "the first sweep ended before it took the lock"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let second = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(&args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("servo runs");
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("writer.lock: another process writes this directory (host ")
            && stderr.contains(&format!(", pid {}, started ", first.id()))
            && stderr.contains("last heartbeat")
            && stderr.contains("wait for it to finish or stop it, or write to another directory"),
        "{stderr}"
    );
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first sweep ended before the second was refused: the test proved nothing"
    );
    // Killed, the first leaves its lock behind; its process is gone from this
    // host, so the rerun takes the lock over at once, says so, and finishes.
    first.kill().expect("kill the first sweep");
    first.wait().unwrap();
    assert!(lock.exists());
    let rerun = run_ok(&args, &[]);
    let stderr = String::from_utf8_lossy(&rerun.stderr);
    assert!(
        stderr.contains("took over a stale lock")
            && stderr.contains(&format!(", pid {}, started ", first.id()))
            && stderr.contains("that process no longer runs on this host"),
        "{stderr}"
    );
    assert!(String::from_utf8_lossy(&rerun.stdout).contains("48 of 48 episodes"));
    assert!(
        !lock.exists(),
        "the lock is removed when the writer finishes"
    );
    assert_eq!(by_id(records(&out)).len(), 48);
    let columns = parquet_columns(&out.join("episodes.parquet"));
    assert_eq!(columns[0].2.len(), 48);
    let _ = std::fs::remove_dir_all(&out);
}
