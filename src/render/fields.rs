//! What serde's `flatten` loses, restored: errors that name the field inside a flattened
//! struct, and `deny_unknown_fields`, which serde does not support together with `flatten`.

use serde::{Deserialize, Serialize};

/// Fields of a flattened struct, deserialised one by one so that an error still names its
/// path (`sun.zenith_deg: invalid type ...`): serde's `flatten` hands them over buffered,
/// where the path a [`serde_path_to_error`] caller sees stops at the enclosing object.
pub(super) mod traced {
    use crate::atmosphere::AtmosphereSpec;
    use crate::lut::Quality;
    use crate::render::request::{Observer, SunSpec};
    use serde::de::{DeserializeOwned, Error};
    use serde::{Deserialize, Deserializer};

    /// Reads `field` through a JSON value, prefixing an error with the path inside it.
    fn field<'de, D: Deserializer<'de>, T: DeserializeOwned>(
        name: &str,
        d: D,
    ) -> Result<T, D::Error> {
        let value = serde_json::Value::deserialize(d)?;
        serde_path_to_error::deserialize(value).map_err(|e| {
            let inner = e.path().to_string();
            let message = e.into_inner().to_string();
            let path = match inner.as_str() {
                "." | "" => name.to_string(),
                p => format!("{name}.{p}"),
            };
            // The core's own deserialisers already start their messages with the field.
            if message.starts_with(name) {
                D::Error::custom(message)
            } else {
                D::Error::custom(format!("{path}: {message}"))
            }
        })
    }

    pub fn atmosphere<'de, D: Deserializer<'de>>(d: D) -> Result<AtmosphereSpec, D::Error> {
        field("atmosphere", d)
    }
    pub fn observer<'de, D: Deserializer<'de>>(d: D) -> Result<Observer, D::Error> {
        field("observer", d)
    }
    pub fn quality<'de, D: Deserializer<'de>>(d: D) -> Result<Quality, D::Error> {
        field("quality", d)
    }
    /// Angles, or a place and time when the object names one of the place's fields.
    pub fn sun<'de, D: Deserializer<'de>>(d: D) -> Result<SunSpec, D::Error> {
        let value = serde_json::Value::deserialize(d)?;
        let place = value.as_object().is_some_and(|o| {
            ["latitude_deg", "longitude_deg", "time", "elevation_m"]
                .iter()
                .any(|k| o.contains_key(*k))
        });
        let parsed = if place {
            field("sun", value).map(SunSpec::Place)
        } else {
            field("sun", value).map(SunSpec::Angles)
        };
        parsed.map_err(D::Error::custom)
    }
    pub fn max_orders<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
        field("max_orders", d)
    }
    pub fn tolerance<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        field("tolerance", d)
    }
}

/// The fields a request knows, for [`NoUnknownFields`] to list.
pub trait KnownFields {
    const FIELDS: &'static [&'static str];
}

/// Stands in for `#[serde(deny_unknown_fields)]`, which serde does not support together with
/// `flatten`: the last flattened field of a request receives the keys left over, and refuses
/// the first one that `T` does not know (`unknown field `colour`; known: ...`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoUnknownFields<T>(std::marker::PhantomData<T>);

impl<T> Default for NoUnknownFields<T> {
    fn default() -> Self {
        NoUnknownFields(std::marker::PhantomData)
    }
}

impl<T> Serialize for NoUnknownFields<T> {
    /// Nothing: it holds no field.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        s.serialize_map(Some(0))?.end()
    }
}

impl<'de, T: KnownFields> Deserialize<'de> for NoUnknownFields<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Refuse<T>(std::marker::PhantomData<T>);
        impl<'de, T: KnownFields> serde::de::Visitor<'de> for Refuse<T> {
            type Value = NoUnknownFields<T>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("no other field")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> Result<Self::Value, A::Error> {
                // A flattened struct that itself flattens one leaves the keys it read here too,
                // so a known key is let through; only the first unknown one is refused.
                while let Some(key) = map.next_key::<String>()? {
                    map.next_value::<serde::de::IgnoredAny>()?;
                    if !T::FIELDS.contains(&key.as_str()) {
                        return Err(serde::de::Error::custom(format!(
                            "unknown field `{key}`; known: {}",
                            T::FIELDS.join(", ")
                        )));
                    }
                }
                Ok(NoUnknownFields::default())
            }
        }
        d.deserialize_map(Refuse(std::marker::PhantomData))
    }
}
