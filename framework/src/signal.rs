//! Wire value types.
//!
//! A [`Signal`] is anything that can travel on a wire: cheap to clone (ideally fixed-size so
//! that copying it allocates nothing), with a default value (what an unconnected optional input
//! or a not-yet-written output holds), serialisable (recording, golden tests, replay) and with a
//! stable type name (wire type checks, MCAP schema names).
//!
//! Robot-specific signals live in the crates that define them; they implement `Signal` with
//! the [`impl_signal!`](crate::impl_signal) macro, which infers the JSON Schema from the
//! serialised default value (exact for fixed-size types).

use serde::{Serialize, de::DeserializeOwned};
use serde_json::{Value as Json, json};
use std::any::TypeId;
use std::borrow::Cow;

/// A value type that can travel on a wire.
pub trait Signal: Clone + Default + Send + Serialize + DeserializeOwned + 'static {
    /// Stable, human-readable type name (`"f64"`, `"Vector3<f64>"`, `"gaitflow::Wrench"`).
    /// Used in wire type-mismatch messages and as the MCAP schema name.
    fn type_name() -> Cow<'static, str>;

    /// JSON Schema (draft 2020-12) of the serialised value. The default infers it from the
    /// serialised `Default` value, which is exact for fixed-size types; override it for
    /// signals with variable-length parts if tools need more.
    fn schema() -> Json {
        infer_schema(&serde_json::to_value(Self::default()).unwrap_or(Json::Null))
    }

    /// True if the serialised value is itself a JSON object of a schema that tools know by
    /// name (e.g. `foxglove.FrameTransforms`): it is then recorded as the message as it is,
    /// with [`Signal::schema`] as the channel schema, instead of being wrapped in
    /// `{"value": ...}`. Reading a recording back ([`crate::golden::Recording`]) undoes the
    /// difference, so replay and golden comparison treat both alike.
    fn bare_message() -> bool {
        false
    }

    /// Reserves storage for the growable parts of the value (a `Vec` up to its usual
    /// maximum length) without changing the value. The real-time runner calls it on the
    /// mirrors and ring slots it creates before its threads start, so that copying a value
    /// into them later (`clone_from`) does not allocate. Fixed-size signals need nothing.
    fn preallocate(&mut self) {}

    /// Pulse counter of event cells; `None` for data signals. Not for implementors.
    #[doc(hidden)]
    fn __event_seq(&self) -> Option<u64> {
        None
    }
}

/// Infers a JSON Schema from an example value: numbers stay numbers (integers are
/// `integer`), arrays keep their length and item schema, objects their property names.
pub fn infer_schema(example: &Json) -> Json {
    match example {
        Json::Null => json!({}),
        Json::Bool(_) => json!({"type": "boolean"}),
        Json::Number(n) if n.is_f64() => json!({"type": "number"}),
        Json::Number(_) => json!({"type": "integer"}),
        Json::String(_) => json!({"type": "string"}),
        Json::Array(items) => {
            let item = items.first().map(infer_schema).unwrap_or_else(|| json!({}));
            // Numbers: an f64 default 0.0 serialises as 0.0 (is_f64), so item types agree.
            if items.is_empty() {
                json!({"type": "array", "items": item})
            } else {
                json!({"type": "array", "items": item, "minItems": items.len(), "maxItems": items.len()})
            }
        }
        Json::Object(map) => {
            let props: serde_json::Map<String, Json> = map.iter().map(|(k, v)| (k.clone(), infer_schema(v))).collect();
            let required: Vec<&String> = map.keys().collect();
            json!({"type": "object", "properties": props, "required": required})
        }
    }
}

/// Implements [`Signal`] for a type whose schema can be inferred from its default value.
///
/// ```ignore
/// #[derive(Clone, Default, Serialize, Deserialize)]
/// pub struct Wrench { pub force: Vector3<f64>, pub torque: Vector3<f64> }
/// gaitflow_framework::impl_signal!(Wrench, "gaitflow::Wrench");
/// ```
#[macro_export]
macro_rules! impl_signal {
    ($ty:ty, $name:expr) => {
        impl $crate::Signal for $ty {
            fn type_name() -> ::std::borrow::Cow<'static, str> {
                ::std::borrow::Cow::Borrowed($name)
            }
        }
    };
}

