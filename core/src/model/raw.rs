//! The YAML language as serde types: what the file literally says, with the location of every
//! node that validation may complain about. Nothing here is checked beyond YAML syntax and
//! scalar types; [`super::validate`] turns these into a [`super::Model`].
//!
//! Unknown keys do not stop the parse (serde skips them): [`Ty`] names the struct each mapping
//! of the file is read into, so that the loader reports every unknown key at once, with its
//! location, and still validates the rest of the file.
//!
//! Enumerations (`kind:`, `function:`, `structure:` ...) are read as located strings and
//! checked by hand: serde-saphyr loses locations inside untagged and internally tagged enums,
//! and a hand-written check can say which values would be valid.

use serde::Deserialize;
use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_saphyr::Spanned;
use std::fmt;

/// A located value.
pub(crate) type S<T> = Spanned<T>;

/// The text of an expression field. A YAML string or a plain number: serde-saphyr hands a plain
/// scalar such as `0.002` to a string field as its source text, so numbers need no special
/// case; `null`, sequences and mappings are refused with a location.
pub(crate) type ExprText = Spanned<String>;

/// A mapping from names to values that keeps file order and the location of every key.
/// Duplicate keys are refused by the parser (serde-saphyr's default duplicate-key policy).
#[derive(Debug)]
pub(crate) struct RawMap<V>(pub(crate) Vec<(S<String>, V)>);

impl<V> Default for RawMap<V> {
    fn default() -> Self {
        RawMap(Vec::new())
    }
}

impl<'de, V: Deserialize<'de>> Deserialize<'de> for RawMap<V> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct MapVisitor<V>(std::marker::PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for MapVisitor<V> {
            type Value = RawMap<V>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a mapping from names to entries")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some(k) = map.next_key::<S<String>>()? {
                    let v = map.next_value::<V>()?;
                    out.push((k, v));
                }
                Ok(RawMap(out))
            }
            fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
                Ok(RawMap(Vec::new()))
            }
        }
        d.deserialize_map(MapVisitor(std::marker::PhantomData))
    }
}

