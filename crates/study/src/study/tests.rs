use super::config::{parse_study, slug, unique_slugs};
use super::plots::{
    plot_errors, plot_outage_drift, plot_rmse_bars, plot_trajectory, BarGroup, DriftSeries, ErrorFigure,
    TrajectoryFigure,
};
use super::series::{decimate, error_series};
use ins_models::types::{Geodetic, ReferencePoint};
use nalgebra::Vector3;
use scenarios::evaluation::{NavEpoch, NavStdEpoch};
use scenarios::ScenarioError;
use std::path::{Path, PathBuf};

fn read_svg(path: &Path) -> String {
    let meta = std::fs::metadata(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(meta.len() > 500, "{} is nearly empty ({} bytes)", path.display(), meta.len());
    assert!(meta.len() < 2_000_000, "{} is too large ({} bytes)", path.display(), meta.len());
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.starts_with("<svg") || text.contains("<svg"), "{} is not an SVG", path.display());
    text
}

#[test]
fn study_figures_from_synthetic_series() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();

    let groups = vec![
        BarGroup { label: "GNSS alone".into(), values: [0.3, 0.35, 0.6, 0.46] },
        BarGroup { label: "(a) attitude zero".into(), values: [0.5, 0.4, 0.9, 0.64] },
        BarGroup { label: "(b) coarse alignment".into(), values: [0.2, 0.15, f64::NAN, 0.25] },
    ];
    let bars = d.join("rmse_bars.svg");
    plot_rmse_bars(&bars, "Synthetic RMSE", &groups).unwrap();
    let svg = read_svg(&bars);
    for label in ["Synthetic RMSE", "GNSS alone", "(b) coarse alignment", "Horizontal", "North", "RMSE (m)"] {
        assert!(svg.contains(label), "rmse_bars.svg lacks {label:?}");
    }

    // 20 000 epochs: decimated to at most 5000 points per line.
    let n = 20_000;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.1).collect();
    let err: [Vec<f64>; 3] = [0.0, 1.0, 2.0].map(|p| t.iter().map(|t| (t * 0.01 + p).sin() * 0.5).collect());
    let mut sigma: [Vec<f64>; 3] = [0.3, 0.3, 0.6].map(|s| t.iter().map(|t| s + 5.0 * (-t).exp()).collect());
    // A gap in the σ (no covariance written there).
    for v in sigma[1].iter_mut().skip(5000).take(100) {
        *v = f64::NAN;
    }
    let p = d.join("errors_position.svg");
    plot_errors(
        &p,
        &ErrorFigure {
            title: "Synthetic position errors",
            unit: "m",
            components: ["North", "East", "Down"],
            time_label: "time since 0.0 s GPS (s)",
            t_s: &t,
            err: &err,
            sigma: &sigma,
        },
    )
    .unwrap();
    let svg = read_svg(&p);
    for label in
        ["Synthetic position errors", "North (m)", "East (m)", "Down (m)", "±3σ", "North error", "time since"]
    {
        assert!(svg.contains(label), "errors_position.svg lacks {label:?}");
    }

    let track: Vec<(f64, f64)> =
        t.iter().map(|t| ((t * 0.01).cos() * 500.0, (t * 0.01).sin() * 300.0)).collect();
    let gnss: Vec<(f64, f64)> = track.iter().step_by(10).map(|&(e, n)| (e + 1.0, n - 1.0)).collect();
    let outage = vec![track[100..400].to_vec()];
    let m = d.join("trajectory.svg");
    plot_trajectory(
        &m,
        &TrajectoryFigure {
            title: "Synthetic trajectory",
            reference: &track,
            gnss: &gnss,
            solution: &track,
            solution_label: "(b) coarse alignment (full GNSS)",
            outage_tracks: &outage,
            outage_label: "outage run, inside the GNSS outages",
        },
    )
    .unwrap();
    let svg = read_svg(&m);
    for label in ["Synthetic trajectory", "reference", "GNSS fixes", "east (m)", "north (m)", "outage run"] {
        assert!(svg.contains(label), "trajectory.svg lacks {label:?}");
    }

    let o = d.join("outage_drift.svg");
    let series = vec![
        DriftSeries { label: "(a) attitude zero".into(), points: vec![(300.0, 5.0), (600.0, 8.0)] },
        DriftSeries { label: "(b) coarse alignment".into(), points: vec![(300.0, 2.0), (600.0, 3.0)] },
    ];
    plot_outage_drift(&o, "Synthetic drift", 0.0, &series).unwrap();
    let svg = read_svg(&o);
    for label in ["Synthetic drift", "(a) attitude zero", "largest horizontal drift (m)"] {
        assert!(svg.contains(label), "outage_drift.svg lacks {label:?}");
    }

    // Empty inputs do not panic.
    plot_rmse_bars(&d.join("empty_bars.svg"), "empty", &[]).unwrap();
    let none: [Vec<f64>; 3] = [vec![], vec![], vec![]];
    plot_errors(
        &d.join("empty_errors.svg"),
        &ErrorFigure {
            title: "empty",
            unit: "m",
            components: ["N", "E", "D"],
            time_label: "t (s)",
            t_s: &[],
            err: &none,
            sigma: &none,
        },
    )
    .unwrap();
}

