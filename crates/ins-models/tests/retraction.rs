//! The INS retraction and its inverse: (x ⊕ δ) ⊖ x = δ for any state anywhere on Earth (high
//! latitudes and the antimeridian included), any attitude, attitude errors up to 3 rad, position
//! errors up to 100 km, IMU errors, 15 and 21 states, with or without a plug-in block and with
//! or without stochastic clones of the position and the attitude added at run time; and
//! x ⊖ x = 0 (to rounding).

use estimator_core::{BlockValue, ErrorState, StateLayout};
use ins_models::rotation::euler_to_quaternion;
use ins_models::state::{
    ExtraBlockSpec, ExtraProcess, ExtraStates, ImuErrorBlocks, ImuErrors, InsBlocks, InsState,
};
use ins_models::{Geodetic, ImuIncrement, Pva};
use nalgebra::Vector3;
use proptest::prelude::*;

fn v3() -> impl Strategy<Value = Vector3<f64>> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

fn state(lat: f64, lon: f64, rpy: Vector3<f64>, scales: bool, plugin: bool) -> (StateLayout, InsState) {
    let mut layout = StateLayout::new();
    let blocks =
        InsBlocks::add_to(&mut layout, ImuErrorBlocks { biases: true, scale_factors: scales }).unwrap();
    let pva = Pva {
        pos: Geodetic::from_deg(lat, lon, 250.0),
        vel_n: Vector3::new(12.0, -3.0, 0.4),
        q_bn: euler_to_quaternion(&Vector3::new(rpy.x * 3.1, rpy.y * 1.55, rpy.z * 3.1)),
    };
    let errors = ImuErrors {
        gyro_bias_radps: Vector3::new(1e-4, -2e-4, 3e-5),
        accel_bias_mps2: Vector3::new(0.01, -0.02, 0.005),
        gyro_scale: Vector3::new(1e-4, 2e-4, -3e-4),
        accel_scale: Vector3::new(-1e-4, 5e-4, 2e-4),
    };
    let first =
        ImuIncrement { t_s: 0.0, dt_s: 0.01, dtheta_rad: Vector3::zeros(), dvel_mps: Vector3::zeros() };
    let mut x = InsState::new(pva, errors, blocks, &first);
    if plugin {
        let spec = ExtraBlockSpec {
            name: "plugin".into(),
            initial: vec![0.3, -1.2],
            initial_std: vec![0.1; 2],
            process: ExtraProcess::RandomConstant,
        };
        x.extra = ExtraStates::add_to(&mut layout, vec![spec]).unwrap();
    }
    (layout, x)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1024, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn difference_inverts_inject(
        lat in -89.5..89.5f64, lon in -180.0..180.0f64, rpy in v3(),
        dr in v3(), dv in v3(), phi_dir in v3(), phi_norm in 0.0..3.0f64, de in v3(),
        scales in any::<bool>(), plugin in any::<bool>(), clones in any::<bool>(),
        dr_c in v3(), phi_c_dir in v3(), phi_c_norm in 0.0..3.0f64,
    ) {
        let (mut layout, mut x) = state(lat, lon, rpy, scales, plugin);
        // Stochastic clones of the pose (taken, then the pose moved on, so they differ).
        let clone_ids = clones.then(|| {
            let (pc, ac) = (layout.add("pos_clone", 3).unwrap(), layout.add("att_clone", 3).unwrap());
            x.add_block(&layout, pc, BlockValue::CloneOf(x.blocks.pos)).unwrap();
            x.add_block(&layout, ac, BlockValue::CloneOf(x.blocks.att)).unwrap();
            x.pva.pos = ins_models::earth::offset_ned(&x.pva.pos, &Vector3::new(30.0, -20.0, 1.0));
            x.pva.q_bn = ins_models::rotation::rotvec_to_quaternion(&Vector3::new(0.0, 0.0, 0.5)) * x.pva.q_bn;
            (pc, ac)
        });
        let n = layout.dim();
        let b = x.blocks;
        // δ over the whole layout: 100 km, 10 m/s, |φ| < 3 rad, IMU errors, plug-in values.
        let mut dx: Vec<f64> = (0..n).map(|i| de[i % 3] * 1e-3 * (1.0 + i as f64)).collect();
        let put = |dx: &mut Vec<f64>, o: usize, v: Vector3<f64>| dx[o..o + 3].copy_from_slice(v.as_slice());
        put(&mut dx, layout.offset(b.pos), dr * 1e5);
        put(&mut dx, layout.offset(b.vel), dv * 10.0);
        let phi = if phi_dir.norm() > 1e-3 { phi_dir.normalize() * phi_norm } else { Vector3::zeros() };
        put(&mut dx, layout.offset(b.att), phi);
        if let Some((pc, ac)) = clone_ids {
            put(&mut dx, layout.offset(pc), dr_c * 1e5);
            let phi_c =
                if phi_c_dir.norm() > 1e-3 { phi_c_dir.normalize() * phi_c_norm } else { Vector3::zeros() };
            put(&mut dx, layout.offset(ac), phi_c);
        }
        let mut y = x.clone();
        y.inject(&layout, &dx);
        let mut back = vec![f64::NAN; n];
        y.difference(&layout, &x, &mut back);
        for i in 0..n {
            let (name, comp) = layout.locate(i).map(|(bl, c)| (bl.name.clone(), c)).unwrap();
            // Position: metres through radians (ulp of a latitude ≈ 1e-9 m, ×1e5 m of offset);
            // attitude: the rotation log near π.
            let tol = 1e-9 * (1.0 + dx[i].abs()) + if name.starts_with("pos") { 1e-6 } else { 0.0 };
            prop_assert!((back[i] - dx[i]).abs() <= tol, "{name}[{comp}]: δ {} back {}", dx[i], back[i]);
        }
        x.difference(&layout, &x, &mut back);
        // q ⊗ q⁻¹ is the identity to rounding.
        prop_assert!(back.iter().all(|v| v.abs() <= 1e-15), "x ⊖ x = {back:?}");
    }
}