macro_rules! prim {
    ($($t:ty => $n:literal),* $(,)?) => {$(
        impl Signal for $t {
            fn type_name() -> Cow<'static, str> { Cow::Borrowed($n) }
        }
    )*};
}
prim!(f64 => "f64", f32 => "f32", bool => "bool", i32 => "i32", i64 => "i64", u8 => "u8",
      u32 => "u32", u64 => "u64", usize => "usize", String => "String");

impl Signal for () {
    fn type_name() -> Cow<'static, str> {
        Cow::Borrowed("()")
    }
    fn schema() -> Json {
        json!({"type": "null"})
    }
}

impl<T: Signal + Copy, const N: usize> Signal for [T; N]
where
    [T; N]: Default + Serialize + DeserializeOwned,
{
    fn type_name() -> Cow<'static, str> {
        Cow::Owned(format!("[{}; {N}]", T::type_name()))
    }
    fn schema() -> Json {
        json!({"type": "array", "items": T::schema(), "minItems": N, "maxItems": N})
    }
}

impl<T: Signal> Signal for Vec<T> {
    fn type_name() -> Cow<'static, str> {
        Cow::Owned(format!("Vec<{}>", T::type_name()))
    }
    fn schema() -> Json {
        json!({"type": "array", "items": T::schema()})
    }
}

impl<T: Signal> Signal for Option<T> {
    fn type_name() -> Cow<'static, str> {
        Cow::Owned(format!("Option<{}>", T::type_name()))
    }
    fn schema() -> Json {
        json!({"anyOf": [{"type": "null"}, T::schema()]})
    }
}

/// Fixed-size nalgebra matrices and vectors of f64 (serialised column-major, flat).
impl<const R: usize, const C: usize> Signal for nalgebra::SMatrix<f64, R, C>
where
    Self: Default,
{
    fn type_name() -> Cow<'static, str> {
        Cow::Owned(match (R, C) {
            (r, 1) => format!("Vector{r}<f64>"),
            (r, c) => format!("Matrix{r}x{c}<f64>"),
        })
    }
    fn schema() -> Json {
        json!({"type": "array", "items": {"type": "number"}, "minItems": R * C, "maxItems": R * C,
               "description": format!("{R}x{C} matrix, column-major")})
    }
}

impl Signal for nalgebra::UnitQuaternion<f64> {
    fn type_name() -> Cow<'static, str> {
        Cow::Borrowed("UnitQuaternion<f64>")
    }
    fn schema() -> Json {
        json!({"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4,
               "description": "unit quaternion [i, j, k, w]"})
    }
}

/// Run-time description of a signal type: identity, name and schema.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalInfo {
    pub id: TypeId,
    pub name: String,
    pub schema: Json,
    /// [`Signal::bare_message`].
    pub bare: bool,
}

impl SignalInfo {
    pub fn of<T: Signal>() -> Self {
        SignalInfo { id: TypeId::of::<T>(), name: T::type_name().into_owned(), schema: T::schema(), bare: T::bare_message() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_stable() {
        assert_eq!(f64::type_name(), "f64");
        assert_eq!(nalgebra::Vector3::<f64>::type_name(), "Vector3<f64>");
        assert_eq!(nalgebra::Matrix3::<f64>::type_name(), "Matrix3x3<f64>");
        assert_eq!(<[f64; 4]>::type_name(), "[f64; 4]");
    }

    #[test]
    fn inferred_schema_of_struct() {
        #[derive(Clone, Default, serde::Serialize, serde::Deserialize)]
        struct W {
            f: nalgebra::Vector3<f64>,
            ok: bool,
            n: u32,
        }
        impl_signal!(W, "test::W");
        let s = W::schema();
        assert_eq!(s["type"], "object");
        assert_eq!(s["properties"]["f"]["maxItems"], 3);
        assert_eq!(s["properties"]["f"]["items"]["type"], "number");
        assert_eq!(s["properties"]["ok"]["type"], "boolean");
        assert_eq!(s["properties"]["n"]["type"], "integer");
    }
}