/// One outage, scored in four solutions two of which start 300 s later (alignment with the
/// reference vs coarse alignment): it sits at one x in every series.
#[test]
fn study_outage_drift_has_one_time_origin() {
    let drift = |start_s: f64, m: f64| scenarios::outages::OutageDrift {
        start_s,
        end_s: start_s + 60.0,
        max_horizontal_m: m,
        end_horizontal_m: m,
        max_vertical_m: 1.0,
        end_vertical_m: 1.0,
        epochs: 600,
    };
    let o = [drift(153_000.0, 5.0), drift(153_600.0, 9.0)];
    let runs: Vec<(&str, f64, &[scenarios::outages::OutageDrift])> = vec![
        ("(a)", 152_143.0, &o[..]),
        ("(b)", 152_443.0, &o[..]),
        ("(c)", 152_143.0, &o[..]),
        ("(d)", 152_443.0, &o[..]),
        ("(e) no outage", 152_000.0, &[]),
    ];
    let (t0, series) = super::plots::drift_series(&runs);
    assert_eq!(t0, 152_000.0);
    assert_eq!(series.len(), 4);
    for s in &series {
        assert_eq!(s.points, vec![(1000.0, 5.0), (1600.0, 9.0)], "{}", s.label);
    }
}

#[test]
fn study_decimate_keeps_ends_and_bounds_length() {
    let v: Vec<usize> = (0..12_345).collect();
    let d = decimate(&v, 5000);
    assert!(d.len() <= 5000, "{}", d.len());
    assert_eq!(d.first(), Some(&0));
    assert_eq!(d.last(), Some(&12_344));
    assert_eq!(decimate(&v[..10], 5000).len(), 10);
}

