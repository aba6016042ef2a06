//! Reading a scenario's `measurements:` list with the decorator keys beside the measurement
//! name: each entry is a map of one plug-in name (the typetag registry's) and optionally
//! `robust:` and `adaptive:`. The plug-in's own value is deserialised straight from the YAML
//! (no intermediate value), so its errors keep their line and column.

use super::{AdaptiveSpec, Decorated, RobustSpec};
use crate::InsMeasurement;
use serde::de::{self, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use std::fmt;

/// `#[serde(deserialize_with = "measurements::decorators::deserialize_list")]` for a
/// `Vec<Box<dyn InsMeasurement>>`: entries without decorator keys are the plug-ins themselves
/// (exactly what the plain typetag list gives), entries with them are [`Decorated`].
pub fn deserialize_list<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Box<dyn InsMeasurement>>, D::Error> {
    d.deserialize_seq(ListVisitor)
}

struct ListVisitor;

impl<'de> Visitor<'de> for ListVisitor {
    type Value = Vec<Box<dyn InsMeasurement>>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a list of measurements (`- <name>: {…}`, optionally with `robust:` and `adaptive:`)")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut out = Vec::new();
        while let Some(m) = seq.next_element_seed(EntrySeed)? {
            out.push(m);
        }
        Ok(out)
    }
}

struct EntrySeed;

impl<'de> DeserializeSeed<'de> for EntrySeed {
    type Value = Box<dyn InsMeasurement>;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_map(EntryVisitor)
    }
}

struct EntryVisitor;

impl<'de> Visitor<'de> for EntryVisitor {
    type Value = Box<dyn InsMeasurement>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a measurement entry `<name>: {…}` (with optional `robust:` and `adaptive:`)")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut inner: Option<Box<dyn InsMeasurement>> = None;
        let mut robust: Option<RobustSpec> = None;
        let mut adaptive: Option<AdaptiveSpec> = None;
        while let Some(key) = map.next_key::<String>()? {
            match key.as_str() {
                "robust" if robust.is_none() => robust = Some(map.next_value()?),
                "adaptive" if adaptive.is_none() => adaptive = Some(map.next_value()?),
                "robust" | "adaptive" => {
                    return Err(de::Error::duplicate_field(if key == "robust" {
                        "robust"
                    } else {
                        "adaptive"
                    }))
                }
                _ => {
                    if let Some(first) = &inner {
                        return Err(de::Error::custom(format!(
                            "a measurement entry names one measurement: '{}' and '{key}' (start a new entry with '- ')",
                            first.name()
                        )));
                    }
                    inner = Some(map.next_value_seed(Named { key })?);
                }
            }
        }
        let inner = inner.ok_or_else(|| {
            de::Error::custom(
                "a measurement entry with 'robust'/'adaptive' but no measurement name to decorate",
            )
        })?;
        Ok(match (robust, adaptive) {
            (None, None) => inner,
            (robust, adaptive) => Box::new(Decorated::new(inner, robust, adaptive)),
        })
    }
}

/// Deserialises the value of the key `key` as the plug-in registered under that name: the
/// typetag deserialiser of `Box<dyn InsMeasurement>` is given a one-entry map whose value is
/// read straight from the document.
struct Named {
    key: String,
}

impl<'de> DeserializeSeed<'de> for Named {
    type Value = Box<dyn InsMeasurement>;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        <Box<dyn InsMeasurement> as serde::Deserialize>::deserialize(OneEntry {
            key: Some(self.key),
            value: Some(d),
        })
    }
}

/// A map of one entry (`key`: the value of the deserialiser `value`).
struct OneEntry<D> {
    key: Option<String>,
    value: Option<D>,
}

impl<'de, D: Deserializer<'de>> Deserializer<'de> for OneEntry<D> {
    type Error = D::Error;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        visitor.visit_map(self)
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf option unit unit_struct newtype_struct seq tuple
        tuple_struct map struct enum identifier ignored_any
    }
}

impl<'de, D: Deserializer<'de>> MapAccess<'de> for OneEntry<D> {
    type Error = D::Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(&mut self, seed: K) -> Result<Option<K::Value>, Self::Error> {
        match self.key.take() {
            Some(k) => seed.deserialize(de::value::StringDeserializer::<D::Error>::new(k)).map(Some),
            None => Ok(None),
        }
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, Self::Error> {
        match self.value.take() {
            Some(d) => seed.deserialize(d),
            None => Err(de::Error::custom("a measurement entry's value was read twice")),
        }
    }

    fn size_hint(&self) -> Option<usize> {
        Some(usize::from(self.key.is_some()))
    }
}

#[cfg(test)]
mod tests {
    use crate::InsMeasurement;

    #[derive(serde::Deserialize)]
    struct List {
        #[serde(deserialize_with = "super::deserialize_list")]
        m: Vec<Box<dyn InsMeasurement>>,
    }

    fn err(text: &str) -> String {
        match yaml_serde::from_str::<List>(text) {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn decorator_keys_once_each_and_shapes_named_in_errors() {
        let ok: List = yaml_serde::from_str(
            "m:\n  - zupt: {}\n    adaptive: { method: sage_husa }\n    robust: { method: huber }\n",
        )
        .unwrap();
        assert_eq!((ok.m.len(), ok.m[0].name()), (1, "zupt"));
        let ok: List = yaml_serde::from_str("m:\n  - adaptive: { method: iae }\n    zupt: {}\n").unwrap();
        assert_eq!(ok.m[0].name(), "zupt");
        for key in ["robust", "adaptive"] {
            let spec = if key == "robust" { "{ method: huber }" } else { "{ method: sage_husa }" };
            let e = err(&format!("m:\n  - zupt: {{}}\n    {key}: {spec}\n    {key}: {spec}\n"));
            assert!(e.contains(&format!("duplicate field `{key}`")), "{e}");
        }
        let e = err("m:\n  - 5\n");
        assert!(e.contains("a measurement entry `<name>: {…}`"), "{e}");
        let e = err("m: { a: 1 }\n");
        assert!(e.contains("a list of measurements"), "{e}");
    }
}
