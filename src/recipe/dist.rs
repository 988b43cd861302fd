//! Parameter distributions of a recipe: a constant, `uniform {min, max}`,
//! `choice {values}` or `normal {mean, std, min, max}` (bounded).
//!
//! In TOML: `A = 0.8`, `A = { uniform = { min = 0.7, max = 1.0 } }`,
//! `density = { choice = { values = [1, 2, 3] } }`,
//! `speed = { normal = { mean = 1.0, std = 0.3, min = 0.5, max = 2.0 } }`.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::de::{self, IntoDeserializer, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use std::fmt;
use std::marker::PhantomData;

/// A distribution over values of type `T`.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Dist<T> {
    Const(T),
    Uniform {
        min: T,
        max: T,
    },
    Choice {
        values: Vec<T>,
    },
    Normal {
        mean: f64,
        std: f64,
        min: f64,
        max: f64,
    },
}

#[derive(Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
enum Tagged<T> {
    Uniform {
        min: T,
        max: T,
    },
    Choice {
        values: Vec<T>,
    },
    Normal {
        mean: f64,
        std: f64,
        min: f64,
        max: f64,
    },
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Dist<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for V<T> {
            type Value = Dist<T>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a value or a table { uniform = {min, max} } | { choice = {values} } | { normal = {mean, std, min, max} }")
            }
            fn visit_bool<E: de::Error>(self, v: bool) -> Result<Self::Value, E> {
                T::deserialize(v.into_deserializer()).map(Dist::Const)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
                T::deserialize(v.into_deserializer()).map(Dist::Const)
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
                T::deserialize(v.into_deserializer()).map(Dist::Const)
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Self::Value, E> {
                T::deserialize(v.into_deserializer()).map(Dist::Const)
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
                T::deserialize(v.into_deserializer()).map(Dist::Const)
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
                let t = Tagged::<T>::deserialize(de::value::MapAccessDeserializer::new(map))?;
                Ok(match t {
                    Tagged::Uniform { min, max } => Dist::Uniform { min, max },
                    Tagged::Choice { values } => Dist::Choice { values },
                    Tagged::Normal {
                        mean,
                        std,
                        min,
                        max,
                    } => Dist::Normal {
                        mean,
                        std,
                        min,
                        max,
                    },
                })
            }
        }
        d.deserialize_any(V(PhantomData))
    }
}

/// Values a distribution can produce.
pub trait DistValue: Clone + PartialOrd + fmt::Debug {
    /// Whether `uniform` / `normal` make sense for the type.
    const NUMERIC: bool;
    fn uniform(min: &Self, max: &Self, rng: &mut ChaCha8Rng) -> Self;
    fn from_f64(v: f64) -> Self;
    fn to_f64(&self) -> f64;
}

impl DistValue for f64 {
    const NUMERIC: bool = true;
    fn uniform(min: &f64, max: &f64, rng: &mut ChaCha8Rng) -> f64 {
        if min >= max {
            *min
        } else {
            min + (max - min) * rng.random::<f64>()
        }
    }
    fn from_f64(v: f64) -> f64 {
        v
    }
    fn to_f64(&self) -> f64 {
        *self
    }
}

impl DistValue for u32 {
    const NUMERIC: bool = true;
    fn uniform(min: &u32, max: &u32, rng: &mut ChaCha8Rng) -> u32 {
        if min >= max {
            *min
        } else {
            rng.random_range(*min..=*max)
        }
    }
    fn from_f64(v: f64) -> u32 {
        v.round().clamp(0.0, u32::MAX as f64) as u32
    }
    fn to_f64(&self) -> f64 {
        *self as f64
    }
}

impl DistValue for bool {
    const NUMERIC: bool = false;
    fn uniform(min: &bool, _max: &bool, _rng: &mut ChaCha8Rng) -> bool {
        *min
    }
    fn from_f64(v: f64) -> bool {
        v != 0.0
    }
    fn to_f64(&self) -> f64 {
        *self as u8 as f64
    }
}

impl DistValue for String {
    const NUMERIC: bool = false;
    fn uniform(min: &String, _max: &String, _rng: &mut ChaCha8Rng) -> String {
        min.clone()
    }
    fn from_f64(v: f64) -> String {
        v.to_string()
    }
    fn to_f64(&self) -> f64 {
        f64::NAN
    }
}

