//! Small dense kernels used by the update, written to run on preallocated buffers without heap
//! allocation: an in-place Cholesky factorisation and the triangular solves.

use nalgebra::DMatrix;

/// Factorises the leading `m × m` block of `a` in place as L Lᵀ (lower triangle holds L; the
/// strict upper triangle is left unspecified). Returns false when the matrix is not positive
/// definite (a pivot ≤ 0 or non-finite).
pub fn cholesky_in_place(a: &mut DMatrix<f64>, m: usize) -> bool {
    for j in 0..m {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let ljj = d.sqrt();
        a[(j, j)] = ljj;
        for i in j + 1..m {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / ljj;
        }
    }
    true
}

/// Solves L w = b in place (forward substitution) with L from [`cholesky_in_place`].
pub fn forward_substitute(l: &DMatrix<f64>, b: &mut [f64]) {
    let m = b.len();
    for i in 0..m {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
}

/// Solves Lᵀ x = w in place (backward substitution).
pub fn backward_substitute(l: &DMatrix<f64>, b: &mut [f64]) {
    let m = b.len();
    for i in (0..m).rev() {
        let mut s = b[i];
        for k in i + 1..m {
            s -= l[(k, i)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
}

/// X = B A⁻¹ row by row, A = L Lᵀ with L from [`cholesky_in_place`]: for each of the first
/// `n` rows r solves A x_rᵀ = b_rᵀ into row r of `x`; `w`, of the order m of A, is the work
/// row. The gain solve K = PHᵀ S⁻¹ of the update and the observed-subspace rescale share it.
pub fn solve_rows(l: &DMatrix<f64>, b: &DMatrix<f64>, x: &mut DMatrix<f64>, w: &mut [f64], n: usize) {
    let m = w.len();
    for r in 0..n {
        for i in 0..m {
            w[i] = b[(r, i)];
        }
        forward_substitute(l, w);
        backward_substitute(l, w);
        for i in 0..m {
            x[(r, i)] = w[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_spd_system() {
        let a0 = DMatrix::from_row_slice(3, 3, &[4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0]);
        let mut a = a0.clone();
        assert!(cholesky_in_place(&mut a, 3));
        let mut x = [1.0, -2.0, 0.5];
        let b = x;
        forward_substitute(&a, &mut x);
        backward_substitute(&a, &mut x);
        let r = &a0 * nalgebra::DVector::from_column_slice(&x);
        for i in 0..3 {
            assert!((r[i] - b[i]).abs() < 1e-12);
        }
        let mut not_pd = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(!cholesky_in_place(&mut not_pd, 2));
    }
}
