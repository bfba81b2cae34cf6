//! Terrain of the simulated robot: the flat floor `z = 0` plus a list of features — boards
//! (boxes on the floor, the unknown-height obstacles of the thesis's experiments, chapter 6),
//! rough height fields and inclines (the slopes of section 6.5).
//!
//! Two queries:
//!
//! - [`Terrain::surface`] `(x, y) → (height, unit normal)`: the top surface seen from above
//!   (the highest of floor and features at `(x, y)`), for placing the robot and for tests.
//! - [`Terrain::penetration`] `p → (δ, n)`: penetration depth along the local unit normal
//!   used by the contact law ([`crate::sim::contact`]); `δ < 0` is a clearance. Each surface
//!   gives its own `(δ_i, n_i)` and the deepest one wins (`max δ_i`); for a point inside
//!   two solids at once this under-estimates the escape distance, which only matters for
//!   points already deep inside.
//!
//! Per feature:
//!
//! - floor: `δ = −z`, `n = e_z` — except inside the extent of a [`HeightField`], which
//!   *replaces* the floor there (so its heights may be negative: dips below the floor).
//! - [`Board`]: the solid box `[x_min, x_max] × [y_min, y_max] × [0, height]`. A point inside
//!   it is pushed out through the *nearest face* (the signed distance of a box): the top face
//!   `δ = height − z`, `n = e_z`, or a vertical side face, `δ` = horizontal distance to it,
//!   `n` its outward horizontal normal. So a sole point a few mm below the top (a loaded foot)
//!   is pushed up, while a toe that moves into the board's front wall well below the top is
//!   pushed back horizontally, as by a real wall (a toe stubbing the edge). Points outside
//!   the box do not feel it; the bottom face coincides with the floor.
//! - [`HeightField`]: heights on a regular grid, bilinear interpolation inside each cell,
//!   normal from the gradient of the interpolant, `n = (−h_x, −h_y, 1)/‖·‖`;
//!   `δ = n_z (h(x, y) − z)` (the perpendicular distance to the local tangent plane).
//! - [`Incline`]: the plane rising at `angle_rad` in the unit direction `d` (xy) from the line
//!   through `start` perpendicular to `d`: `s = (xy − start)·d`, height `s tan α` for `s > 0`,
//!   `n = (−sin α d, cos α)`, `δ = cos α (s tan α − z)` (exact distance to the plane). For
//!   `s ≤ 0` it is absent (the floor continues).
//!
//! [`HeightField::rough`] draws the heights from ChaCha8 (`rand_chacha`, the generator of the
//! framework's per-block RNG) seeded by the caller, uniformly in `[−amplitude, amplitude]`; bilinear
//! interpolation keeps every surface height inside that band.
//!
//! All types are plain data with serde (RON params of the block adapter) and
//! `deny_unknown_fields`. No query allocates.

use super::SimError;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// A box on the floor; see the module doc for its contact geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Board {
    /// \[m\]
    pub x_min: f64,
    /// \[m\]
    pub x_max: f64,
    /// \[m\]
    pub y_min: f64,
    /// \[m\]
    pub y_max: f64,
    /// Height of the top face above the floor \[m\].
    pub height_m: f64,
}

/// A regular grid of heights (relative to `z = 0`), bilinearly interpolated; replaces the
/// floor inside its extent `[origin, origin + (nx − 1, ny − 1) cell_m]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeightField {
    /// World xy of grid node `(0, 0)` \[m\].
    pub origin: [f64; 2],
    /// Grid spacing \[m\].
    pub cell_m: f64,
    /// Nodes along x (≥ 2).
    pub nx: usize,
    /// Nodes along y (≥ 2).
    pub ny: usize,
    /// `nx · ny` heights \[m\], node `(i, j)` at index `j · nx + i`.
    pub heights: Vec<f64>,
}

/// An inclined plane starting at a line on the floor; see the module doc.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Incline {
    /// Slope angle α (|α| < 90°) \[rad\].
    pub angle_rad: f64,
    /// Uphill direction in the xy plane (normalised on use; must not be zero).
    pub direction: [f64; 2],
    /// A point of the line (perpendicular to `direction`) where the incline begins \[m\].
    pub start: [f64; 2],
}