/// The whole file.
#[derive(Debug, Deserialize)]
pub(crate) struct RawModel {
    pub name: S<String>,
    pub description: S<String>,
    #[serde(default)]
    pub parameters: RawMap<S<RawParameter>>,
    pub train: Option<S<RawTrain>>,
    pub equations: Option<S<RawEquations>>,
    pub normal_form: Option<S<RawNormalForm>>,
    pub disturbance: Option<S<RawDisturbance>>,
    pub controller: Option<S<RawController>>,
    pub sensors: Option<S<Vec<S<RawSensor>>>>,
    #[serde(default)]
    pub scenarios: RawMap<S<RawScenario>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawSensor {
    pub body: S<String>,
    pub kind: S<String>,
    pub counts_per_rev: Option<S<f64>>,
    pub resolution: Option<S<f64>>,
    pub backlash: Option<S<f64>>,
    pub travel: Option<S<f64>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawReferenceFilter {
    pub bandwidth: S<f64>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawEstimator {
    pub kind: Option<S<String>>,
    pub bandwidth: Option<S<f64>>,
    pub disturbance_bandwidth: Option<S<f64>>,
    pub noise_factor: Option<S<f64>>,
}

/// `{ value: x, unit }` or `{ nominal: x, range: [lo, hi], unit }`.
#[derive(Debug, Deserialize)]
pub(crate) struct RawParameter {
    pub value: Option<S<f64>>,
    pub nominal: Option<S<f64>>,
    pub range: Option<S<Vec<S<f64>>>>,
    pub unit: Option<String>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawTrain {
    pub bodies: S<Vec<S<RawBody>>>,
    #[serde(default)]
    pub couplings: Vec<S<RawCoupling>>,
    pub input: S<String>,
    pub output: S<String>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawBody {
    pub name: S<String>,
    pub inertia: ExprText,
    pub damping: Option<ExprText>,
    pub motion: Option<S<String>>,
}

/// Every coupling kind's fields; which ones are required or allowed depends on `kind`.
#[derive(Debug, Deserialize)]
pub(crate) struct RawCoupling {
    pub kind: S<String>,
    pub from: S<String>,
    pub to: S<String>,
    pub radii: Option<S<Vec<ExprText>>>,
    pub stiffness: Option<ExprText>,
    pub damping: Option<ExprText>,
    pub ratio: Option<ExprText>,
    pub backlash: Option<S<f64>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawEquations {
    pub coordinates: S<Vec<S<String>>>,
    pub input: S<String>,
    pub output: S<String>,
    pub equations: S<Vec<ExprText>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawNormalForm {
    pub order: S<i64>,
    pub theta_f: S<Vec<ExprText>>,
    pub theta_g: ExprText,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawDisturbance {
    pub bound: Option<S<f64>>,
    pub torque: Option<S<f64>>,
    pub at: Option<S<String>>,
    pub torques: Option<S<Vec<S<RawTorque>>>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawTorque {
    pub torque: S<f64>,
    pub at: Option<S<String>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawController {
    pub bandwidth: Option<S<f64>>,
    pub surface: Option<S<RawSurface>>,
    pub switching: Option<S<RawSwitching>>,
    pub adaptation: Option<S<RawAdaptation>>,
    pub sample_time: S<f64>,
    pub actuator_limit: Option<S<f64>>,
    pub fault_output: Option<S<String>>,
    pub saturation_fault_after: Option<S<f64>>,
    pub layer_fault_after: Option<S<f64>>,
    pub estimator: Option<S<RawEstimator>>,
    pub reference_filter: Option<S<RawReferenceFilter>>,
    pub zeros: Option<S<String>>,
    pub backlash: Option<S<String>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawSurface {
    pub poles: Option<S<Vec<S<f64>>>>,
    pub coefficients: Option<S<Vec<S<f64>>>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawSwitching {
    pub gain: Option<S<f64>>,
    pub margin: Option<S<f64>>,
    pub function: Option<S<String>>,
    pub width: Option<S<f64>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawAdaptation {
    pub structure: Option<S<String>>,
    pub gain: Option<S<RawGain>>,
    pub convergence_time: Option<S<f64>>,
    pub gamma: Option<S<f64>>,
    #[serde(default)]
    pub initial: RawMap<S<f64>>,
    pub projection: Option<S<String>>,
    pub sigma: Option<S<f64>>,
    pub hold: Option<S<bool>>,
}

/// `50`, `[1, 2]` or `[[1, 0], [0, 1]]` (mixed rows are caught in validation).
#[derive(Debug)]
pub(crate) enum RawGain {
    Scalar(f64),
    List(Vec<S<RawGainRow>>),
}

/// An entry of a gain list: a number (diagonal) or a row (matrix).
#[derive(Debug)]
pub(crate) enum RawGainRow {
    Number(f64),
    Row(Vec<S<f64>>),
}

struct GainVisitor;

impl<'de> Visitor<'de> for GainVisitor {
    type Value = RawGain;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a number, a list of numbers or a list of rows of numbers")
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<RawGain, E> {
        Ok(RawGain::Scalar(v))
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> Result<RawGain, E> {
        Ok(RawGain::Scalar(v as f64))
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<RawGain, E> {
        Ok(RawGain::Scalar(v as f64))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RawGain, A::Error> {
        let mut out = Vec::new();
        while let Some(row) = seq.next_element::<S<RawGainRow>>()? {
            out.push(row);
        }
        Ok(RawGain::List(out))
    }
}

impl<'de> Deserialize<'de> for RawGain {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(GainVisitor)
    }
}

impl<'de> Deserialize<'de> for RawGainRow {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct RowVisitor;
        impl<'de> Visitor<'de> for RowVisitor {
            type Value = RawGainRow;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a number or a row (a list of numbers)")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<RawGainRow, E> {
                Ok(RawGainRow::Number(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<RawGainRow, E> {
                Ok(RawGainRow::Number(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<RawGainRow, E> {
                Ok(RawGainRow::Number(v as f64))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RawGainRow, A::Error> {
                let mut out = Vec::new();
                while let Some(x) = seq.next_element::<S<f64>>()? {
                    out.push(x);
                }
                Ok(RawGainRow::Row(out))
            }
        }
        d.deserialize_any(RowVisitor)
    }
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawScenario {
    pub duration: S<f64>,
    pub step: Option<S<f64>>,
    pub reference: S<RawReference>,
    pub initial_state: Option<S<Vec<S<f64>>>>,
    pub noise: Option<S<RawNoise>>,
    pub measurement_noise: Option<S<RawNoise>>,
    #[serde(default)]
    pub truth: RawMap<ExprText>,
    pub plant: Option<S<String>>,
    pub projection: Option<S<String>>,
    #[serde(default)]
    pub backlash: Vec<S<RawBacklash>>,
    #[serde(default)]
    pub coulomb: Vec<S<RawCoulomb>>,
    #[serde(default)]
    pub compliance: Vec<S<RawCompliance>>,
    pub jitter: Option<S<RawNoise>>,
    pub sensor_delay: Option<S<f64>>,
    pub rebase_every: Option<S<f64>>,
    pub actuator_limit: Option<S<f64>>,
    pub reference_filter: Option<S<bool>>,
    pub expect: Option<S<RawExpect>>,
}

/// `expect: { max_error: 0.01, after: 2, allow_limit_cycle: true }` or
/// `expect: { diverges: true }`.
#[derive(Debug, Deserialize)]
pub(crate) struct RawExpect {
    pub max_error: Option<S<f64>>,
    pub after: Option<S<f64>>,
    pub diverges: Option<S<bool>>,
    pub allow_limit_cycle: Option<S<bool>>,
}

/// `steps: [[t, value], ...]`, each pair a located list.
pub(crate) type RawSteps = Vec<S<Vec<S<f64>>>>;

/// Every reference kind's fields; which ones are required or allowed depends on `kind`.
#[derive(Debug, Deserialize)]
pub(crate) struct RawReference {
    pub kind: S<String>,
    pub amplitude: Option<S<f64>>,
    pub frequency: Option<S<f64>>,
    pub start: Option<S<f64>>,
    pub rise_time: Option<S<f64>>,
    pub expr: Option<ExprText>,
    pub distance: Option<S<f64>>,
    pub max_velocity: Option<S<f64>>,
    pub max_acceleration: Option<S<f64>>,
    pub max_jerk: Option<S<f64>>,
    pub steps: Option<S<RawSteps>>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawNoise {
    pub kind: Option<S<String>>,
    pub bound: S<f64>,
    #[serde(default)]
    pub seed: u64,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawBacklash {
    pub coupling: S<i64>,
    pub width: S<f64>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawCompliance {
    pub coupling: S<i64>,
    pub stiffness: S<f64>,
}

#[derive(Debug, Deserialize)]
pub(crate) struct RawCoulomb {
    pub body: S<String>,
    pub torque: S<f64>,
}

/// The raw structs a mapping of the file can be read into, for the unknown-key check: each
/// knows its keys (serde's own field list) and the shape of the value under each key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Ty {
    Model,
    Parameter,
    Train,
    Body,
    Coupling,
    Equations,
    NormalForm,
    Disturbance,
    Torque,
    Controller,
    Surface,
    Switching,
    Adaptation,
    Estimator,
    ReferenceFilter,
    Sensor,
    Scenario,
    Reference,
    Noise,
    Backlash,
    Coulomb,
    Compliance,
    Expect,
}

/// What the value under a key is read into.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Shape {
    /// One struct (a mapping with fixed keys).
    Struct(Ty),
    /// A mapping from names (`parameters:`, `scenarios:`) to structs.
    Names(Ty),
    /// A list of structs.
    List(Ty),
    /// A scalar, a list of numbers or a mapping with free keys (`truth:`, `initial:`).
    Leaf,
}

impl Ty {
    /// The keys the struct accepts, as serde reads them.
    pub(crate) fn keys(self) -> &'static [&'static str] {
        match self {
            Ty::Model => fields::<RawModel>(),
            Ty::Parameter => fields::<RawParameter>(),
            Ty::Train => fields::<RawTrain>(),
            Ty::Body => fields::<RawBody>(),
            Ty::Coupling => fields::<RawCoupling>(),
            Ty::Equations => fields::<RawEquations>(),
            Ty::NormalForm => fields::<RawNormalForm>(),
            Ty::Disturbance => fields::<RawDisturbance>(),
            Ty::Torque => fields::<RawTorque>(),
            Ty::Controller => fields::<RawController>(),
            Ty::Surface => fields::<RawSurface>(),
            Ty::Switching => fields::<RawSwitching>(),
            Ty::Adaptation => fields::<RawAdaptation>(),
            Ty::Estimator => fields::<RawEstimator>(),
            Ty::ReferenceFilter => fields::<RawReferenceFilter>(),
            Ty::Sensor => fields::<RawSensor>(),
            Ty::Scenario => fields::<RawScenario>(),
            Ty::Reference => fields::<RawReference>(),
            Ty::Noise => fields::<RawNoise>(),
            Ty::Backlash => fields::<RawBacklash>(),
            Ty::Coulomb => fields::<RawCoulomb>(),
            Ty::Compliance => fields::<RawCompliance>(),
            Ty::Expect => fields::<RawExpect>(),
        }
    }

    /// The shape of the value under `key` (one of [`Ty::keys`]).
    pub(crate) fn child(self, key: &str) -> Shape {
        use Shape::{List, Names, Struct};
        match (self, key) {
            (Ty::Model, "parameters") => Names(Ty::Parameter),
            (Ty::Model, "train") => Struct(Ty::Train),
            (Ty::Model, "equations") => Struct(Ty::Equations),
            (Ty::Model, "normal_form") => Struct(Ty::NormalForm),
            (Ty::Model, "disturbance") => Struct(Ty::Disturbance),
            (Ty::Model, "controller") => Struct(Ty::Controller),
            (Ty::Model, "sensors") => List(Ty::Sensor),
            (Ty::Model, "scenarios") => Names(Ty::Scenario),
            (Ty::Train, "bodies") => List(Ty::Body),
            (Ty::Train, "couplings") => List(Ty::Coupling),
            (Ty::Disturbance, "torques") => List(Ty::Torque),
            (Ty::Controller, "surface") => Struct(Ty::Surface),
            (Ty::Controller, "switching") => Struct(Ty::Switching),
            (Ty::Controller, "adaptation") => Struct(Ty::Adaptation),
            (Ty::Controller, "estimator") => Struct(Ty::Estimator),
            (Ty::Controller, "reference_filter") => Struct(Ty::ReferenceFilter),
            (Ty::Scenario, "reference") => Struct(Ty::Reference),
            (Ty::Scenario, "noise" | "measurement_noise" | "jitter") => Struct(Ty::Noise),
            (Ty::Scenario, "backlash") => List(Ty::Backlash),
            (Ty::Scenario, "coulomb") => List(Ty::Coulomb),
            (Ty::Scenario, "compliance") => List(Ty::Compliance),
            (Ty::Scenario, "expect") => Struct(Ty::Expect),
            _ => Shape::Leaf,
        }
    }
}

/// The field names serde's derive gives a struct (it passes them to `deserialize_struct`, where
/// a probe deserializer records them).
fn fields<'de, T: Deserialize<'de>>() -> &'static [&'static str] {
    struct Probe<'a>(&'a std::cell::Cell<&'static [&'static str]>);
    impl<'de> Deserializer<'de> for Probe<'_> {
        type Error = de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(de::Error::custom("not a struct"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            self.0.set(fields);
            Err(de::Error::custom("probed"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
            option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
            ignored_any
        }
    }
    let cell = std::cell::Cell::new(&[][..]);
    let _ = T::deserialize(Probe(&cell));
    cell.get()
}

/// Any YAML node, kept only to find the key path of a location (for messages of serde errors,
/// which carry a location but no path).
#[derive(Debug)]
pub(crate) enum Node {
    Scalar,
    Seq(Vec<S<Node>>),
    Map(Vec<(S<KeyText>, S<Node>)>),
}

/// A mapping key as text, whatever scalar it is.
#[derive(Debug)]
pub(crate) struct KeyText(pub(crate) String);

impl<'de> Deserialize<'de> for KeyText {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct KeyVisitor;
        impl<'de> Visitor<'de> for KeyVisitor {
            type Value = KeyText;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a scalar key")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<KeyText, E> {
                Ok(KeyText(v.to_owned()))
            }
            fn visit_bool<E: de::Error>(self, v: bool) -> Result<KeyText, E> {
                Ok(KeyText(v.to_string()))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<KeyText, E> {
                Ok(KeyText(v.to_string()))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<KeyText, E> {
                Ok(KeyText(v.to_string()))
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<KeyText, E> {
                Ok(KeyText(v.to_string()))
            }
            fn visit_unit<E: de::Error>(self) -> Result<KeyText, E> {
                Ok(KeyText("null".to_owned()))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<KeyText, A::Error> {
                while seq.next_element::<de::IgnoredAny>()?.is_some() {}
                Ok(KeyText("?".to_owned()))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<KeyText, A::Error> {
                while map
                    .next_entry::<de::IgnoredAny, de::IgnoredAny>()?
                    .is_some()
                {}
                Ok(KeyText("?".to_owned()))
            }
        }
        d.deserialize_any(KeyVisitor)
    }
}

impl<'de> Deserialize<'de> for Node {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct NodeVisitor;
        impl<'de> Visitor<'de> for NodeVisitor {
            type Value = Node;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("any YAML node")
            }
            fn visit_str<E: de::Error>(self, _: &str) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_bool<E: de::Error>(self, _: bool) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_i64<E: de::Error>(self, _: i64) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_u64<E: de::Error>(self, _: u64) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_i128<E: de::Error>(self, _: i128) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_u128<E: de::Error>(self, _: u128) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_f64<E: de::Error>(self, _: f64) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_unit<E: de::Error>(self) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_none<E: de::Error>(self) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_bytes<E: de::Error>(self, _: &[u8]) -> Result<Node, E> {
                Ok(Node::Scalar)
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Node, A::Error> {
                let mut out = Vec::new();
                while let Some(x) = seq.next_element::<S<Node>>()? {
                    out.push(x);
                }
                Ok(Node::Seq(out))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Node, A::Error> {
                let mut out = Vec::new();
                while let Some(k) = map.next_key::<S<KeyText>>()? {
                    let v = map.next_value::<S<Node>>()?;
                    out.push((k, v));
                }
                Ok(Node::Map(out))
            }
        }
        d.deserialize_any(NodeVisitor)
    }
}
