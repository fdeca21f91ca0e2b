//! Tests of loading, bases, overrides and validation.

use std::path::PathBuf;

use crate::*;

fn default_text() -> String {
    shipped_text("default")
        .expect("the default scenario")
        .to_owned()
}

fn load_text(text: &str, overrides: &[&str]) -> Result<LoadedScenario, ScenarioError> {
    let overrides: Vec<String> = overrides.iter().map(|s| (*s).to_owned()).collect();
    from_toml_str(text, "test.toml", shipped_dir().unwrap(), &overrides)
}

/// A scratch directory for scenario files, unique to this test.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("servo25d-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn a_variant_takes_its_base_and_replaces_only_what_it_sets() {
    let dir = scratch("variant");
    // Elsewhere than the base: its robot file must still be the base's.
    let file = dir.join("mine.toml");
    std::fs::write(
        &file,
        "base = \"default\"\nname = \"mine\"\n\n[camera]\nnoise_px = 0.1\n\n\
         [initial]\njoints_rad = [0.0, -1.5, 1.5, -1.5, -1.5, 0.0]\n",
    )
    .unwrap();
    let mine = load(file.to_str().unwrap(), &[]).unwrap();
    let default = load("default", &[]).unwrap();
    assert_eq!(mine.scenario.name, "mine");
    assert_eq!(mine.scenario.camera.noise_px, 0.1);
    // Untouched keys of a touched table, and untouched tables, are the base's.
    assert_eq!(mine.scenario.camera.fx_px, default.scenario.camera.fx_px);
    assert_eq!(mine.scenario.controller, default.scenario.controller);
    assert_eq!(mine.scenario.description, default.scenario.description);
    // `[initial]` is replaced whole: the base's camera placement is gone.
    assert!(mine.scenario.initial.camera.is_none());
    assert!(mine.scenario.initial.joints_rad.is_some());
    // The base's relative robot file, resolved from the variant, is the same file.
    let robot = |l: &LoadedScenario| l.config.robot.file.canonicalize().unwrap();
    assert_eq!(robot(&mine), robot(&default));

    // A variant of the variant, by relative path, and `--set` on top of both.
    std::fs::write(
        dir.join("mine-fast.toml"),
        "base = \"./mine.toml\"\nname = \"mine-fast\"\n[camera]\nrate_hz = 125.0\n",
    )
    .unwrap();
    let fast = load(
        dir.join("mine-fast.toml").to_str().unwrap(),
        &["camera.noise_px=0.0".to_owned()],
    )
    .unwrap();
    assert_eq!(fast.scenario.camera.rate_hz, 125.0);
    assert_eq!(fast.scenario.camera.noise_px, 0.0);
    assert!(fast.scenario.initial.joints_rad.is_some());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_bases_are_errors_naming_the_file() {
    let dir = scratch("bad-base");
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path.to_str().unwrap().to_owned()
    };
    let a = write("a.toml", "base = \"./b.toml\"\nname = \"a\"\n");
    write("b.toml", "base = \"./a.toml\"\nname = \"b\"\n");
    let err = load(&a, &[]).unwrap_err();
    assert!(matches!(err, ScenarioError::BaseTooDeep { .. }), "{err}");
    let number = write("number.toml", "base = 3\n");
    let err = load(&number, &[]).unwrap_err().to_string();
    assert!(
        err.contains("number.toml") && err.contains("`base` must be a string"),
        "{err}"
    );
    let missing = write("missing.toml", "base = \"no-such-scenario\"\n");
    let err = load(&missing, &[]).unwrap_err().to_string();
    assert!(err.contains("no-such-scenario"), "{err}");
    // The variant's own keys are as strict as a whole file's.
    let unknown = write(
        "unknown.toml",
        "base = \"default\"\n[camera]\nnoise = 0.1\n",
    );
    let err = load(&unknown, &[]).unwrap_err().to_string();
    assert!(
        err.contains("unknown.toml") && err.contains("noise"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn every_shipped_scenario_parses_and_validates() {
    let names = shipped_names();
    for name in [
        "default",
        "paper-ideal",
        "large-rotation",
        "near-singularity",
        "mount-80",
        "latency-drops",
        "target-lost",
    ] {
        assert!(
            names.contains(&name.to_owned()),
            "{name} missing from {names:?}"
        );
        let loaded = load(name, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(loaded.scenario.name, name);
    }
}

#[test]
fn overrides_set_dotted_keys_and_are_recorded() {
    let loaded = load_text(
        &default_text(),
        &[
            "camera.noise_px=0.0",
            "controller.name=\"classic\"",
            "controller.z_guess_m=0.5",
        ],
    )
    .unwrap();
    assert_eq!(loaded.scenario.camera.noise_px, 0.0);
    assert_eq!(loaded.scenario.controller.name, LawName::Classic);
    assert_eq!(loaded.overrides.len(), 3);
    assert_eq!(
        loaded.overrides_json()["camera.noise_px"],
        serde_json::json!(0.0)
    );
}

#[test]
fn unknown_keys_and_malformed_overrides_name_the_key() {
    let text = default_text();
    let message = load_text(&text, &["camera.fps=30"])
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("--set camera.fps=30") && message.contains("unknown field `fps`"),
        "{message}"
    );
    let message = load_text(&text, &["camera.noise_px"])
        .unwrap_err()
        .to_string();
    assert!(message.contains("key.path=value"), "{message}");
    let message = load_text(&text, &["controller.name=robust"])
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("not a TOML value") && message.contains("quotes"),
        "{message}"
    );
    let message = load_text(&text, &["seed.x=1"]).unwrap_err().to_string();
    assert!(
        message.contains("`seed` is a value, not a table"),
        "{message}"
    );
    let message = load_text(&(text.clone() + "\nextra = 1\n"), &[])
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("test.toml") && message.contains("extra"),
        "{message}"
    );
}

