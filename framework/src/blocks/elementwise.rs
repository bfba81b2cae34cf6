//! Signal types the arithmetic blocks (`Gain`, `Sum`, `Saturation`, `LowPass`, `Step`) work
//! on element by element: `f64` and fixed-size nalgebra vectors `Vector1<f64>` …
//! `Vector12<f64>` and `SVector<f64, 24>`; and per-element params (`Scalars`).
//!
//! On `f64` every block computes exactly what it computed before it was generic (the same
//! operations in the same order), so recordings of existing graphs do not change.

use crate::signal::Signal;
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

/// A value made of `LEN` f64 elements, operated on element by element.
pub trait Elementwise: Signal + Copy {
    /// Number of elements.
    const LEN: usize;
    /// Every element `x`.
    fn splat(x: f64) -> Self;
    /// Element `i` (`i < LEN`).
    fn at(&self, i: usize) -> f64;
    /// `f` applied to every element.
    fn map(self, f: impl Fn(f64) -> f64) -> Self;
    /// `f` applied to the elements of `self` and `o` pairwise.
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self;
    /// Whether `f` holds for any element.
    fn any(&self, f: impl Fn(f64) -> bool) -> bool;
    /// From per-element values (`v.len() == LEN`).
    fn from_slice(v: &[f64]) -> Self;
}

impl Elementwise for f64 {
    const LEN: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn at(&self, _: usize) -> f64 {
        *self
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        f(self)
    }
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        f(self, o)
    }
    #[inline(always)]
    fn any(&self, f: impl Fn(f64) -> bool) -> bool {
        f(*self)
    }
    fn from_slice(v: &[f64]) -> Self {
        v[0]
    }
}

impl<const N: usize> Elementwise for SVector<f64, N>
where
    Self: Signal + Copy,
{
    const LEN: usize = N;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Self::from_element(x)
    }
    #[inline(always)]
    fn at(&self, i: usize) -> f64 {
        self[i]
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        nalgebra::Matrix::map(&self, f)
    }
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        self.zip_map(&o, f)
    }
    #[inline(always)]
    fn any(&self, f: impl Fn(f64) -> bool) -> bool {
        self.iter().any(|x| f(*x))
    }
    fn from_slice(v: &[f64]) -> Self {
        Self::from_column_slice(v)
    }
}

/// A per-element param: one number for every element (`k: 2.0`) or one per element
/// (`k: [1.0, 2.0, 0.5]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Scalars {
    All(f64),
    Each(Vec<f64>),
}

// By hand rather than `untagged`, so a wrong value is reported where it is ("expected a
// number or a list of numbers") instead of as "did not match any variant".
impl<'de> Deserialize<'de> for Scalars {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Scalars;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or a list of numbers")
            }
            fn visit_f64<E>(self, x: f64) -> Result<Scalars, E> {
                Ok(Scalars::All(x))
            }
            fn visit_i64<E>(self, x: i64) -> Result<Scalars, E> {
                Ok(Scalars::All(x as f64))
            }
            fn visit_u64<E>(self, x: u64) -> Result<Scalars, E> {
                Ok(Scalars::All(x as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut a: A) -> Result<Scalars, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = a.next_element::<f64>()? {
                    v.push(x);
                }
                Ok(Scalars::Each(v))
            }
        }
        d.deserialize_any(V)
    }
}

impl Default for Scalars {
    fn default() -> Self {
        Scalars::All(0.0)
    }
}

impl From<f64> for Scalars {
    fn from(x: f64) -> Self {
        Scalars::All(x)
    }
}

impl Scalars {
    /// The value for a signal of type `T`; errors name the param, the lengths and the type.
    pub fn to<T: Elementwise>(&self, name: &str) -> Result<T, String> {
        match self {
            Scalars::All(x) => Ok(T::splat(*x)),
            Scalars::Each(v) if v.len() == T::LEN => Ok(T::from_slice(v)),
            Scalars::Each(v) => Err(format!(
                "{name} has {} values, but the block works on {} ({} element{}): give one number or {} numbers",
                v.len(),
                T::type_name(),
                T::LEN,
                if T::LEN == 1 { "" } else { "s" },
                T::LEN
            )),
        }
    }

    /// [`Scalars::to`], also requiring every element to be finite.
    pub fn finite<T: Elementwise>(&self, name: &str) -> Result<T, String> {
        let v: T = self.to(name)?;
        match (0..T::LEN).find(|&i| !v.at(i).is_finite()) {
            Some(i) if T::LEN == 1 => Err(format!("{name} must be finite, found {}", v.at(i))),
            Some(i) => Err(format!("{name}[{i}] must be finite, found {}", v.at(i))),
            None => Ok(v),
        }
    }
}

/// Calls `$m!(T)` for every type the arithmetic blocks are instantiated for.
macro_rules! for_each_elementwise {
    ($m:ident) => {
        $m!(f64);
        $m!(nalgebra::SVector<f64, 1>);
        $m!(nalgebra::SVector<f64, 2>);
        $m!(nalgebra::SVector<f64, 3>);
        $m!(nalgebra::SVector<f64, 4>);
        $m!(nalgebra::SVector<f64, 5>);
        $m!(nalgebra::SVector<f64, 6>);
        $m!(nalgebra::SVector<f64, 7>);
        $m!(nalgebra::SVector<f64, 8>);
        $m!(nalgebra::SVector<f64, 9>);
        $m!(nalgebra::SVector<f64, 10>);
        $m!(nalgebra::SVector<f64, 11>);
        $m!(nalgebra::SVector<f64, 12>);
        $m!(nalgebra::SVector<f64, 24>);
    };
}
pub(crate) use for_each_elementwise;

/// Calls `$m!(N)` for every vector length `Mux`, `Demux` and `Selector` are instantiated for.
macro_rules! for_each_len {
    ($m:ident) => {
        $m!(1);
        $m!(2);
        $m!(3);
        $m!(4);
        $m!(5);
        $m!(6);
        $m!(7);
        $m!(8);
        $m!(9);
        $m!(10);
        $m!(11);
        $m!(12);
        $m!(24);
    };
}
pub(crate) use for_each_len;

/// `"u0"`, `"u1"`, …: the name of a counted input.
pub(crate) fn is_counted(name: &str, prefix: &str) -> bool {
    name.strip_prefix(prefix).is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
}

/// The path of the first non-finite number in `v` (`""` for `v` itself), compared with the
/// shape of `T::default()`; serde_json writes a non-finite float as `null`.
pub(crate) fn non_finite_path<T: Signal>(v: &T) -> Option<String> {
    fn walk(v: &serde_json::Value, d: &serde_json::Value, path: &str) -> Option<String> {
        use serde_json::Value as J;
        match (v, d) {
            (J::Null, J::Number(_)) => Some(path.to_string()),
            (J::Array(a), J::Array(b)) => a.iter().zip(b).enumerate().find_map(|(i, (x, y))| walk(x, y, &format!("{path}[{i}]"))),
            (J::Object(a), J::Object(b)) => a
                .iter()
                .find_map(|(k, x)| b.get(k).and_then(|y| walk(x, y, &if path.is_empty() { k.clone() } else { format!("{path}.{k}") }))),
            _ => None,
        }
    }
    let (v, d) = (serde_json::to_value(v).ok()?, serde_json::to_value(T::default()).ok()?);
    walk(&v, &d, "")
}