#[test]
fn study_error_series_interpolates_solution_to_reference() {
    let p0 = Geodetic::from_deg(44.0, -76.0, 50.0);
    // Solution 10 Hz, 1 m north of the reference, yaw 179.5° vs reference −179.5° (1° apart).
    let solution: Vec<NavEpoch> = (0..=100)
        .map(|k| {
            let t = 1000.0 + k as f64 * 0.1;
            NavEpoch {
                gps_week: 1485,
                t_s: t,
                pos: ins_models::earth::offset_ned(&p0, &Vector3::new(1.0, 0.0, 0.0)),
                vel_n: Vector3::new(0.1, 0.0, 0.0),
                rpy_rad: Vector3::new(0.0, 0.0, 179.5_f64.to_radians()),
            }
        })
        .collect();
    let std: Vec<NavStdEpoch> = solution
        .iter()
        .map(|e| NavStdEpoch {
            t_s: e.t_s,
            sigma_pos_ned_m: Vector3::repeat(0.5),
            sigma_vel_ned_mps: Vector3::repeat(0.05),
            sigma_att_rad: Vector3::repeat(0.01),
        })
        .collect();
    let reference: Vec<ReferencePoint> = (0..20)
        .map(|k| ReferencePoint {
            t_s: 995.5 + k as f64,
            pos: p0,
            vel_n: Some(Vector3::zeros()),
            rpy_rad: Some(Vector3::new(0.0, 0.0, (-179.5_f64).to_radians())),
        })
        .collect();
    let s = error_series(&solution, &std, &reference);
    // Reference epochs 1000.5 … 1009.5 are inside the solution span [1000, 1010].
    assert_eq!(s.len(), 10);
    assert!((s.t_s[0] - 1000.5).abs() < 1e-9);
    for i in 0..s.len() {
        assert!((s.pos_m[0][i] - 1.0).abs() < 1e-6, "{}", s.pos_m[0][i]);
        assert!(s.pos_m[1][i].abs() < 1e-6);
        assert!((s.vel_mps[0][i] - 0.1).abs() < 1e-12);
        assert!((s.att_deg[2][i] + 1.0).abs() < 1e-9, "yaw wrapped: {}", s.att_deg[2][i]);
        assert!((s.pos_sigma_m[2][i] - 0.5).abs() < 1e-12);
        assert!((s.att_sigma_deg[0][i] - 0.01_f64.to_degrees()).abs() < 1e-9);
    }
    assert!(s.has_velocity() && s.has_attitude());
    // No attitude in the reference: NaN attitude, has_attitude false.
    let r2: Vec<ReferencePoint> = reference.iter().map(|r| ReferencePoint { rpy_rad: None, ..*r }).collect();
    let s2 = error_series(&solution, &[], &r2);
    assert!(!s2.has_attitude());
    assert!(s2.pos_sigma_m[0].iter().all(|v| v.is_nan()));
}

#[test]
fn study_config_is_validated_with_keys() {
    let f = Path::new("study.yaml");
    let ok = "name: s\nsolutions:\n  - { label: \"(a) zero\", scenario: a.yaml }\n  - { label: \"(b) coarse\", scenario: /abs/b.yaml }\noutages: { start_s: 300, period_s: 300, duration_s: 60 }\n";
    let s = parse_study(f, ok).unwrap();
    assert_eq!(s.slugs, vec!["a-zero", "b-coarse"]);
    assert_eq!(s.detail_index(), 1);
    assert_eq!(s.scenario_path(0), Some(PathBuf::from("a.yaml")));
    assert_eq!(s.scenario_path(1), Some(PathBuf::from("/abs/b.yaml")));

    let with_detail = format!("{ok}detail_solution: \"(a) zero\"\n");
    assert_eq!(parse_study(f, &with_detail).unwrap().detail_index(), 0);

    let bad_detail = format!("{ok}detail_solution: nope\n");
    let e = parse_study(f, &bad_detail).unwrap_err();
    assert!(
        matches!(&e, ScenarioError::Invalid { key, line: Some(6), .. } if key == "detail_solution"),
        "{e}"
    );

    let unknown = format!("{ok}extra: 1\n");
    assert!(matches!(parse_study(f, &unknown).unwrap_err(), ScenarioError::Yaml { .. }));

    let dup = "name: s\nsolutions:\n  - { label: a, scenario: a.yaml }\n  - { label: a, scenario: b.yaml }\noutages: { start_s: 300, period_s: 300, duration_s: 60 }\n";
    let e = parse_study(f, dup).unwrap_err();
    assert!(e.to_string().contains("solutions[1].label"), "{e}");

    let bad_outage = "name: s\nsolutions:\n  - { label: a, scenario: a.yaml }\noutages: { start_s: 300, period_s: 60, duration_s: 60 }\n";
    let e = parse_study(f, bad_outage).unwrap_err();
    assert!(e.to_string().contains("outages"), "{e}");

    let empty = "name: s\nsolutions: []\noutages: { start_s: 300, period_s: 300, duration_s: 60 }\n";
    assert!(parse_study(f, empty).unwrap_err().to_string().contains("at least one"));

    assert_eq!(slug("(b) Coarse alignment + constraints"), "b-coarse-alignment-constraints");
    assert_eq!(unique_slugs(["x", "x", "(", "x"].into_iter()), vec!["x", "x-2", "solution-3", "x-3"]);
}