#[test]
fn out_of_range_values_name_the_key_and_the_allowed_range() {
    let text = default_text();
    for (set, key, allowed) in [
        ("camera.noise_px=-0.1", "camera.noise_px", ">= 0"),
        (
            "camera.drop_probability=1.0",
            "camera.drop_probability",
            "0 <= p < 1",
        ),
        (
            "camera.rate_hz=45.0",
            "camera.rate_hz",
            "whole number of physics steps",
        ),
        (
            "controller.theta_0_max_deg=90.0",
            "controller.theta_0_max_deg",
            "< 90",
        ),
        (
            "target.features_m=[[0.0, 0.0], [0.01, 0.0], [0.02, 0.0], [0.03, 0.0]]",
            "target.features_m",
            "not all on one line",
        ),
        (
            "target.features_m=[[0.0, 0.0], [0.01, 0.0], [0.0, 0.01]]",
            "target.features_m",
            ">= 4",
        ),
        ("mount.axis=[0.0, 0.0, 0.0]", "mount.axis", "non-zero"),
        (
            "initial.joints_rad=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            "initial",
            "exactly one",
        ),
        ("teach_frames=0", "teach_frames", "allowed: 1 ..="),
    ] {
        let message = load_text(&text, &[set]).unwrap_err().to_string();
        assert!(
            message.starts_with(key) && message.contains(allowed),
            "{set}: {message}"
        );
    }
}

/// `n` distinct features on default's plate (a grid, not on one line), as a `--set`.
fn features_set(n: usize) -> String {
    let points: Vec<String> = (0..n)
        .map(|i| {
            let (row, column) = ((i / 20) as f64, (i % 20) as f64);
            format!(
                "[{:.3}, {:.3}]",
                -0.095 + 0.01 * column,
                -0.095 + 0.01 * row
            )
        })
        .collect();
    format!("target.features_m=[{}]", points.join(", "))
}

#[test]
fn every_size_and_duration_has_an_upper_bound_named_in_its_error() {
    let text = default_text();
    let too_many = features_set(validate::MAX_FEATURES + 1);
    for (set, key, allowed) in [
        ("duration_s=86400.5", "duration_s", "<= 86400 s"),
        ("duration_s=inf", "duration_s", "<= 86400 s"),
        ("teach_frames=10001", "teach_frames", "1 ..= 10000"),
        ("servo.settle_s=600.5", "servo.settle_s", "1 ..= 600 s"),
        // 31.25 Hz x 4801 s: just over 150 000 frames in the window.
        (
            "stop.hold_max_s=4801.0",
            "stop.hold_max_s",
            "hold_max_s * camera.rate_hz <= 150000",
        ),
        ("camera.width_px=8193", "camera.width_px", "2 ..= 8192"),
        ("camera.height_px=8193", "camera.height_px", "2 ..= 8192"),
        (too_many.as_str(), "target.features_m", "<= 256"),
    ] {
        let message = load_text(&text, &[set]).unwrap_err().to_string();
        assert!(
            message.starts_with(key) && message.contains(allowed),
            "{set}: {message}"
        );
    }
}