impl<T: DistValue> Dist<T> {
    /// Why the distribution is unusable, if it is (empty range, empty choice, ...).
    pub fn check(&self) -> Result<(), String> {
        match self {
            Dist::Const(_) => Ok(()),
            Dist::Uniform { min, max } => {
                if !T::NUMERIC {
                    Err("`uniform` needs numbers; use `choice = { values = [...] }`".into())
                } else if min.partial_cmp(max).is_none() || min > max {
                    Err(format!(
                        "empty range: uniform min {min:?} > max {max:?} (swap them)"
                    ))
                } else {
                    Ok(())
                }
            }
            Dist::Choice { values } if values.is_empty() => {
                Err("empty choice: `values` must list at least one value".into())
            }
            Dist::Choice { .. } => Ok(()),
            Dist::Normal {
                mean,
                std,
                min,
                max,
            } => {
                if !T::NUMERIC {
                    Err("`normal` needs numbers; use `choice = { values = [...] }`".into())
                } else if !(std.is_finite() && *std >= 0.0) {
                    Err(format!("normal std {std} must be finite and >= 0"))
                } else if min.partial_cmp(max).is_none() || min > max || !mean.is_finite() {
                    Err(format!(
                        "empty range: normal bounds min {min} > max {max} (swap them)"
                    ))
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Check that every value the distribution can produce lies in `[lo, hi]`.
    pub fn check_bounds(&self, lo: f64, hi: f64) -> Result<(), String> {
        let (a, b) = self.support();
        if a < lo || b > hi {
            Err(format!(
                "values must lie in [{lo}, {hi}], this distribution reaches [{a}, {b}]"
            ))
        } else {
            Ok(())
        }
    }

    /// Smallest and largest value (numeric types).
    pub fn support(&self) -> (f64, f64) {
        match self {
            Dist::Const(v) => (v.to_f64(), v.to_f64()),
            Dist::Uniform { min, max } => (min.to_f64(), max.to_f64()),
            Dist::Choice { values } => values
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v.to_f64()), b.max(v.to_f64()))
                }),
            Dist::Normal { min, max, .. } => (*min, *max),
        }
    }

    /// One draw. `check` must have passed.
    pub fn sample(&self, rng: &mut ChaCha8Rng) -> T {
        match self {
            Dist::Const(v) => v.clone(),
            Dist::Uniform { min, max } => T::uniform(min, max, rng),
            Dist::Choice { values } => {
                let i = rng.random_range(0..values.len().max(1));
                values[i.min(values.len() - 1)].clone()
            }
            Dist::Normal {
                mean,
                std,
                min,
                max,
            } => T::from_f64(bounded_normal(*mean, *std, *min, *max, rng)),
        }
    }
}

/// Normal draw restricted to `[min, max]` by rejection (at most 64 tries, then clamped).
fn bounded_normal(mean: f64, std: f64, min: f64, max: f64, rng: &mut ChaCha8Rng) -> f64 {
    for _ in 0..64 {
        // Box-Muller from two uniforms: deterministic for a seeded generator.
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random::<f64>();
        let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        let v = mean + std * z;
        if (min..=max).contains(&v) {
            return v;
        }
    }
    mean.clamp(min, max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[derive(Deserialize)]
    struct T1 {
        a: Dist<f64>,
        b: Dist<u32>,
        c: Dist<bool>,
        d: Dist<String>,
        e: Dist<f64>,
    }

    #[test]
    fn parses_every_form() {
        let t: T1 = toml::from_str(
            "a = { uniform = { min = 0.7, max = 1 } }\nb = { choice = { values = [1, 2] } }\nc = true\nd = \"day\"\ne = { normal = { mean = 1.0, std = 0.5, min = 0.5, max = 2.0 } }\n",
        )
        .unwrap();
        assert_eq!(t.a, Dist::Uniform { min: 0.7, max: 1.0 });
        assert_eq!(t.b, Dist::Choice { values: vec![1, 2] });
        assert_eq!(t.c, Dist::Const(true));
        assert_eq!(t.d, Dist::Const("day".to_string()));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..200 {
            let v = t.e.sample(&mut rng);
            assert!((0.5..=2.0).contains(&v));
            let a = t.a.sample(&mut rng);
            assert!((0.7..=1.0).contains(&a));
        }
    }

    #[test]
    fn rejects_unknown_and_empty() {
        let r: Result<T1, _> = toml::from_str("a = { uniform = { min = 0.7, mx = 1 } }\n");
        assert!(r.err().unwrap().to_string().contains("mx"));
        let d = Dist::Uniform { min: 2.0, max: 1.0 };
        assert!(d.check().unwrap_err().contains("empty range"));
        let d: Dist<u32> = Dist::Choice { values: vec![] };
        assert!(d.check().is_err());
        let d = Dist::Uniform {
            min: true,
            max: false,
        };
        assert!(d.check().is_err());
    }
}
