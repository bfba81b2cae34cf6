//! CMA-ES, the (μ/μ_W, λ) covariance matrix adaptation evolution strategy with the default
//! strategy parameters of N. Hansen, *The CMA Evolution Strategy: A Tutorial*
//! (arXiv:1604.00772; the positive-weights variant of its `purecmaes.m`): rank-one update with
//! cumulation (evolution path `p_c`, stalled by `h_σ`), rank-μ update, cumulative step-size
//! adaptation (path `p_σ`), and a lazy eigendecomposition of `C`.
//!
//! Ask/tell: [`Cmaes::ask`] samples one generation of λ candidates, [`Cmaes::tell`] takes
//! their objective values (minimised; `NaN` ranks last) in the same order. Everything —
//! sampling (ChaCha8 seeded with the given seed, Box–Muller normals), the ranking (ties broken
//! by candidate index), the update — is a deterministic function of the seed and the told
//! values, so replaying the tells of a log rebuilds the optimiser bit for bit (resume), and the
//! order or the threads in which a caller evaluated the candidates cannot matter.
//!
//! Bounds: with [`Cmaes::with_box`] every sampled coordinate is mirrored into `[lo, hi]`
//! (reflection at the walls, repeated) and the repaired candidate is what is returned, told
//! and used in the update.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The optimiser state.
#[derive(Clone, Debug)]
pub struct Cmaes {
    n: usize,
    /// Population size λ.
    pub lambda: usize,
    mu: usize,
    weights: Vec<f64>,
    mueff: f64,
    cc: f64,
    cs: f64,
    c1: f64,
    cmu: f64,
    damps: f64,
    chi_n: f64,
    mean: DVector<f64>,
    sigma: f64,
    pc: DVector<f64>,
    ps: DVector<f64>,
    c: DMatrix<f64>,
    b: DMatrix<f64>,
    d: DVector<f64>,
    inv_sqrt_c: DMatrix<f64>,
    eigen_eval: usize,
    /// Function evaluations told so far.
    pub evaluations: usize,
    /// Generations told so far.
    pub generation: usize,
    rng: ChaCha8Rng,
    bounds: Option<(f64, f64)>,
    pending: Option<Vec<DVector<f64>>>,
}

/// Default population size 4 + ⌊3 ln n⌋.
pub fn default_lambda(n: usize) -> usize {
    4 + (3.0 * (n as f64).ln()).floor() as usize
}

impl Cmaes {
    /// A strategy at `mean` with step size `sigma`, population `lambda` (None: the default)
    /// and RNG seed `seed`.
    pub fn new(mean: &[f64], sigma: f64, lambda: Option<usize>, seed: u64) -> Cmaes {
        let n = mean.len().max(1);
        let nf = n as f64;
        let lambda = lambda.unwrap_or_else(|| default_lambda(n)).max(2);
        let mu_f = lambda as f64 / 2.0;
        let mu = lambda / 2;
        let mut weights: Vec<f64> = (1..=mu).map(|i| (mu_f + 0.5).ln() - (i as f64).ln()).collect();
        let s: f64 = weights.iter().sum();
        weights.iter_mut().for_each(|w| *w /= s);
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
        let damps = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        Cmaes {
            n,
            lambda,
            mu,
            weights,
            mueff,
            cc,
            cs,
            c1,
            cmu,
            damps,
            chi_n,
            mean: DVector::from_column_slice(mean),
            sigma,
            pc: DVector::zeros(n),
            ps: DVector::zeros(n),
            c: DMatrix::identity(n, n),
            b: DMatrix::identity(n, n),
            d: DVector::from_element(n, 1.0),
            inv_sqrt_c: DMatrix::identity(n, n),
            eigen_eval: 0,
            evaluations: 0,
            generation: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            bounds: None,
            pending: None,
        }
    }

    /// Candidates are mirrored into `[lo, hi]` in every coordinate.
    pub fn with_box(mut self, lo: f64, hi: f64) -> Cmaes {
        self.bounds = Some((lo, hi));
        self
    }

    /// The distribution mean.
    pub fn mean(&self) -> Vec<f64> {
        self.mean.iter().copied().collect()
    }

    /// The step size σ.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Ratio of the largest to the smallest axis of the distribution.
    pub fn axis_ratio(&self) -> f64 {
        let (mx, mn) = self.d.iter().fold((0.0f64, f64::INFINITY), |(a, b), &x| (a.max(x), b.min(x)));
        mx / mn
    }