#[test]
fn the_bounds_admit_what_ci_runs_and_their_own_limits() {
    let text = default_text();
    // CI's interrupted run: an hour's budget and an hour's hold.
    let ci = load_text(
        &text,
        &[
            "duration_s=3600",
            "stop.hold_s=3600",
            "stop.hold_max_s=3600",
        ],
    )
    .unwrap();
    assert_eq!(
        (ci.config.duration_s, ci.config.convergence.hold_s),
        (3600.0, 3600.0)
    );
    let most = features_set(validate::MAX_FEATURES);
    let at_limits = load_text(
        &text,
        &[
            "duration_s=86400",
            "teach_frames=10000",
            "servo.settle_s=600.0",
            "stop.hold_max_s=4800.0",
            "camera.width_px=8192",
            "camera.height_px=8192",
            &most,
        ],
    )
    .unwrap();
    assert_eq!(at_limits.config.target.features.len(), 256);
    assert_eq!(at_limits.config.camera.width_px, 8192);
}

fn robust_gains(l: &LoadedScenario) -> servo_control::RobustGains {
    match &l.config.controller.law {
        Law::Robust(law) => law.config().gains,
        other => panic!("not the robust law: {other:?}"),
    }
}

#[test]
fn certified_gains_replace_inherited_ones_with_the_control_crates_choice() {
    let set = |s: &[&str]| s.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
    // 70 deg: past what default's own gains pass.
    let wide = set(&["controller.theta_0_max_deg=70.0", "mount.angle_deg=65.0"]);
    assert!(
        load("default", &wide).is_err(),
        "default's gains pass at 70 deg"
    );
    let mut certified_set = wide.clone();
    certified_set.push("controller.gains=\"certified\"".into());
    let certified = load("default", &certified_set).unwrap();
    assert!(certified.config.controller.certified_gains);
    let Law::Robust(law) = &certified.config.controller.law else {
        panic!("robust")
    };
    let sampled = law
        .config()
        .sampled
        .expect("checked for the scenario's camera");
    assert_eq!(sampled.camera_period_s, certified.config.camera_period_s());
    assert_eq!(sampled.latency_frames, 0, "no latency declared");
    let expected = servo_control::fastest_certified_gains(&law.config().bounds, &sampled).unwrap();
    assert_eq!(robust_gains(&certified), expected.gains);
    assert_eq!(law.certificate(), &expected.certificate);
    assert_eq!(
        certified.scenario.controller.k_v, None,
        "the base's k_v is dropped"
    );

    // A variant file that chooses certified gains over its base's.
    let dir = scratch("certified");
    let file = dir.join("wide.toml");
    std::fs::write(
        &file,
        "base = \"default\"\nname = \"wide\"\n[controller]\ngains = \"certified\"\ntheta_0_max_deg = 70.0\n",
    )
    .unwrap();
    let variant = load(file.to_str().unwrap(), &[]).unwrap();
    assert_eq!(robust_gains(&variant), expected.gains);
    assert_eq!(
        (
            variant.scenario.controller.k_v,
            variant.scenario.controller.k_n1
        ),
        (None, None),
        "the base's gains are replaced"
    );
    // ... and explicit gains on top of that variant replace the choice again.
    let explicit = load(
        file.to_str().unwrap(),
        &set(&[
            "controller.theta_0_max_deg=45.0",
            "controller.k_v=0.2",
            "controller.k_w=0.2",
            "controller.k_n1=4.0",
        ]),
    )
    .unwrap();
    assert!(!explicit.config.controller.certified_gains);
    assert_eq!(robust_gains(&explicit).k_v, 0.2);
}

#[test]
fn certified_gains_with_explicit_gains_in_one_layer_are_refused_naming_both() {
    let dir = scratch("certified-both");
    let file = dir.join("both.toml");
    std::fs::write(
        &file,
        "base = \"default\"\nname = \"both\"\n[controller]\ngains = \"certified\"\nk_v = 0.3\n",
    )
    .unwrap();
    let error = load(file.to_str().unwrap(), &[]).unwrap_err().to_string();
    assert!(
        error.contains("both.toml")
            && error.contains("controller.gains and controller.k_v are both set"),
        "{error}"
    );
    let error = load(
        "default",
        &[
            "controller.k_n1=2.0".into(),
            "controller.gains=\"certified\"".into(),
        ],
    )
    .unwrap_err()
    .to_string();
    assert!(
        error.contains("controller.gains and controller.k_n1 are both set"),
        "{error}"
    );
    let error = load(
        "default",
        &[
            "controller.name=\"ibvs\"".into(),
            "controller.z_guess_m=0.45".into(),
            "controller.gains=\"certified\"".into(),
        ],
    )
    .unwrap_err()
    .to_string();
    assert!(
        error.contains("controller.gains: \"certified\" is for the robust law"),
        "{error}"
    );
}

