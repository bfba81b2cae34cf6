//! Local observability of the EKF model (thesis section 5.2.3, (5.20)–(5.23), Hermann and
//! Krener 1977): the rank of the matrix of the gradients of the output and its first
//! `n − 1` time derivatives (Lie derivatives along `f_c`),
//!
//! ```text
//! O = [∂h/∂x; ∂h_1/∂x; …; ∂h_{n−1}/∂x],   h_{k+1} = ∂h_k/∂x f_c (+ ∂h_k/∂u u̇ + …)       (5.20)–(5.23)
//! ```
//!
//! evaluated at a set point `(x_a, u_a)` with a static input (`u̇ = ü = … = 0`, "a static task
//! space w_mod for standing"). At an equilibrium (`f_c(x_a, u_a) = 0`) the terms with second
//! derivatives of `h_k` are multiplied by `f_c = 0`, so exactly `∂h_k/∂x = (∂h/∂x) A^k` with
//! `A = ∂f_c/∂x` — the Kalman observability matrix of the linearisation, whose `A` comes from
//! the dual-number Jacobian of [`EkfModel`] (exact to rounding). [`observability_matrix`]
//! checks the equilibrium and builds `O` for outputs that are states (`y = x_i`) or state
//! derivatives (`y = ẋ_i = f_c,i(x)`, e.g. `φ̈`).
//!
//! The rank is taken from the singular values of `O` with its rows scaled to unit length
//! (rank is invariant to that, the numbers are then comparable): rank = number of singular
//! values above `rel_tol · σ_max`.

use super::ekf_model::{AxisInput, EkfModel};
use nalgebra::{DMatrix, RowVector5, Vector5};

/// One output component.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Output {
    /// `y = x_i`.
    State(usize),
    /// `y = ẋ_i = f_c,i(x, u)`.
    Rate(usize),
}

/// `O` (module doc) and its scaled singular values, largest first.
#[derive(Clone, Debug)]
pub struct Observability {
    pub matrix: DMatrix<f64>,
    pub singular_values: Vec<f64>,
}

impl Observability {
    /// Number of singular values above `rel_tol · σ_max`.
    pub fn rank(&self, rel_tol: f64) -> usize {
        let max = self.singular_values.first().copied().unwrap_or(0.0);
        self.singular_values.iter().filter(|s| **s > rel_tol * max).count()
    }
}

/// `O` of (5.23) for `outputs` at `(x_a, u)`; errors unless `x_a` is an equilibrium
/// (`|f_c| ≤ tol` componentwise, with `tol` in the state's units per second).
pub fn observability_matrix(
    model: &EkfModel,
    u: &AxisInput,
    x_a: &Vector5<f64>,
    outputs: &[Output],
    tol: f64,
) -> Result<Observability, String> {
    let (f, a) = model.derivative_and_jacobian(u, x_a);
    if let Some((i, v)) = f.iter().enumerate().find(|(_, v)| v.is_nan() || v.abs() > tol) {
        return Err(format!("expected an equilibrium (|f_c| <= {tol}), found f_c[{i}] = {v} at x = {:?}", x_a.as_slice()));
    }
    let n = 5;
    let mut o = DMatrix::zeros(outputs.len() * n, n);
    for (j, out) in outputs.iter().enumerate() {
        let mut row: RowVector5<f64> = match *out {
            Output::State(i) => {
                let mut r = RowVector5::zeros();
                r[i] = 1.0;
                r
            }
            Output::Rate(i) => a.row(i).into_owned(),
        };
        for k in 0..n {
            let norm = row.norm();
            let scaled = if norm > 0.0 { row / norm } else { row };
            o.row_mut(k * outputs.len() + j).copy_from(&scaled);
            row *= a;
        }
    }
    let mut singular_values: Vec<f64> = o.clone().singular_values().iter().copied().collect();
    singular_values.sort_by(|x, y| y.total_cmp(x));
    Ok(Observability { matrix: o, singular_values })
}

/// The measurement of (5.16): `y = [z, φ, ż, φ̇]`.
pub const MEASUREMENT_5_16: [Output; 4] = [Output::State(0), Output::State(1), Output::State(2), Output::State(3)];

/// The thesis's counter-example: `y = [φ, φ̇, φ̈]`.
pub const INCLINATION_ONLY: [Output; 3] = [Output::State(1), Output::State(3), Output::Rate(3)];