/// The Kingston parity scenario, with absolute data paths, a short processing span and no
/// output directory; `reference_start` switches the initial state to the reference and drops
/// the scale-factor states (15 states). `None` (the test is skipped) without the drive.
fn kingston_scenario(reference_start: bool) -> Option<String> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("scenarios/kingston/kfgins-parity.yaml")).unwrap();
    let drive = data_location::drive_for_test("kingston2008-navinst")?;
    let mut out = String::new();
    let mut skip_time_body = false;
    for line in text.lines() {
        if skip_time_body {
            if line.starts_with("  ") {
                continue;
            }
            skip_time_body = false;
        }
        if line.starts_with("time:") {
            out.push_str("time: { start_s: 152143.09, end_s: 152900 }\n");
            skip_time_body = true;
            continue;
        }
        if line.trim_start().starts_with("dir:") {
            continue;
        }
        let mut l = line.replace("${NAVFUSE_DATA}/kingston2008-navinst", &drive.display().to_string());
        if reference_start && l.trim() == "mode: given" {
            l = l.replace("given", "reference");
        }
        if reference_start && l.trim() == "estimate_scale_factors: true" {
            l = l.replace("true", "false");
        }
        out.push_str(&l);
        out.push('\n');
    }
    Some(out)
}

#[test]
fn study_kingston_two_solutions() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (Some(given), Some(from_reference)) = (kingston_scenario(false), kingston_scenario(true)) else {
        return;
    };
    std::fs::write(d.join("given.yaml"), given).unwrap();
    std::fs::write(d.join("from-reference.yaml"), from_reference).unwrap();
    let study = "name: kingston-short\n\
                 solutions:\n  - { label: \"(c) given attitude\", scenario: given.yaml }\n  \
                 - { label: \"(c) reference start, 15 states\", scenario: from-reference.yaml }\n\
                 outages: { start_s: 200, period_s: 250, duration_s: 30 }\n\
                 detail_solution: \"(c) given attitude\"\n";
    let study_path = d.join("study.yaml");
    std::fs::write(&study_path, study).unwrap();
    let out = d.join("out");
    let mut messages: Vec<String> = Vec::new();
    let mut cb = |m: &str| messages.push(m.to_string());
    let report = super::run_study(&study_path, &out, Some(&mut cb)).unwrap();
    assert!(messages.iter().any(|m| m.contains("GNSS outages")), "{messages:?}");

    assert_eq!(report.rows.len(), 2);
    assert_eq!(report.rows[0].slug, "c-given-attitude");
    for r in &report.rows {
        let m = r.full.navfuse.as_ref().expect("scored against the reference");
        assert!(m.epochs > 700, "{}", m.epochs);
        assert!(m.horizontal_rmse_m.is_finite() && m.horizontal_rmse_m < 20.0, "{}", m.horizontal_rmse_m);
        assert_eq!(r.full.gnss_fixes_removed, 0);
        assert!(r.outages.gnss_fixes_removed > 60, "{}", r.outages.gnss_fixes_removed);
        let o = r.outages.outages.as_ref().expect("outage report");
        assert_eq!(o.outages.len(), 3, "{:?}", o.outages);
        assert!(out.join(&r.slug).join("full/summary.json").exists());
        assert!(out.join(&r.slug).join("outages/solution.nav").exists());
    }
    assert!(report.gnss_alone.is_some());

    let md = std::fs::read_to_string(&report.markdown_path).unwrap();
    assert_eq!(report.markdown_path, out.join("study.md"));
    for needle in [
        "# Study: kingston-short",
        "GNSS alone",
        "(c) given attitude",
        "(c) reference start, 15 states",
        "## GNSS outages",
        "max horizontal drift: mean (m)",
        "GNSS removed for 30 s every 250 s",
        "rmse_bars.svg",
        "errors_position.svg",
        "errors_attitude.svg",
        "trajectory.svg",
        "navfuse study",
        "--gnss-outages 200,250,30",
    ] {
        assert!(md.contains(needle), "study.md lacks {needle:?}:\n{md}");
    }
    // The outage table has one row per solution with numbers.
    let outage_rows: Vec<&str> = md
        .lines()
        .skip_while(|l| !l.starts_with("## GNSS outages"))
        .filter(|l| l.starts_with("| (c)"))
        .collect();
    assert_eq!(outage_rows.len(), 2, "{md}");
    assert!(outage_rows.iter().all(|l| l.starts_with("| (c)") && l.contains("| 3 |")), "{outage_rows:?}");

    for name in [
        "rmse_bars.svg",
        "errors_position.svg",
        "errors_velocity.svg",
        "errors_attitude.svg",
        "trajectory.svg",
        "outage_drift.svg",
    ] {
        let p = out.join(name);
        assert!(report.figures.contains(&p), "{name} not reported: {:?}", report.figures);
        let svg = read_svg(&p);
        assert!(svg.contains("(c)"), "{name} has no solution label");
    }
    let svg = std::fs::read_to_string(out.join("rmse_bars.svg")).unwrap();
    assert!(svg.contains("GNSS alone") && svg.contains("(c) reference start, 15 states"));
}