/// One terrain feature.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum TerrainFeature {
    /// A box on the floor.
    Board(Board),
    /// A height field.
    HeightField(HeightField),
    /// An incline.
    Incline(Incline),
}

/// The flat floor `z = 0` plus features.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Terrain {
    /// Features on the floor.
    #[serde(default)]
    pub features: Vec<TerrainFeature>,
    /// Yaw of the features' frame in the world, about the world z axis through the origin
    /// \[rad\]: the features are given in that frame (`p_world = R_z(yaw) p_features`). 0 (the
    /// default) places them in world coordinates; a scenario turned as a whole (the simulated
    /// robot's `start_yaw_rad`) turns its terrain with it.
    #[serde(default)]
    pub yaw_rad: f64,
}

impl HeightField {
    /// A random rough field over `extent = [x_min, x_max, y_min, y_max]` with spacing
    /// `cell_m` (the extent is rounded up to whole cells), heights uniform in
    /// `[−amplitude_m, amplitude_m]`, deterministic for `seed`.
    pub fn rough(seed: u64, extent: [f64; 4], cell_m: f64, amplitude_m: f64) -> Result<Self, SimError> {
        let [x0, x1, y0, y1] = extent;
        let valid = cell_m > 0.0 && cell_m.is_finite() && x1 > x0 && y1 > y0 && extent.iter().all(|v| v.is_finite());
        if !valid {
            return Err(SimError::InvalidParameter {
                what: "HeightField::rough extent / cell_m".into(),
                problem: format!("need x_min < x_max, y_min < y_max, cell_m > 0; found {extent:?}, {cell_m}"),
            });
        }
        if !(amplitude_m >= 0.0 && amplitude_m.is_finite()) {
            return Err(SimError::InvalidParameter {
                what: "HeightField::rough amplitude_m".into(),
                problem: format!("must be >= 0, found {amplitude_m}"),
            });
        }
        let nx = ((x1 - x0) / cell_m).ceil() as usize + 1;
        let ny = ((y1 - y0) / cell_m).ceil() as usize + 1;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        // Uniform in [0, 1) from the top 53 bits of `next_u64`: the stream depends only on
        // ChaCha8, not on a `rand` distribution's implementation.
        let mut unit = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        let heights = (0..nx * ny).map(|_| amplitude_m * (2.0 * unit() - 1.0)).collect();
        Ok(Self { origin: [x0, y0], cell_m, nx, ny, heights })
    }

    fn inside(&self, x: f64, y: f64) -> bool {
        let (u, v) = ((x - self.origin[0]) / self.cell_m, (y - self.origin[1]) / self.cell_m);
        u >= 0.0 && v >= 0.0 && u <= (self.nx - 1) as f64 && v <= (self.ny - 1) as f64
    }

    /// Interpolated height and unit normal at `(x, y)` (`None` outside the extent).
    pub fn sample(&self, x: f64, y: f64) -> Option<(f64, Vector3<f64>)> {
        if !self.inside(x, y) {
            return None;
        }
        let (u, v) = ((x - self.origin[0]) / self.cell_m, (y - self.origin[1]) / self.cell_m);
        let i = (u.floor() as usize).min(self.nx - 2);
        let j = (v.floor() as usize).min(self.ny - 2);
        let (fx, fy) = (u - i as f64, v - j as f64);
        let at = |a: usize, b: usize| self.heights[b * self.nx + a];
        let (h00, h10, h01, h11) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
        let h = h00 * (1.0 - fx) * (1.0 - fy) + h10 * fx * (1.0 - fy) + h01 * (1.0 - fx) * fy + h11 * fx * fy;
        let hx = ((h10 - h00) * (1.0 - fy) + (h11 - h01) * fy) / self.cell_m;
        let hy = ((h01 - h00) * (1.0 - fx) + (h11 - h10) * fx) / self.cell_m;
        Some((h, Vector3::new(-hx, -hy, 1.0).normalize()))
    }
}

