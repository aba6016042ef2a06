//! `navfuse study` draws the adapted noise scales (issue 17, item 3): for a solution that
//! adapts (a Sage–Husa R on the GNSS position; another with a Sage–Husa Q on the bias blocks,
//! as the Q/R guard refuses the two together) the study writes `adaptive_scales_<slug>.svg`
//! with an R panel per component or a Q panel per block,
//! and `study.md` a table of the final/mean/min/max scales and the figure; a solution without
//! adaptation gets neither. On a 260 s simulated drive (≈ 1 s of runs).

use navfuse::simulator::simulate;
use navfuse::simulator::test_drives::builtin_cut;
use navfuse::simulator::trajectory::Segment;

#[test]
fn a_study_draws_the_adapted_scales_of_an_adaptive_solution() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = dir.path();
    let cfg = builtin_cut(7, &[Segment::Stop { duration_s: 8.0, brake_s: Some(6.0) }]);
    let sim = simulate(&cfg, d).unwrap_or_else(|e| panic!("{e}"));
    let plain = std::fs::read_to_string(&sim.scenario_path).unwrap_or_else(|e| panic!("{e}"));
    let line = plain.lines().find(|l| l.trim_start().starts_with("- gnss_position:")).unwrap_or_default();
    // The Q/R guard refuses the two together: one solution each.
    let adaptive = plain.replace(line, &format!("{line}\n    adaptive: {{ method: sage_husa }}"));
    let adaptive_q = plain.replacen(
        "imu_model:\n",
        "imu_model:\n  adaptive_q: { method: sage_husa, blocks: [gyro_bias, accel_bias] }\n",
        1,
    );
    assert!(adaptive.contains("method: sage_husa }") && adaptive_q.contains("adaptive_q"), "{adaptive}");
    std::fs::write(d.join("adaptive.yaml"), adaptive).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(d.join("adaptive_q.yaml"), adaptive_q).unwrap_or_else(|e| panic!("{e}"));
    let study = d.join("study.yaml");
    std::fs::write(
        &study,
        "name: adaptive\n\
         solutions:\n  \
           - { label: \"(a) plain\", scenario: scenario.yaml }\n  \
           - { label: \"(b) adaptive\", scenario: adaptive.yaml }\n  \
           - { label: \"(c) adaptive Q\", scenario: adaptive_q.yaml }\n\
         outages: { start_s: 80, period_s: 100, duration_s: 20 }\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let out = d.join("out");
    let report = navfuse::study::run_study(&study, &out, None).unwrap_or_else(|e| panic!("{e}"));
    let (slug_r, slug_q) = (&report.rows[1].slug, &report.rows[2].slug);
    assert!(!out.join(navfuse::study::scales_figure_name(&report.rows[0].slug)).exists());
    let figure = |slug: &str, needles: &[&str]| {
        let fig = out.join(navfuse::study::scales_figure_name(slug));
        assert!(report.figures.contains(&fig), "{:?}", report.figures);
        let svg = std::fs::read_to_string(&fig).unwrap_or_else(|e| panic!("{e}"));
        for needle in needles.iter().chain(&["bounds", "scale (× nominal)"]) {
            assert!(svg.contains(needle), "{} lacks {needle:?}", fig.display());
        }
        svg
    };
    let svg_r = figure(
        slug_r,
        &["(b) adaptive: adapted noise scales", "gnss_position: R scale per component", "component 2"],
    );
    assert!(!svg_r.contains("imu_model.adaptive_q"));
    let svg_q = figure(
        slug_q,
        &[
            "(c) adaptive Q: adapted noise scales",
            "imu_model.adaptive_q: Q scale per block",
            "gyro_bias",
            "accel_bias",
        ],
    );
    assert!(!svg_q.contains("gnss_position: R scale"));
    let md = std::fs::read_to_string(&report.markdown_path).unwrap_or_else(|e| panic!("{e}"));
    let section: Vec<&str> = md.lines().skip_while(|l| !l.starts_with("## Adapted noise")).collect();
    assert!(!section.is_empty(), "{md}");
    let rows = |label: &str| -> Vec<String> {
        section.iter().filter(|l| l.starts_with(&format!("| {label} |"))).map(|l| l.to_string()).collect()
    };
    // The R of gnss_position; the two Q blocks; the plain solution has no row.
    let r = rows("(b) adaptive");
    assert_eq!(r.len(), 1, "{md}");
    assert!(r[0].contains("| gnss_position | R | sage_husa | 0.010 / 1000.000 |"), "{r:?}");
    let q = rows("(c) adaptive Q");
    assert_eq!(q.len(), 2, "{md}");
    assert!(
        q.iter().any(|l| l.contains("| gyro_bias |")) && q.iter().any(|l| l.contains("| accel_bias |")),
        "{q:?}"
    );
    assert!(rows("(a) plain").is_empty(), "{md}");
    for slug in [slug_r, slug_q] {
        assert!(md.contains(&format!("]({})", navfuse::study::scales_figure_name(slug))), "{md}");
    }
}
