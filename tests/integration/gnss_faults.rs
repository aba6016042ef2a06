//! GNSS faults (issue 12, point 2) on copies of the Kingston drive with `default.yaml` and
//! with `constraints.yaml` (coarse alignment, NHC, ZUPT/ZARU, height, odometer): isolated 50 m
//! spikes, a block of 100 consecutive fixes offset by 700 m with their usual std,
//! a stretch whose std is understated 10×. Outside the faulty fixes no solution error above
//! 10 m, and the RMSE over the rest within 1.2× the clean run. And no permanent lock-out: a
//! filter made wrong re-acquires.

use crate::fault_injection;

use fault_injection::{clean, map_lines, run_on_copy, FaultRun, T0_S};

/// Metres north → degrees of latitude at Kingston (R_M ≈ 6 363 km at 44.2°).
const DEG_PER_M_NORTH: f64 = navfuse::ins::units::DEG_PER_RAD / 6_363_000.0;

/// Rewrites the GNSS lines for which `fault(t)` is true through `f(columns)`.
fn gnss_fault(fault: impl Fn(f64) -> bool, f: impl Fn(&mut Vec<String>)) -> impl Fn(&str, String) -> String {
    move |name, text| {
        if name != "gnss_bestgps_1hz.txt" {
            return text;
        }
        map_lines(&text, |t, l| {
            if !fault(t) {
                return Some(l.to_string());
            }
            let mut c: Vec<String> = l.split_ascii_whitespace().map(str::to_string).collect();
            f(&mut c);
            Some(c.join(" "))
        })
    }
}

fn shift_north(c: &mut [String], m: f64) {
    let lat: f64 = c[1].parse().unwrap();
    c[1] = format!("{:.10}", lat + m * DEG_PER_M_NORTH);
}

fn check(run: &FaultRun, base: &FaultRun, faulty: impl Fn(f64) -> bool, what: &str) {
    let keep = |t: f64| !faulty(t);
    let (max, t_max) = run.max(keep);
    let (r, b) = (run.rmse(keep), base.rmse(keep));
    let (bmax, _) = base.max(keep);
    eprintln!(
        "{what}: max {max:.2} m at +{:.0} s (clean {bmax:.2}), RMSE {r:.3} m (clean {b:.3}); {:?}",
        t_max - T0_S,
        run.summary.measurements[0]
    );
    assert!(max <= 10.0, "{what}: error {max} m at +{} s", t_max - T0_S);
    assert!(r <= 1.2 * b, "{what}: RMSE {r} vs clean {b}");
}

const SCENARIO: &str = "scenarios/kingston/default.yaml";
const CONSTRAINTS: &str = "scenarios/kingston/constraints.yaml";

/// One fix in every 97 s from +600 s (30 spikes, alternately 50 m north and south), checked.
fn isolated_50m_spikes(scenario: &str) {
    let dir = tempfile::tempdir().unwrap();
    let Some(base) = run_on_copy(dir.path(), scenario, &clean, "") else { return };
    let spike = |t: f64| {
        let k = (t - T0_S - 600.0).round() as i64;
        k >= 0 && k % 97 == 0 && k / 97 < 30
    };
    let edit = gnss_fault(spike, |c| {
        let t: f64 = c[0].parse().unwrap();
        let sign = if ((t - T0_S - 600.0).round() as i64 / 97) % 2 == 0 { 1.0 } else { -1.0 };
        shift_north(c, 50.0 * sign);
    });
    let dir = tempfile::tempdir().unwrap();
    let run = run_on_copy(dir.path(), scenario, &edit, "").unwrap();
    check(&run, &base, spike, &format!("{scenario}: 50 m spikes"));
    assert!(run.summary.gate_resets.is_empty(), "{:?}", run.summary.gate_resets);
}

/// The 100 fixes from +1200 s offset 700 m north with their usual std, checked.
fn block_of_100_fixes_offset_700m(scenario: &str) {
    let dir = tempfile::tempdir().unwrap();
    let Some(base) = run_on_copy(dir.path(), scenario, &clean, "") else { return };
    let (a, b) = (T0_S + 1200.0, T0_S + 1300.0);
    let block = move |t: f64| t >= a - 0.5 && t < b - 0.5;
    let dir = tempfile::tempdir().unwrap();
    let run = run_on_copy(dir.path(), scenario, &gnss_fault(block, |c| shift_north(c, 700.0)), "").unwrap();
    check(&run, &base, move |t| t >= a - 0.5 && t < b + 0.5, &format!("{scenario}: 700 m block"));
    assert!(run.summary.gate_resets.is_empty(), "{:?}", run.summary.gate_resets);
}

