//! Matrix-shaped values in TOML: either the diagonal (N numbers) or the full N×N matrix as an
//! array of rows. Parsed by hand so that a wrong shape says what shape was expected.

use nalgebra::{Matrix3, Matrix6};
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;
use std::fmt;

#[derive(Deserialize)]
#[serde(untagged)]
enum NumOrRow {
    Num(f64),
    Row(Vec<f64>),
}

fn parse_square<'de, A: SeqAccess<'de>>(mut seq: A, n: usize) -> Result<Vec<f64>, A::Error> {
    let mut items = Vec::new();
    while let Some(item) = seq.next_element::<NumOrRow>()? {
        items.push(item);
    }
    let expect = || {
        de::Error::custom(format!(
            "expected {n} numbers (the diagonal) or {n} rows of {n} numbers (the full matrix)"
        ))
    };
    if items.iter().all(|i| matches!(i, NumOrRow::Num(_))) {
        if items.len() != n {
            return Err(expect());
        }
        let mut m = vec![0.0; n * n];
        for (k, i) in items.iter().enumerate() {
            if let NumOrRow::Num(x) = i {
                m[k * n + k] = *x;
            }
        }
        Ok(m)
    } else {
        if items.len() != n {
            return Err(expect());
        }
        let mut m = Vec::with_capacity(n * n);
        for i in items {
            match i {
                NumOrRow::Row(r) if r.len() == n => m.extend(r),
                _ => return Err(expect()),
            }
        }
        Ok(m)
    }
}

macro_rules! square_type {
    ($name:ident, $mat:ty, $n:expr, $doc:expr) => {
        #[doc = $doc]
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $name(pub $mat);

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct V;
                impl<'de> Visitor<'de> for V {
                    type Value = $name;
                    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                        write!(
                            f,
                            "{} numbers (the diagonal) or {} rows of {} numbers",
                            $n, $n, $n
                        )
                    }
                    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<$name, A::Error> {
                        let v = parse_square(seq, $n)?;
                        Ok($name(<$mat>::from_row_slice(&v)))
                    }
                }
                d.deserialize_seq(V)
            }
        }
    };
}

square_type!(
    Mat3OrDiag,
    Matrix3<f64>,
    3,
    "A 3×3 matrix given as its diagonal or in full."
);
square_type!(
    Mat6OrDiag,
    Matrix6<f64>,
    6,
    "A 6×6 matrix given as its diagonal or in full."
);