#[test]
fn the_believed_camera_takes_the_true_values_it_does_not_set() {
    let truth = load_text(
        &default_text(),
        &["camera.distortion=[-0.1, 0.0, 0.0, 0.0, 0.0]"],
    )
    .unwrap()
    .config;
    assert_eq!(truth.vision.believed, truth.camera.model());
    let partial = load_text(
        &default_text(),
        &[
            "camera.distortion=[-0.1, 0.0, 0.0, 0.0, 0.0]",
            "vision.believed.fx_px=840.0",
        ],
    )
    .unwrap()
    .config;
    let b = partial.vision.believed;
    assert_eq!(b.intrinsics().fx(), 840.0);
    assert_eq!(b.intrinsics().fy(), truth.camera.intrinsics.fy());
    assert_eq!(b.intrinsics().cx(), truth.camera.intrinsics.cx());
    assert_eq!(b.distortion().coefficients(), [-0.1, 0.0, 0.0, 0.0, 0.0]);
}

#[test]
fn a_lens_that_folds_inside_the_image_and_pixel_keys_in_rendered_mode_are_refused() {
    // k1 = -0.5: r (1 - 0.5 r^2) folds at r = 0.816; the image corner is at r = 0.5
    // normalized at f = 800, so f = 300 puts the corner (r = 1.33) beyond the fold.
    let err = load_text(
        &default_text(),
        &[
            "camera.distortion=[-0.5, 0.0, 0.0, 0.0, 0.0]",
            "camera.fx_px=300.0",
            "camera.fy_px=300.0",
        ],
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("camera.distortion") && err.contains("invertible"),
        "{err}"
    );
    let err = load_text(
        &default_text(),
        &[
            "vision.believed.distortion=[-0.5, 0.0, 0.0, 0.0, 0.0]",
            "camera.fx_px=300.0",
            "camera.fy_px=300.0",
            "vision.believed.fx_px=300.0",
        ],
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("distortion"), "{err}");
    let err = load_text(&default_text(), &["camera.features=\"rendered\""])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("camera.noise_px") && err.contains("intensity_noise"),
        "{err}"
    );
    let err = load_text(&default_text(), &["camera.intensity_noise=1.0"])
        .unwrap_err()
        .to_string();
    assert!(err.contains("camera.intensity_noise"), "{err}");
    // Shot noise: rendered only, and both keys or neither.
    let rendered = ["camera.features=\"rendered\"", "camera.noise_px=0.0"];
    for (extra, key) in [
        ("camera.full_well_e=10000.0", "camera.gain_e_per_dn"),
        ("camera.gain_e_per_dn=39.0", "camera.full_well_e"),
        ("camera.full_well_e=-1.0", "camera.full_well_e"),
    ] {
        let err = load_text(&default_text(), &[rendered[0], rendered[1], extra])
            .unwrap_err()
            .to_string();
        assert!(err.contains(key), "{extra}: {err}");
    }
    let err = load_text(
        &default_text(),
        &["camera.full_well_e=10000.0", "camera.gain_e_per_dn=39.0"],
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("rendered images only"), "{err}");
    let config = load_text(
        &default_text(),
        &[
            rendered[0],
            rendered[1],
            "camera.full_well_e=10000.0",
            "camera.gain_e_per_dn=39.0",
        ],
    )
    .unwrap();
    assert_eq!(
        config.config.camera.shot_noise,
        Some(crate::ShotNoise {
            full_well_e: 10000.0,
            gain_e_per_dn: 39.0
        })
    );
    let err = load_text(
        &default_text(),
        &[
            "camera.features=\"rendered\"",
            "camera.noise_px=0.0",
            "target.marker_radius_m=0.03",
        ],
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("target.marker_radius_m") && err.contains("overhangs the plate"),
        "{err}"
    );
}