/// The fixes from +1800 s to +2100 s with their position std divided by 10, checked.
fn stretch_with_std_understated_10x(scenario: &str) {
    let dir = tempfile::tempdir().unwrap();
    let Some(base) = run_on_copy(dir.path(), scenario, &clean, "") else { return };
    let (a, b) = (T0_S + 1800.0, T0_S + 2100.0);
    let stretch = move |t: f64| t >= a - 0.5 && t < b - 0.5;
    let edit = gnss_fault(stretch, |c| {
        for v in c.iter_mut().take(7).skip(4) {
            let s: f64 = v.parse().unwrap();
            *v = format!("{:.5}", s / 10.0);
        }
    });
    let dir = tempfile::tempdir().unwrap();
    let run = run_on_copy(dir.path(), scenario, &edit, "").unwrap();
    check(&run, &base, move |t| t >= a - 0.5 && t < b + 0.5, &format!("{scenario}: std understated 10×"));
}

#[test]
fn isolated_50m_spikes_are_rejected() {
    isolated_50m_spikes(SCENARIO);
}

#[test]
fn a_block_of_100_fixes_offset_700m_is_held_out() {
    block_of_100_fixes_offset_700m(SCENARIO);
}

#[test]
fn a_stretch_with_a_10x_understated_std_does_not_pull_the_solution_away() {
    stretch_with_std_understated_10x(SCENARIO);
}

#[test]
fn constraints_isolated_50m_spikes_are_rejected() {
    isolated_50m_spikes(CONSTRAINTS);
}

#[test]
fn constraints_a_block_of_100_fixes_offset_700m_is_held_out() {
    block_of_100_fixes_offset_700m(CONSTRAINTS);
}

#[test]
fn constraints_a_stretch_with_a_10x_understated_std_does_not_pull_the_solution_away() {
    stretch_with_std_understated_10x(CONSTRAINTS);
}

#[test]
fn a_max_residual_bound_rejects_a_spike_the_gate_lets_through() {
    // 25 m spikes right after a GNSS outage (a large covariance: the χ² gate accepts them);
    // `max_residual_m: 10` rejects them.
    let dir = tempfile::tempdir().unwrap();
    let spike = |t: f64| (t - (T0_S + 1000.0)).abs() < 0.5;
    let outage = |t: f64| t > T0_S + 940.0 && t < T0_S + 1000.0 - 0.5;
    let edit = |name: &str, text: String| {
        let text = gnss_fault(spike, |c| shift_north(c, 25.0))(name, text);
        if name != "gnss_bestgps_1hz.txt" {
            return text;
        }
        map_lines(&text, |t, l| (!outage(t)).then(|| l.to_string()))
    };
    let Some(open) = run_on_copy(dir.path(), SCENARIO, &edit, "") else { return };
    let bounded_scenario = |dir: &std::path::Path| {
        let repo = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(repo.join(SCENARIO)).unwrap();
        let text = text.replacen(
            "      gate_probability: 0.9999\n",
            "      gate_probability: 0.9999\n      max_residual_m: 10.0\n",
            1,
        );
        let p = dir.join("bounded.yaml");
        std::fs::write(&p, text).unwrap();
        p
    };
    let dir = tempfile::tempdir().unwrap();
    let sc = bounded_scenario(dir.path());
    let sc_rel = sc.to_str().unwrap().to_string();
    let bounded = run_on_copy(dir.path(), &sc_rel, &edit, "").unwrap();
    let after = |t: f64| t > T0_S + 1000.5 && t < T0_S + 1010.0;
    let (e_open, _) = open.max(after);
    let (e_bounded, _) = bounded.max(after);
    eprintln!(
        "25 m spike after a 60 s outage: max error next 10 s {e_open:.2} m open, {e_bounded:.2} m bounded"
    );
    assert!(bounded.summary.measurements[0].rejected_by_bound >= 1, "{:?}", bounded.summary.measurements[0]);
    assert!(e_bounded < e_open, "{e_bounded} vs {e_open}");
}