/// Blocks added at run time (`ErrorState::add_block`): a clone of the velocity and a plug-in
/// value join the retraction additively at their offsets, (x ⊕ δ) ⊖ x = δ still holds over the
/// grown layout, and removing the clone leaves the other blocks where the layout puts them.
/// Clones of the position and the attitude keep their geodetic and quaternion values and their
/// retractions (checked against `pos` and `att` given the same δ), and can be removed.
#[test]
fn run_time_blocks_join_the_retraction() {
    let (mut layout, mut x) = state(30.0, 114.0, Vector3::new(0.1, 0.2, 0.3), false, true);
    let vel = x.blocks.vel;
    let c = layout.add("vel_clone", 3).unwrap();
    x.add_block(&layout, c, BlockValue::CloneOf(vel)).unwrap();
    assert_eq!(x.extra.value(c).unwrap(), x.pva.vel_n.as_slice());
    let s = layout.add("seg", 1).unwrap();
    x.add_block(&layout, s, BlockValue::Values(&[4.0])).unwrap();
    let n = layout.dim();
    let dx: Vec<f64> = (0..n).map(|i| 1e-3 * (1.0 + i as f64)).collect();
    let mut y = x.clone();
    y.inject(&layout, &dx);
    let mut back = vec![f64::NAN; n];
    y.difference(&layout, &x, &mut back);
    for (i, (b, d)) in back.iter().zip(&dx).enumerate() {
        let tol = 1e-9 * (1.0 + d.abs()) + 1e-6;
        assert!((b - d).abs() <= tol, "component {i}: δ {d} back {b}");
    }
    let o = layout.offset(c);
    assert!((y.extra.value(c).unwrap()[2] - (x.pva.vel_n.z + dx[o + 2])).abs() < 1e-15);
    x.remove_block(&layout, c).unwrap();
    layout.remove(c).unwrap();
    assert_eq!(x.extra.value(c), None);
    assert_eq!(layout.offset(s), o);
    assert_eq!(x.extra.value(s).unwrap(), &[4.0]);
    let e = x.remove_block(&layout, x.blocks.att).unwrap_err();
    assert!(e.contains("'att' is not a plug-in block"), "{e}");

    // Pose clones: same values as the pose, the same retraction for the same δ.
    let p = layout.add("pos_clone", 3).unwrap();
    x.add_block(&layout, p, BlockValue::CloneOf(x.blocks.pos)).unwrap();
    let a = layout.add("att_clone", 3).unwrap();
    x.add_block(&layout, a, BlockValue::CloneOf(x.blocks.att)).unwrap();
    let a2 = layout.add("att_clone_of_clone", 3).unwrap();
    x.add_block(&layout, a2, BlockValue::CloneOf(a)).unwrap();
    assert_eq!(x.clones.pos(p), Some(&x.pva.pos));
    assert_eq!(x.clones.att(a), Some(&x.pva.q_bn));
    assert_eq!(x.clones.att(a2), Some(&x.pva.q_bn));
    let n = layout.dim();
    let mut dx = vec![0.0; n];
    let (dr, phi) = ([120.0, -75.0, 3.0], [0.2, -0.1, 1.5]);
    for (block, v) in [(x.blocks.pos, dr), (p, dr), (x.blocks.att, phi), (a, phi), (a2, phi)] {
        dx[layout.offset(block)..layout.offset(block) + 3].copy_from_slice(&v);
    }
    let mut y = x.clone();
    y.inject(&layout, &dx);
    assert_eq!(y.clones.pos(p), Some(&y.pva.pos), "the clone moves as the position");
    assert_eq!(y.clones.att(a), Some(&y.pva.q_bn), "the clone turns as the attitude");
    let mut back = vec![f64::NAN; n];
    y.difference(&layout, &x, &mut back);
    for (i, (b, d)) in back.iter().zip(&dx).enumerate() {
        assert!((b - d).abs() <= 1e-9 * (1.0 + d.abs()) + 1e-6, "component {i}: δ {d} back {b}");
    }
    let mut bad = y.clone();
    bad.clones.att[0].value =
        nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
    assert_eq!(bad.check_finite(), Err("att_clone".to_string()));
    x.remove_block(&layout, p).unwrap();
    layout.remove(p).unwrap();
    assert_eq!(x.clones.pos(p), None);
    assert_eq!(x.clones.att(a), Some(&x.pva.q_bn));
    let bad_dim = layout.add("bad", 2).unwrap();
    let e = x.add_block(&layout, bad_dim, BlockValue::CloneOf(x.blocks.pos)).unwrap_err();
    assert!(e.contains("3 components"), "{e}");
}