#[test]
fn exposure_defocus_vignetting_and_lighting_are_checked_and_reach_the_config() {
    let rendered = ["camera.features=\"rendered\"", "camera.noise_px=0.0"];
    let with = |extra: &[&str]| {
        let overrides: Vec<&str> = rendered.iter().chain(extra).copied().collect();
        load_text(&default_text(), &overrides)
    };
    // The default camera: 30 Hz, so an exposure of at most 1/30 s.
    for (extra, key) in [
        ("camera.exposure_s=0.04", "camera.exposure_s"),
        ("camera.exposure_s=-0.001", "camera.exposure_s"),
        ("camera.aperture_mm=4.0", "camera.focus_distance_m"),
        ("camera.focus_distance_m=0.5", "camera.aperture_mm"),
        (
            "camera.corner_illumination=0.0",
            "camera.corner_illumination",
        ),
        (
            "camera.corner_illumination=1.5",
            "camera.corner_illumination",
        ),
        ("lighting.ambient=-0.1", "lighting.ambient"),
        (
            "lighting.directional_direction=[0.0, 0.0, 0.0]",
            "lighting.directional_direction",
        ),
    ] {
        let err = with(&[extra]).unwrap_err().to_string();
        assert!(err.contains(key), "{extra}: {err}");
    }
    let err = with(&["lighting.ambient=0.0"]).unwrap_err().to_string();
    assert!(err.contains("no light"), "{err}");
    let err = with(&["lighting.colour=1.0"]).unwrap_err().to_string();
    assert!(err.contains("colour"), "an unknown key is named: {err}");
    for extra in [
        "camera.exposure_s=0.01",
        "camera.aperture_mm=4.0",
        "camera.corner_illumination=0.8",
        "lighting.ambient=0.5",
    ] {
        let err = load_text(&default_text(), &[extra])
            .unwrap_err()
            .to_string();
        assert!(err.contains("rendered images only"), "{extra}: {err}");
    }
    let config = with(&[
        "camera.exposure_s=0.008",
        "camera.aperture_mm=4.0",
        "camera.focus_distance_m=0.5",
        "camera.corner_illumination=0.7",
        "lighting.ambient=0.3",
        "lighting.camera_light=0.2",
        "lighting.directional=0.5",
        "lighting.directional_direction=[0.0, 0.0, -2.0]",
    ])
    .unwrap()
    .config;
    assert_eq!(
        config.camera.formation,
        crate::ImageFormation {
            exposure_s: 0.008,
            defocus: Some(crate::Defocus {
                aperture_m: 0.004,
                focus_distance_m: 0.5
            }),
            corner_illumination: 0.7,
        }
    );
    let lighting = config.lighting.expect("a [lighting] table");
    assert_eq!(
        (
            lighting.ambient,
            lighting.directional,
            lighting.camera_light
        ),
        (0.3, 0.5, 0.2)
    );
    assert!((lighting.directional_direction.z + 1.0).abs() < 1e-15);
    let plain = with(&[]).unwrap().config;
    assert_eq!(plain.camera.formation, crate::ImageFormation::IDEAL);
    assert_eq!(plain.lighting, None);
}

#[test]
fn apriltag_targets_give_four_corner_features_a_tag_and_refuse_bad_layouts() {
    let tags = [
        "camera.features=\"rendered\"",
        "camera.noise_px=0.0",
        "target.markers=\"apriltag\"",
        "target.tag_side_m=0.04",
        "target.features_m=[[-0.05, 0.05], [0.05, 0.05]]",
    ];
    let with = |extra: &[&str]| {
        let overrides: Vec<&str> = tags.iter().chain(extra).copied().collect();
        load_text(&default_text(), &overrides)
    };
    let target = with(&["target.tag_ids=[7, 586]"]).unwrap().config.target;
    let layout = target.tags.expect("a tag layout");
    assert_eq!(layout.side_m, 0.04);
    assert_eq!(
        layout.tags.iter().map(|(id, _)| *id).collect::<Vec<_>>(),
        [7, 586]
    );
    // Tag 0 at (-0.05, 0.05): corners top-left, top-right, bottom-right,
    // bottom-left, 2 cm from its centre; tag 1's follow.
    assert_eq!(target.features.len(), 8);
    let expected = [(-0.07, 0.07), (-0.03, 0.07), (-0.03, 0.03), (-0.07, 0.03)];
    for (feature, (x, y)) in target.features.iter().zip(expected) {
        assert!((feature.x - x).abs() < 1e-12 && (feature.y - y).abs() < 1e-12 && feature.z == 0.0);
    }
    assert!((target.features[4].x - 0.03).abs() < 1e-12);
    let defaults = with(&[]).unwrap().config.target.tags.unwrap();
    assert_eq!(defaults.tags[1].0, 1, "IDs 0, 1, ... by default");
    for (extra, key, words) in [
        ("target.tag_ids=[3]", "target.tag_ids", "1 IDs for 2 tags"),
        ("target.tag_ids=[3, 3]", "target.tag_ids", "appears twice"),
        ("target.tag_ids=[3, 587]", "target.tag_ids", "0 to 586"),
        (
            "target.tag_side_m=0.09",
            "target.tag_side_m",
            "overhangs the plate",
        ),
        ("target.tag_side_m=-0.01", "target.tag_side_m", "allowed"),
        (
            "target.features_m=[[-0.02, 0.0], [0.02, 0.0]]",
            "target.tag_side_m",
            "overlap",
        ),
    ] {
        let err = with(&[extra]).unwrap_err().to_string();
        assert!(err.contains(key) && err.contains(words), "{extra}: {err}");
    }
    let err = load_text(&default_text(), &["target.tag_ids=[1]"])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("target.tag_ids") && err.contains("apriltag"),
        "{err}"
    );
    let err = load_text(&default_text(), &["target.markers=\"qr\""])
        .unwrap_err()
        .to_string();
    assert!(err.contains("markers") && err.contains("apriltag"), "{err}");
}

