//! serde forms of the controller configurations (feature `serde`), shared by the Python
//! bindings, which patch a preset from a dict and read it back.
//!
//! - A rotation is written as its rows, `[[r00, r01, r02], ...]` ([`rows3`]); nalgebra's
//!   own form is column-major and flat.
//! - A tagged config (`ForceLaw`, `Workspace`) is a table whose first key is `kind`
//!   ([`KindFirst`]). Reading the tag first and the variant's fields from the same map keeps
//!   the deserializer's field path (`force_law.kind`, `workspace.min_m`) for errors, which
//!   serde's buffered `#[serde(tag = ...)]` loses.

use core::fmt;
use core::marker::PhantomData;

use nalgebra::Matrix3;
use serde::de::{self, DeserializeSeed, Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize, Serializer};

/// A 3×3 matrix as its rows.
pub mod rows3 {
    use super::{Deserialize, Deserializer, Matrix3, Serialize, Serializer};

    /// Write `m` row by row.
    ///
    /// # Errors
    /// The serializer's.
    pub fn serialize<S: Serializer>(m: &Matrix3<f64>, s: S) -> Result<S::Ok, S::Error> {
        let rows: [[f64; 3]; 3] = core::array::from_fn(|r| core::array::from_fn(|c| m[(r, c)]));
        rows.serialize(s)
    }

    /// Read three rows of three numbers.
    ///
    /// # Errors
    /// Anything but a 3×3 nested sequence of numbers.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Matrix3<f64>, D::Error> {
        let rows = <[[f64; 3]; 3]>::deserialize(d)?;
        Ok(Matrix3::from_fn(|r, c| rows[r][c]))
    }
}

/// An enum written as a table `{kind = "...", <the variant's fields>}`, `kind` first.
pub trait KindFirst: Sized {
    /// The accepted `kind` names, in variant order.
    const KINDS: &'static [&'static str];
    /// The variant `KINDS[kind]` from the rest of the table.
    ///
    /// # Errors
    /// The variant's fields are wrong or unknown.
    fn rest<'de, A: MapAccess<'de>>(kind: usize, rest: A) -> Result<Self, A::Error>;
}

/// `Deserialize` for a [`KindFirst`] type.
///
/// # Errors
/// Not a table, `kind` missing or not first, an unknown kind, or the variant's own errors.
pub fn kind_first<'de, D: Deserializer<'de>, T: KindFirst>(d: D) -> Result<T, D::Error> {
    d.deserialize_map(KindVisitor(PhantomData))
}

/// Read the variant's remaining fields as the struct `S`.
///
/// # Errors
/// `S`'s.
pub fn rest_as<'de, S: Deserialize<'de>, A: MapAccess<'de>>(rest: A) -> Result<S, A::Error> {
    S::deserialize(de::value::MapAccessDeserializer::new(rest))
}

struct KindVisitor<T>(PhantomData<T>);

impl<'de, T: KindFirst> Visitor<'de> for KindVisitor<T> {
    type Value = T;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "a table with `kind` (one of {:?}) first", T::KINDS)
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<T, A::Error> {
        if map.next_key_seed(Named(&["kind"]))?.is_none() {
            return Err(de::Error::missing_field("kind"));
        }
        let kind = map.next_value_seed(Named(T::KINDS))?;
        T::rest(kind, map)
    }
}

/// Accepts one of a fixed set of strings, giving its index.
struct Named(&'static [&'static str]);

impl<'de> DeserializeSeed<'de> for Named {
    type Value = usize;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<usize, D::Error> {
        d.deserialize_str(self)
    }
}

impl Visitor<'_> for Named {
    type Value = usize;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "one of {:?}", self.0)
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<usize, E> {
        self.0.iter().position(|n| *n == v).ok_or_else(|| {
            if self.0 == ["kind"] {
                E::custom(format_args!("expected `kind` first, got `{v}`"))
            } else {
                E::unknown_variant(v, self.0)
            }
        })
    }
}
