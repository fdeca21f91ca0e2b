//! What recording costs: the shipped `default` scenario run through the
//! library, without a recorder and with one saving an `.rrd` at the default
//! decimation (every control tick = every camera frame). Both include teaching
//! and servoing, as `servo run` does. The recording's size per simulated
//! second is printed once.
//!
//! `cargo bench -p servo-record --bench recording_overhead`

use criterion::{criterion_group, criterion_main, Criterion};
use servo_record::{Destination, RecordOptions, Recorder};
use servo_sim::{Simulation, StopFlag};

fn recording_overhead(c: &mut Criterion) {
    let simulation = Simulation::load("default", &[]).expect("the shipped default scenario loads");
    let stop = StopFlag::new();
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bench-default.rrd");

    let record = || {
        let mut recorder = Recorder::new(
            &Destination::File(path.clone()),
            "bench",
            RecordOptions::default(),
        )
        .expect("the recording opens");
        let summary = simulation
            .run_default(&mut [&mut recorder], &stop)
            .expect("the run succeeds");
        recorder.finish().expect("the recording closes");
        summary
    };
    let summary = record();
    let bytes = std::fs::metadata(&path)
        .expect("the recording exists")
        .len();
    println!(
        "recording of `default`: {bytes} bytes for {:.2} s simulated = {:.1} KiB per simulated second",
        summary.sim_time_s,
        bytes as f64 / 1024.0 / summary.sim_time_s
    );

    let mut group = c.benchmark_group("default_run");
    group.sample_size(10);
    group.bench_function("without_recording", |b| {
        b.iter(|| {
            simulation
                .run_default(&mut [], &stop)
                .expect("the run succeeds")
        })
    });
    group.bench_function("recording_rrd", |b| b.iter(record));
    group.finish();
}

criterion_group!(benches, recording_overhead);
criterion_main!(benches);
