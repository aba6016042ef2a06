//! Sensor-to-body axis mapping used by the IMU reader.
//!
//! Named permutations come from [`ins_models::rotation::axis_permutation`]: three letters,
//! one per sensor axis x, y, z, each one of `f b r l d u` (forward, backward, right, left,
//! down, up): `rfu` means x = right, y = forward, z = up. The result C maps sensor to body
//! FRD: body = C · sensor, and must be a proper rotation (right-handed axes). A matrix given
//! in the scenario (`sensor_to_body`) is checked by [`check_rotation`].

use nalgebra::Matrix3;

/// The sensor→body matrix of a named permutation (e.g. `rfu`, `frd`, `flu`).
pub fn axis_permutation(name: &str) -> Result<Matrix3<f64>, String> {
    ins_models::rotation::axis_permutation(name).map_err(|e| e.to_string())
}

/// Check that a matrix given by rows is a rotation (orthonormal to 1e-3, determinant +1).
pub fn check_rotation(rows: &[[f64; 3]; 3]) -> Result<Matrix3<f64>, String> {
    let c = Matrix3::from_fn(|i, j| rows[i][j]);
    if c.iter().any(|v| !v.is_finite()) {
        return Err("matrix has a non-finite element".to_string());
    }
    let err = (c * c.transpose() - Matrix3::identity()).abs().max();
    if err > 1e-3 {
        return Err(format!("matrix is not orthonormal (max |C·Cᵀ − I| = {err:.2e} > 1e-3)"));
    }
    let det = c.determinant();
    if (det - 1.0).abs() > 1e-2 {
        return Err(format!("matrix is not a proper rotation (determinant {det:.4}, expected +1)"));
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn readers_axes_rfu() {
        let c = axis_permutation("rfu").unwrap_or_else(|e| panic!("{e}"));
        // Sensor (right, forward, up) = (1, 2, 3) → body (forward, right, down) = (2, 1, −3).
        let b = c * Vector3::new(1.0, 2.0, 3.0);
        assert_eq!(b, Vector3::new(2.0, 1.0, -3.0));
        assert_eq!(axis_permutation("frd").ok(), Some(Matrix3::identity()));
        assert!(axis_permutation("ffd").is_err());
        assert!(axis_permutation("rfd").is_err()); // left-handed
        assert!(axis_permutation("xyz").is_err());
    }

    #[test]
    fn readers_axes_check_rotation() {
        let rows = [[-0.98866, -0.09259, 0.11823], [-0.09324, 0.99564, 0.0], [-0.11772, -0.01102, -0.99299]];
        assert!(check_rotation(&rows).is_ok());
        assert!(check_rotation(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]).is_err());
        assert!(check_rotation(&[[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).is_err());
    }
}