#[test]
fn xacro_arguments_reach_the_config_by_name_and_only_for_a_xacro_file() {
    let text = default_text();
    let xacro = [
        "robot.file=\"arm.urdf.xacro\"",
        "robot.xacro_args={ prefix = \"left_\", arm_id = \"2\" }",
    ];
    let loaded = load_text(&text, &xacro).unwrap();
    let args = |pairs: &[(&str, &str)]| -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(n, v)| ((*n).to_owned(), (*v).to_owned()))
            .collect()
    };
    assert_eq!(
        loaded.config.robot.xacro_args,
        args(&[("arm_id", "2"), ("prefix", "left_")])
    );
    // A dotted --set adds one argument; print shows them, and reads back the same.
    let one_more = load_text(
        &text,
        &[xacro[0], xacro[1], "robot.xacro_args.side=\"right\""],
    )
    .unwrap();
    assert_eq!(one_more.config.robot.xacro_args.len(), 3);
    let printed = one_more.scenario.to_toml();
    assert!(printed.contains("[robot.xacro_args]"), "{printed}");
    let reread = load_text(&printed, &[]).unwrap();
    assert_eq!(
        reread.config.robot.xacro_args,
        one_more.config.robot.xacro_args
    );
    // The default URDF has none, and prints none.
    let default = load_text(&text, &[]).unwrap();
    assert!(default.config.robot.xacro_args.is_empty());
    assert!(!default.scenario.to_toml().contains("xacro_args"));

    for (set, allowed) in [
        (
            vec!["robot.xacro_args={ prefix = \"left_\" }"],
            "is not a .xacro file",
        ),
        (
            vec![xacro[0], "robot.xacro_args={ \"a b\" = \"1\" }"],
            "is not an argument name",
        ),
        (
            vec![xacro[0], "robot.xacro_args={ \"\" = \"1\" }"],
            "is not an argument name",
        ),
    ] {
        let message = load_text(&text, &set).unwrap_err().to_string();
        assert!(
            message.starts_with("robot.xacro_args") && message.contains(allowed),
            "{set:?}: {message}"
        );
    }
}

#[test]
fn an_unknown_law_names_the_key_and_every_law_of_the_registry() {
    let allowed = "unknown variant `magic`, expected one of `robust`, `classic`, `ibvs`, `pbvs`";
    let text = shipped_text("default").unwrap();
    let message = load_text(text, &["controller.name=\"magic\""])
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("`controller.name`") && message.contains(allowed),
        "{message}"
    );
    let dir = scratch("magic-law");
    let file = dir.join("magic.toml");
    std::fs::write(
        &file,
        "base = \"default\"\nname = \"magic\"\n[controller]\nname = \"magic\"\n",
    )
    .unwrap();
    let message = load(file.to_str().unwrap(), &[]).unwrap_err().to_string();
    assert!(
        message.contains("magic.toml")
            && message.contains("controller.name")
            && message.contains(allowed),
        "{message}"
    );
}

