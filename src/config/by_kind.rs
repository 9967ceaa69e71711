//! Tables whose kind decides their keys: an actuator's `kind` (`propeller`, `fin`, …) and a
//! fin's lift `model`. Each kind's keys are defined once, in a struct that derives
//! `Deserialize`; the keys every kind shares (`name`, `position_m`, …) are read here.
//!
//! Why not a serde-tagged enum: serde buffers a tagged table's values before it knows the
//! variant, and the buffered values have lost their place in the file, so a wrong type would be
//! reported at the table rather than at its own line and column. Instead the file is read
//! twice: first for each table's kind ([`ActuatorHead`] in the schema), then with the kinds
//! known, streaming each key straight from the TOML parser into its kind's struct, so every
//! error keeps the position the parser gives it.

use serde::de::{self, DeserializeSeed, Deserializer, IntoDeserializer, MapAccess, Visitor};
use serde::forward_to_deserialize_any;
use serde::Deserialize as _;
use std::fmt;

/// The keys a derived struct reads, from the list serde's derive hands to `deserialize_struct`.
pub fn keys_of<'de, T: de::Deserialize<'de>>() -> &'static [&'static str] {
    struct Probe<'k>(&'k mut &'static [&'static str]);
    impl<'de> Deserializer<'de> for Probe<'_> {
        type Error = de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(de::Error::custom("only a struct's keys are probed"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _name: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            *self.0 = fields;
            Err(de::Error::custom("probed"))
        }
        forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
            byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map enum
            identifier ignored_any
        }
    }
    let mut keys: &'static [&'static str] = &[];
    let _ = T::deserialize(Probe(&mut keys));
    keys
}

/// The keys of a kinded table that its reader takes itself (those of every kind), with
/// somewhere to put them.
pub trait SharedKeys<'de> {
    /// The shared keys for the kind being read.
    fn keys(&self) -> &[&'static str];
    /// Reads the value of `key` (one of [`Self::keys`]).
    fn read<A: MapAccess<'de>>(&mut self, key: &str, map: &mut A) -> Result<(), A::Error>;
}

/// What the unknown-key message says: the table's kind, and the other kinds with their keys so
/// that a key of another kind "does not apply" rather than being unknown.
pub struct Kinds {
    /// How the table is named in a message: "a `propeller` actuator".
    pub this: String,
    /// Every kind, by name, with its own (not shared) keys.
    pub all: Vec<(&'static str, Vec<&'static str>)>,
    /// How another kind is named: "a `{}` actuator", "the `{}` lift model".
    pub other: fn(&str) -> String,
}

/// Reads one kinded table into `T` (its kind's struct), giving the shared keys to `shared`.
pub fn read_kinded<'de, T, S, A>(map: &mut A, shared: &mut S, kinds: &Kinds) -> Result<T, A::Error>
where
    T: de::Deserialize<'de>,
    S: SharedKeys<'de>,
    A: MapAccess<'de>,
{
    T::deserialize(KindedTable {
        map,
        shared,
        own: keys_of::<T>(),
        kinds,
    })
}

/// A table's map with the shared keys taken out, as a deserializer for the kind's struct.
struct KindedTable<'a, A, S> {
    map: &'a mut A,
    shared: &'a mut S,
    own: &'static [&'static str],
    kinds: &'a Kinds,
}

impl<'de, A: MapAccess<'de>, S: SharedKeys<'de>> Deserializer<'de> for KindedTable<'_, A, S> {
    type Error = A::Error;
    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        visitor.visit_map(self)
    }
    forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        option unit unit_struct newtype_struct seq tuple tuple_struct map struct enum
        identifier ignored_any
    }
}

impl<'de, A: MapAccess<'de>, S: SharedKeys<'de>> MapAccess<'de> for KindedTable<'_, A, S> {
    type Error = A::Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Self::Error> {
        let mut seed = Some(seed);
        loop {
            let route = Route {
                seed: &mut seed,
                own: self.own,
                shared: self.shared.keys(),
                kinds: self.kinds,
            };
            match self.map.next_key_seed(route)? {
                None => return Ok(None),
                Some(Routed::Own(key)) => return Ok(Some(key)),
                Some(Routed::Shared(key)) => self.shared.read(&key, self.map)?,
            }
        }
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, A::Error> {
        self.map.next_value_seed(seed)
    }
}

enum Routed<K> {
    /// A key of the kind's struct, as its derive identifies it.
    Own(K),
    /// A shared key, for [`SharedKeys::read`].
    Shared(String),
}

/// Sorts one key. It runs inside the TOML parser's key deserialization, so an unknown key's
/// error carries that key's line and column.
struct Route<'a, K> {
    seed: &'a mut Option<K>,
    own: &'static [&'static str],
    shared: &'a [&'static str],
    kinds: &'a Kinds,
}

impl<'de, K: DeserializeSeed<'de>> DeserializeSeed<'de> for Route<'_, K> {
    type Value = Routed<K::Value>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        let key = String::deserialize(deserializer)?;
        if self.shared.contains(&key.as_str()) {
            return Ok(Routed::Shared(key));
        }
        if self.own.contains(&key.as_str()) {
            let seed = self
                .seed
                .take()
                .ok_or_else(|| de::Error::custom("a key was routed twice"))?;
            return seed.deserialize(key.into_deserializer()).map(Routed::Own);
        }
        Err(de::Error::custom(unknown_key(
            &key,
            self.own,
            self.shared,
            self.kinds,
        )))
    }
}

/// "`hinge_axis` does not apply to a `propeller` actuator (only to a `fin` actuator); …" or
/// serde's own "unknown field `x`, expected one of …", listing every key the kind takes.
fn unknown_key(key: &str, own: &[&str], shared: &[&str], kinds: &Kinds) -> String {
    let takes = List(shared.iter().chain(own).copied().collect());
    let owners: Vec<String> = kinds
        .all
        .iter()
        .filter(|(_, keys)| keys.contains(&key))
        .map(|(name, _)| (kinds.other)(name))
        .collect();
    if owners.is_empty() {
        format!("unknown field `{key}`, expected one of {takes}")
    } else {
        format!(
            "`{key}` does not apply to {} (only to {}); it takes {takes}",
            kinds.this,
            owners.join(" or ")
        )
    }
}

struct List<'k>(Vec<&'k str>);

impl fmt::Display for List<'_> {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        for (i, k) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            write!(f, "`{k}`")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct Two {
        a: f64,
        #[serde(rename = "b_m")]
        b: Option<u8>,
    }

    #[test]
    fn keys_of_lists_a_structs_keys_as_written_in_the_file() {
        assert_eq!(keys_of::<Two>(), &["a", "b_m"]);
    }
}