impl Incline {
    fn unit_direction(&self) -> (f64, f64) {
        let [dx, dy] = self.direction;
        let l = (dx * dx + dy * dy).sqrt();
        (dx / l, dy / l)
    }

    /// Distance along the uphill direction from the start line.
    fn s(&self, x: f64, y: f64) -> f64 {
        let (dx, dy) = self.unit_direction();
        (x - self.start[0]) * dx + (y - self.start[1]) * dy
    }

    fn normal(&self) -> Vector3<f64> {
        let (dx, dy) = self.unit_direction();
        let (sa, ca) = self.angle_rad.sin_cos();
        Vector3::new(-sa * dx, -sa * dy, ca)
    }
}

impl Board {
    fn contains_xy(&self, x: f64, y: f64) -> bool {
        x >= self.x_min && x <= self.x_max && y >= self.y_min && y <= self.y_max
    }
}

impl Terrain {
    /// The flat floor.
    pub fn flat() -> Self {
        Self::default()
    }

    /// Adds a feature (builder style).
    pub fn with(mut self, feature: TerrainFeature) -> Self {
        self.features.push(feature);
        self
    }

    /// Checks every feature's parameters.
    pub fn check(&self) -> Result<(), SimError> {
        let bad = |what: String, problem: String| Err(SimError::InvalidParameter { what, problem });
        if !self.yaw_rad.is_finite() {
            return bad("terrain yaw_rad".into(), format!("need a finite yaw, found {}", self.yaw_rad));
        }
        for (k, f) in self.features.iter().enumerate() {
            match f {
                TerrainFeature::Board(b) => {
                    let ok = [b.x_min, b.x_max, b.y_min, b.y_max, b.height_m].iter().all(|v| v.is_finite())
                        && b.x_min < b.x_max
                        && b.y_min < b.y_max
                        && b.height_m >= 0.0;
                    if !ok {
                        return bad(
                            format!("terrain feature {k} (Board)"),
                            format!("need finite x_min < x_max, y_min < y_max, height_m >= 0; found {b:?}"),
                        );
                    }
                }
                TerrainFeature::HeightField(hf) => {
                    if !(hf.cell_m > 0.0 && hf.cell_m.is_finite()) || hf.nx < 2 || hf.ny < 2 || !hf.origin.iter().all(|v| v.is_finite()) {
                        return bad(
                            format!("terrain feature {k} (HeightField)"),
                            format!("need cell_m > 0, nx >= 2, ny >= 2; found cell_m {}, nx {}, ny {}", hf.cell_m, hf.nx, hf.ny),
                        );
                    }
                    if hf.heights.len() != hf.nx * hf.ny || !hf.heights.iter().all(|v| v.is_finite()) {
                        return bad(
                            format!("terrain feature {k} (HeightField)"),
                            format!("need nx * ny = {} finite heights, found {}", hf.nx * hf.ny, hf.heights.len()),
                        );
                    }
                }
                TerrainFeature::Incline(i) => {
                    let [dx, dy] = i.direction;
                    let ok = i.angle_rad.is_finite()
                        && i.angle_rad.abs() < 0.5 * std::f64::consts::PI
                        && (dx * dx + dy * dy) > 1e-12
                        && i.start.iter().all(|v| v.is_finite());
                    if !ok {
                        return bad(
                            format!("terrain feature {k} (Incline)"),
                            format!("need |angle_rad| < pi/2, nonzero direction, finite start; found {i:?}"),
                        );
                    }
                }
            }
        }
        Ok(())
    }

    fn floor_replaced(&self, x: f64, y: f64) -> bool {
        self.features.iter().any(|f| matches!(f, TerrainFeature::HeightField(hf) if hf.inside(x, y)))
    }

    /// Turns the features' frame to `yaw_rad` (builder style; see [`Terrain::yaw_rad`]).
    pub fn turned(mut self, yaw_rad: f64) -> Self {
        self.yaw_rad = yaw_rad;
        self
    }