#[test]
fn the_law_registry_names_every_law_once_as_scenarios_write_it() {
    let names: Vec<&str> = LawName::all().iter().map(|law| law.as_str()).collect();
    assert_eq!(names, LawName::names());
    for (law, name) in LawName::all().iter().zip(LawName::names()) {
        // serde (what a scenario file reads) and strum (the list) agree on every name.
        let written = serde_json::to_value(law).unwrap();
        assert_eq!(written, serde_json::Value::String((*name).to_owned()));
        let read: LawName = serde_json::from_value(written).unwrap();
        assert_eq!(read, *law);
    }
    let mut unique = names.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), names.len(), "{names:?}");
}

#[test]
fn every_law_name_validates_into_the_law_of_that_name() {
    for law in LawName::all() {
        let name = format!("controller.name=\"{law}\"");
        let loaded = load("default", &[name, "controller.z_guess_m=0.45".into()]).unwrap();
        assert_eq!(loaded.config.controller.name(), *law);
        assert_eq!(loaded.config.controller.law.name(), *law);
    }
}

#[test]
fn the_settings_a_law_reads_are_those_its_validation_does_not_call_ignored() {
    // Every numeric `[controller]` key a scenario can write (`default` writes
    // the robust law's; the baselines' guess is added), from the schema, so
    // that a key missing from every law's list is checked too.
    let written = load("default", &["controller.z_guess_m=0.45".into()]).unwrap();
    let every: Vec<String> = serde_json::to_value(&written.scenario.controller)
        .unwrap()
        .as_object()
        .unwrap()
        .iter()
        .filter(|(_, value)| value.is_f64())
        .map(|(key, _)| format!("controller.{key}"))
        .collect();
    for law in LawName::all() {
        // `default` writes every robust key; the baselines' guess is added.
        let name = format!("controller.name=\"{law}\"");
        let loaded = load("default", &[name, "controller.z_guess_m=0.45".into()]).unwrap();
        let warnings = loaded.config.warnings.join("\n");
        for key in &every {
            let read = law.numeric_settings().contains(&key.as_str());
            assert_eq!(
                !warnings.contains(key),
                read,
                "{law} {key}: read {read}, warnings: {warnings}"
            );
        }
    }
}

#[test]
fn the_gain_check_certifies_the_declared_latency_not_the_cameras() {
    // The camera's real latency alone does not reach the check; a declared one
    // does, with or without a real one.
    let sampled = |extra: &[&str]| {
        let loaded = load_text(&default_text(), extra).unwrap();
        let Law::Robust(law) = &loaded.config.controller.law else {
            panic!("robust")
        };
        law.config().sampled.unwrap().latency_frames
    };
    assert_eq!(sampled(&["camera.latency_frames=2"]), 0);
    assert_eq!(sampled(&["controller.certify_latency_frames=1"]), 1);
    assert_eq!(
        sampled(&[
            "camera.latency_frames=2",
            "controller.certify_latency_frames=1"
        ]),
        1
    );
    // default's gains pass a declared 2 frames (just: a warning) but not 4.
    let warned = load_text(&default_text(), &["controller.certify_latency_frames=2"]).unwrap();
    assert!(
        warned
            .config
            .warnings
            .iter()
            .any(|w| w.contains("sampled loop")),
        "{:?}",
        warned.config.warnings
    );
    let err = load_text(&default_text(), &["controller.certify_latency_frames=4"])
        .unwrap_err()
        .to_string();
    assert!(err.contains("controller"), "{err}");
    let err = load_text(&default_text(), &["controller.certify_latency_frames=31"])
        .unwrap_err()
        .to_string();
    assert!(err.contains("controller.certify_latency_frames"), "{err}");
}

