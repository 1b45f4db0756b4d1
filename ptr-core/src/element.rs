//! Element types: the float element trait every backend is generic over (f32, f64), and the fixed
//! int (i64) and bool element types. DESIGN.md section 3.

use num_traits::{Float, FromPrimitive, ToPrimitive};
use std::fmt::Debug;

/// A float element a backend computes in: `f32` (the default) or `f64` (gradcheck).
pub trait FloatElement:
    Float + FromPrimitive + ToPrimitive + Debug + Default + Send + Sync + 'static + std::iter::Sum
{
    /// Short name ("f32", "f64") for reports and errors.
    const NAME: &'static str;
    /// Machine epsilon of the type, as f64 (for tolerances).
    const EPS: f64;
    /// Lossy conversion from f64 (rounds to nearest).
    fn from_f64_lossy(v: f64) -> Self;
    /// Widening conversion to f64.
    fn to_f64_lossy(self) -> f64;
}

impl FloatElement for f32 {
    const NAME: &'static str = "f32";
    const EPS: f64 = f32::EPSILON as f64;
    #[inline]
    fn from_f64_lossy(v: f64) -> Self {
        v as f32
    }
    #[inline]
    fn to_f64_lossy(self) -> f64 {
        self as f64
    }
}

impl FloatElement for f64 {
    const NAME: &'static str = "f64";
    const EPS: f64 = f64::EPSILON;
    #[inline]
    fn from_f64_lossy(v: f64) -> Self {
        v
    }
    #[inline]
    fn to_f64_lossy(self) -> f64 {
        self
    }
}

/// Host values that can be turned into a backend's float element (any float or integer type).
pub trait ToFloatElement: Copy + 'static {
    /// The value as f64 (exact for f32, f64 and integers below 2^53).
    fn to_f64_value(self) -> f64;
}

macro_rules! impl_to_float_element {
    ($($t:ty),*) => {$(
        impl ToFloatElement for $t {
            #[inline]
            fn to_f64_value(self) -> f64 { self as f64 }
        }
    )*};
}
impl_to_float_element!(f32, f64, i8, i16, i32, i64, u8, u16, u32, u64, usize, isize);

/// Converts a host vector to `Vec<E>`, without a copy when the types already agree.
pub fn convert_vec<T: ToFloatElement, E: FloatElement>(data: Vec<T>) -> Vec<E> {
    let any: Box<dyn std::any::Any> = Box::new(data);
    match any.downcast::<Vec<E>>() {
        Ok(same) => *same,
        Err(any) => {
            let data = *any
                .downcast::<Vec<T>>()
                .expect("convert_vec: value is a Vec<T> by construction");
            data.into_iter()
                .map(|v| E::from_f64_lossy(v.to_f64_value()))
                .collect()
        }
    }
}