    /// `R_z(−yaw) v` (world → features frame); `None` at yaw 0, where nothing is turned.
    fn to_features(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        (self.yaw_rad != 0.0).then(|| {
            let (s, c) = self.yaw_rad.sin_cos();
            (c * x + s * y, c * y - s * x)
        })
    }

    /// `R_z(yaw) n` (features frame → world).
    fn to_world(&self, n: Vector3<f64>) -> Vector3<f64> {
        let (s, c) = self.yaw_rad.sin_cos();
        Vector3::new(c * n.x - s * n.y, s * n.x + c * n.y, n.z)
    }

    /// The top surface at the world point `(x, y)`: `(height, unit normal)` (normal in world
    /// coordinates) of the highest of floor and features there.
    pub fn surface(&self, x: f64, y: f64) -> (f64, Vector3<f64>) {
        match self.to_features(x, y) {
            None => self.surface_local(x, y),
            Some((xl, yl)) => {
                let (h, n) = self.surface_local(xl, yl);
                (h, self.to_world(n))
            }
        }
    }

    /// Penetration `δ` of the world point `p` along the local unit normal `n` (world
    /// coordinates); see [`Terrain::penetration_local`].
    pub fn penetration(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        match self.to_features(p.x, p.y) {
            None => self.penetration_local(p),
            Some((xl, yl)) => {
                let (d, n) = self.penetration_local(&Vector3::new(xl, yl, p.z));
                (d, self.to_world(n))
            }
        }
    }

    /// [`Terrain::surface`] in the features' frame.
    fn surface_local(&self, x: f64, y: f64) -> (f64, Vector3<f64>) {
        let mut best = if self.floor_replaced(x, y) { (f64::NEG_INFINITY, Vector3::z()) } else { (0.0, Vector3::z()) };
        for f in &self.features {
            let cand = match f {
                TerrainFeature::Board(b) if b.contains_xy(x, y) => Some((b.height_m, Vector3::z())),
                TerrainFeature::HeightField(hf) => hf.sample(x, y),
                TerrainFeature::Incline(i) => {
                    let s = i.s(x, y);
                    (s > 0.0).then(|| (s * i.angle_rad.tan(), i.normal()))
                }
                _ => None,
            };
            if let Some(c) = cand
                && c.0 > best.0
            {
                best = c;
            }
        }
        best
    }

    /// Penetration `δ` of the point `p` (features' frame) along the local unit normal `n`
    /// (module doc); `δ < 0` is a clearance (for the floor and inclines the exact distance,
    /// otherwise a lower bound of it is not guaranteed — only `δ > 0` means contact).
    fn penetration_local(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let mut best = if self.floor_replaced(p.x, p.y) { (f64::NEG_INFINITY, Vector3::z()) } else { (-p.z, Vector3::z()) };
        for f in &self.features {
            let cand = match f {
                TerrainFeature::Board(b) => {
                    if b.contains_xy(p.x, p.y) && p.z <= b.height_m {
                        // Nearest face of the solid box.
                        let faces = [
                            (b.height_m - p.z, Vector3::z()),
                            (p.x - b.x_min, -Vector3::x()),
                            (b.x_max - p.x, Vector3::x()),
                            (p.y - b.y_min, -Vector3::y()),
                            (b.y_max - p.y, Vector3::y()),
                        ];
                        let mut m = faces[0];
                        for c in &faces[1..] {
                            if c.0 < m.0 {
                                m = *c;
                            }
                        }
                        Some(m)
                    } else if b.contains_xy(p.x, p.y) {
                        Some((b.height_m - p.z, Vector3::z()))
                    } else {
                        None
                    }
                }
                TerrainFeature::HeightField(hf) => hf.sample(p.x, p.y).map(|(h, n)| (n.z * (h - p.z), n)),
                TerrainFeature::Incline(i) => {
                    let s = i.s(p.x, p.y);
                    (s > 0.0).then(|| (i.angle_rad.cos() * (s * i.angle_rad.tan() - p.z), i.normal()))
                }
            };
            if let Some(c) = cand
                && c.0 > best.0
            {
                best = c;
            }
        }
        best
    }
}