#[test]
fn study_missing_scenario_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("study.yaml");
    std::fs::write(
        &p,
        "name: s\nsolutions:\n  - { label: a, scenario: missing.yaml }\noutages: { start_s: 10, period_s: 20, duration_s: 5 }\n",
    )
    .unwrap();
    let e = super::run_study(&p, &dir.path().join("out"), None).unwrap_err();
    assert!(e.to_string().contains("missing.yaml"), "{e}");
}

#[test]
fn study_adaptive_scales_figure_from_synthetic_panels() {
    use super::plots::{plot_adaptive_scales, ScaleFigure};
    use super::scales::{ScalePanel, ScaleTrack};
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("adaptive_scales_x.svg");
    let fig = |panels: &[ScalePanel]| {
        plot_adaptive_scales(
            &p,
            &ScaleFigure {
                title: "Synthetic scales",
                time_label: "time since 0.0 s GPS (s)",
                t0_s: 100.0,
                panels,
            },
        )
    };
    // Nothing to draw is an error naming the file.
    let e = fig(&[]).unwrap_err();
    assert!(e.to_string().contains("adaptive_scales_x.svg"), "{e}");
    // 20 000 updates (decimated), a Q panel without bounds.
    let track = |c: &str, f: f64| ScaleTrack {
        component: c.into(),
        points: (0..20_000).map(|i| (100.0 + i as f64, f * (1.0 + 0.5 * (i as f64 * 1e-3).sin()))).collect(),
        rejected_t_s: vec![150.0, 160.0],
    };
    let panels = vec![
        ScalePanel {
            measurement: "gnss_position".into(),
            tracks: vec![track("0", 0.05), track("1", 0.08)],
            bounds: Some([0.01, 100.0]),
        },
        ScalePanel {
            measurement: "imu_model.adaptive_q".into(),
            tracks: vec![ScaleTrack { rejected_t_s: Vec::new(), ..track("gyro_bias", 3.0) }],
            bounds: None,
        },
    ];
    fig(&panels).unwrap();
    let svg = read_svg(&p);
    for label in [
        "Synthetic scales",
        "gnss_position: R scale per component",
        "component 1",
        "imu_model.adaptive_q: Q scale per block",
        "gyro_bias",
        "rejected by the gate (2)",
        "bounds",
    ] {
        assert!(svg.contains(label), "the scale figure lacks {label:?}");
    }
}