    fn normal(&mut self) -> f64 {
        const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
        let u1 = ((self.rng.next_u64() >> 11) as f64 + 1.0) * SCALE;
        let u2 = (self.rng.next_u64() >> 11) as f64 * SCALE;
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// One generation's λ candidates (asking again before telling returns the same ones).
    pub fn ask(&mut self) -> Vec<Vec<f64>> {
        if self.pending.is_none() {
            let mut xs = Vec::with_capacity(self.lambda);
            for _ in 0..self.lambda {
                let z = DVector::from_iterator(self.n, (0..self.n).map(|_| self.normal()));
                let mut x = &self.mean + self.sigma * (&self.b * z.component_mul(&self.d));
                if let Some((lo, hi)) = self.bounds {
                    x.iter_mut().for_each(|v| *v = mirror(*v, lo, hi));
                }
                xs.push(x);
            }
            self.pending = Some(xs);
        }
        self.pending.as_ref().map(|xs| xs.iter().map(|x| x.iter().copied().collect()).collect()).unwrap_or_default()
    }

    /// Tells the objective values (minimised) of the last [`ask`](Self::ask)ed candidates, in
    /// their order; `NaN` ranks after every number. Panics if `f` does not have λ values or
    /// nothing was asked (a caller bug, not bad input).
    pub fn tell(&mut self, f: &[f64]) {
        let xs = self.pending.take().expect("tell without ask");
        assert_eq!(f.len(), xs.len(), "tell needs one value per candidate");
        let mut order: Vec<usize> = (0..xs.len()).collect();
        let key = |v: f64| if v.is_nan() { f64::INFINITY } else { v };
        order.sort_by(|&a, &b| key(f[a]).total_cmp(&key(f[b])).then((f[a].is_nan()).cmp(&f[b].is_nan())).then(a.cmp(&b)));
        let n = self.n as f64;
        self.evaluations += xs.len();
        self.generation += 1;
        let old = self.mean.clone();
        let mut mean = DVector::zeros(self.n);
        for (w, &i) in self.weights.iter().zip(&order) {
            mean += *w * &xs[i];
        }
        self.mean = mean;
        let step = (&self.mean - &old) / self.sigma;
        self.ps = (1.0 - self.cs) * &self.ps + (self.cs * (2.0 - self.cs) * self.mueff).sqrt() * (&self.inv_sqrt_c * &step);
        let ps_norm = self.ps.norm();
        let hsig = ps_norm / (1.0 - (1.0 - self.cs).powf(2.0 * self.evaluations as f64 / self.lambda as f64)).sqrt() / self.chi_n
            < 1.4 + 2.0 / (n + 1.0);
        let hs = if hsig { 1.0 } else { 0.0 };
        self.pc = (1.0 - self.cc) * &self.pc + hs * (self.cc * (2.0 - self.cc) * self.mueff).sqrt() * &step;
        let mut rank_mu = DMatrix::zeros(self.n, self.n);
        for (w, &i) in self.weights.iter().zip(&order).take(self.mu) {
            let y = (&xs[i] - &old) / self.sigma;
            rank_mu += *w * &y * y.transpose();
        }
        self.c = (1.0 - self.c1 - self.cmu) * &self.c
            + self.c1 * (&self.pc * self.pc.transpose() + (1.0 - hs) * self.cc * (2.0 - self.cc) * &self.c)
            + self.cmu * rank_mu;
        self.sigma *= ((self.cs / self.damps) * (ps_norm / self.chi_n - 1.0)).exp();
        if (self.evaluations - self.eigen_eval) as f64 > self.lambda as f64 / (self.c1 + self.cmu) / n / 10.0 {
            self.eigen_eval = self.evaluations;
            // Symmetrise from the upper triangle, as the tutorial does.
            for i in 0..self.n {
                for j in 0..i {
                    self.c[(i, j)] = self.c[(j, i)];
                }
            }
            let e = nalgebra::SymmetricEigen::new(self.c.clone());
            self.b = e.eigenvectors;
            self.d = e.eigenvalues.map(|v| v.max(1e-300).sqrt());
            let inv = self.d.map(|v| 1.0 / v);
            self.inv_sqrt_c = &self.b * DMatrix::from_diagonal(&inv) * self.b.transpose();
        }
    }
}

/// `x` reflected into `[lo, hi]` (repeatedly, for far-out values).
pub fn mirror(x: f64, lo: f64, hi: f64) -> f64 {
    if !x.is_finite() {
        return lo;
    }
    let w = hi - lo;
    let mut t = (x - lo).rem_euclid(2.0 * w);
    if t > w {
        t = 2.0 * w - t;
    }
    lo + t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum()
    }

    fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2).map(|w| 100.0 * (w[0] * w[0] - w[1]).powi(2) + (w[0] - 1.0).powi(2)).sum()
    }

    /// Evaluations until f < target, as `purecmaes.m` counts them (whole generations), or
    /// None within `max_evals`; also the best f.
    fn solve(f: fn(&[f64]) -> f64, n: usize, seed: u64, target: f64, max_evals: usize) -> (Option<usize>, f64) {
        // The tutorial's setting: x0 ~ U[0, 1]^n, σ0 = 0.3.
        let mut r = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        let x0: Vec<f64> = (0..n).map(|_| (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64).collect();
        let mut es = Cmaes::new(&x0, 0.3, None, seed);
        let mut best = f64::INFINITY;
        while es.evaluations < max_evals {
            let xs = es.ask();
            let v: Vec<f64> = xs.iter().map(|x| f(x)).collect();
            es.tell(&v);
            best = v.iter().copied().fold(best, f64::min);
            if best < target {
                return (Some(es.evaluations), best);
            }
        }
        (None, best)
    }

    fn median(mut v: Vec<usize>) -> usize {
        v.sort();
        v[v.len() / 2]
    }

    #[test]
    fn default_parameters_are_the_tutorials() {
        let es = Cmaes::new(&[0.0; 10], 0.3, None, 1);
        assert_eq!(es.lambda, 10);
        assert_eq!(es.mu, 5);
        assert!((es.mueff - 3.1672).abs() < 1e-3, "{}", es.mueff);
        assert!((es.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(es.weights.windows(2).all(|w| w[0] > w[1]));
    }

    #[test]
    fn sphere_10d_reaches_1e_10_within_the_published_number_of_evaluations() {
        // Published: about 1200-1600 f-evaluations (λ = 10) from σ0 = 0.3 on the 10-D sphere.
        let evals: Vec<usize> =
            (1..=9).map(|s| solve(sphere, 10, s, 1e-10, 10_000).0.unwrap_or_else(|| panic!("seed {s} did not reach 1e-10"))).collect();
        let m = median(evals.clone());
        eprintln!("sphere 10-D, evaluations to 1e-10 (seeds 1-9): {evals:?}, median {m}");
        assert!((1000..=2000).contains(&m), "median {m} evaluations: {evals:?}");
    }

    #[test]
    fn rosenbrock_10d_reaches_1e_10_within_the_published_number_of_evaluations() {
        // Published: about 5000-7000 f-evaluations for the 10-D Rosenbrock function; a few runs
        // end in the local minimum near x1 = -1 instead.
        let res: Vec<(Option<usize>, f64)> = (1..=9).map(|s| solve(rosenbrock, 10, s, 1e-10, 100_000)).collect();
        let ok: Vec<usize> = res.iter().filter_map(|r| r.0).collect();
        assert!(ok.len() >= 6, "only {} of 9 runs reached 1e-10: {res:?}", ok.len());
        let m = median(ok.clone());
        eprintln!("rosenbrock 10-D: {} of 9 reached 1e-10, evaluations {ok:?}, median {m}", ok.len());
        assert!((4000..=9000).contains(&m), "median {m} evaluations: {ok:?}");
    }

    #[test]
    fn same_seed_same_run_and_tell_order_is_candidate_order() {
        let run = |seed| {
            let mut es = Cmaes::new(&[0.5; 4], 0.3, None, seed).with_box(0.0, 1.0);
            let mut trace = Vec::new();
            for _ in 0..20 {
                let xs = es.ask();
                assert_eq!(es.ask(), xs, "asking twice gives the same generation");
                assert!(xs.iter().flatten().all(|v| (0.0..=1.0).contains(v)));
                let v: Vec<f64> = xs.iter().map(|x| rosenbrock(x)).collect();
                es.tell(&v);
                trace.push((xs, v));
            }
            (trace, es.mean(), es.sigma())
        };
        let (a, b) = (run(7), run(7));
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
        assert_ne!(format!("{:?}", run(8).1), format!("{:?}", a.1));
    }

    #[test]
    fn nan_values_rank_last() {
        let mut a = Cmaes::new(&[0.5; 3], 0.2, Some(6), 3);
        let mut b = a.clone();
        let xs = a.ask();
        b.ask();
        let f: Vec<f64> = xs.iter().map(|x| sphere(x)).collect();
        let worst = f.iter().copied().fold(0.0, f64::max);
        let mut g = f.clone();
        let imax = f.iter().position(|v| *v == worst).unwrap();
        g[imax] = f64::NAN;
        a.tell(&f);
        b.tell(&g);
        // λ = 6, μ = 3: the worst candidate takes no part in the mean either way.
        assert_eq!(a.mean(), b.mean());
    }

    #[test]
    fn mirror_reflects_into_the_box() {
        assert_eq!(mirror(0.25, 0.0, 1.0), 0.25);
        assert!((mirror(1.25, 0.0, 1.0) - 0.75).abs() < 1e-12);
        assert!((mirror(-0.25, 0.0, 1.0) - 0.25).abs() < 1e-12);
        assert!((mirror(2.25, 0.0, 1.0) - 0.25).abs() < 1e-12);
        assert_eq!(mirror(f64::NAN, 0.0, 1.0), 0.0);
    }
}