#[test]
fn torque_payload_and_believed_dynamics_are_checked_and_reach_the_config() {
    let with = |extra: &[&str]| load_text(&default_text(), extra);
    for (extra, key) in [
        ("payload.mass_kg=-1.0", "payload.mass_kg"),
        ("payload.mass_kg=nan", "payload.mass_kg"),
        (
            "dynamics.believed.mass_scale=0.0",
            "dynamics.believed.mass_scale",
        ),
        (
            "dynamics.believed.inertia_scale=inf",
            "dynamics.believed.inertia_scale",
        ),
        (
            "dynamics.believed.payload_mass_kg=-2.0",
            "dynamics.believed.payload_mass_kg",
        ),
    ] {
        let err = with(&[extra]).unwrap_err().to_string();
        assert!(err.contains(key), "{extra}: {err}");
    }
    let torque = "mode=\"torque\"";
    let err = with(&[torque, "torque.tracking_gain_per_s=0.0"])
        .unwrap_err()
        .to_string();
    assert!(err.contains("torque.tracking_gain_per_s"), "{err}");
    let err = with(&["torque.tracking_gain_per_s=10.0"])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("torque") && err.contains("mode = \"torque\""),
        "{err}"
    );
    let err = with(&[torque, "torque.integral_gain_per_s=-1.0"])
        .unwrap_err()
        .to_string();
    assert!(err.contains("torque.integral_gain_per_s"), "{err}");
    let err = with(&[torque, "torque.gain=3.0"]).unwrap_err().to_string();
    assert!(err.contains("gain"), "an unknown key is named: {err}");

    // The torque law defaults; the believed payload defaults to the true one,
    // key by key, and the user's statement wins.
    let config = with(&[
        torque,
        "payload.mass_kg=2.0",
        "payload.offset_m=[0.0, 0.0, 0.1]",
    ])
    .unwrap()
    .config;
    assert_eq!(config.torque.unwrap().tracking_gain_per_s, 20.0);
    assert_eq!(
        config.torque.unwrap().integral_gain_per_s,
        0.0,
        "none unless stated"
    );
    assert_eq!(config.payload.unwrap().mass_kg, 2.0);
    let believed = config.believed_dynamics.payload.unwrap();
    assert_eq!((believed.mass_kg, believed.offset_m.z), (2.0, 0.1));
    let config = with(&[
        "payload.mass_kg=2.0",
        "dynamics.believed.payload_mass_kg=0.0",
        "dynamics.believed.mass_scale=1.2",
    ])
    .unwrap()
    .config;
    assert!(config.torque.is_none() && config.believed_dynamics.payload.is_none());
    assert_eq!(config.believed_dynamics.mass_scale, 1.2);
}

#[test]
fn the_backstepping_law_needs_the_robust_law_and_a_damping_its_proof_allows() {
    let with = |extra: &[&str]| load_text(&default_text(), extra);
    let law = [
        "mode=\"torque\"",
        "torque.law=\"backstepping\"",
        "torque.energy_scale_j=0.002",
    ];
    let err = |extra: &[&str]| {
        let mut all = law.to_vec();
        all.extend_from_slice(extra);
        with(&all).unwrap_err().to_string()
    };
    // default's gains and bounds: c_w = 0.1237, c_v = 0.2121, so k_d > 2.02 s.
    let e = err(&[]);
    assert!(
        e.contains("torque.coupling_damping_s") && e.contains("required"),
        "{e}"
    );
    let e = err(&["torque.coupling_damping_s=2.0"]);
    assert!(
        e.contains("torque.coupling_damping_s") && e.contains("2.02"),
        "the least the proof allows is named: {e}"
    );
    let e = err(&["torque.coupling_damping_s=5.0", "torque.energy_scale_j=0.0"]);
    assert!(e.contains("torque.energy_scale_j"), "{e}");
    let e = err(&[
        "torque.coupling_damping_s=5.0",
        "controller.name=\"classic\"",
        "controller.z_guess_m=0.45",
    ]);
    assert!(e.contains("torque.law") && e.contains("robust"), "{e}");
    for key in ["torque.coupling_damping_s=5.0", "torque.energy_scale_j=0.1"] {
        let e = with(&["mode=\"torque\"", key]).unwrap_err().to_string();
        assert!(
            e.contains("backstepping"),
            "{key} with computed torque: {e}"
        );
    }

    // Accepted: the rates of the proof reach the config, and the robust law's
    // sampled-loop check models the ramp.
    let mut all = law.to_vec();
    all.push("torque.coupling_damping_s=10.0");
    let config = with(&all).unwrap().config;
    let rates = config.torque.unwrap().backstepping.unwrap().rates;
    assert!(
        (rates.coupling_damping_min_s - 2.0211).abs() < 1e-3,
        "{rates:?}"
    );
    assert!((rates.c_w - (0.12374 - 0.025)).abs() < 1e-4, "{rates:?}");
    let Law::Robust(robust) = &config.controller.law else {
        panic!("robust")
    };
    let sampled = robust.config().sampled.unwrap();
    assert_eq!(sampled.hold, servo_control::TwistHold::Ramp);
    let velocity = with(&[]).unwrap().config;
    let Law::Robust(robust) = &velocity.controller.law else {
        panic!("robust")
    };
    assert_eq!(
        robust.config().sampled.unwrap().hold,
        servo_control::TwistHold::ZeroOrder
    );
}
