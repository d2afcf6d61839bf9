//! The elementary functions the runtime's number types take from their platform: here the
//! standard library's. A standalone `no_std` controller carries its own module of the same
//! functions from the `libm` crate in place of this one.

macro_rules! platform {
    ($m:ident, $t:ident) => {
        /// The functions on one floating-point type.
        pub mod $m {
            /// `sin x`.
            #[inline]
            pub fn sin(x: $t) -> $t {
                x.sin()
            }
            /// `cos x`.
            #[inline]
            pub fn cos(x: $t) -> $t {
                x.cos()
            }
            /// `tan x`.
            #[inline]
            pub fn tan(x: $t) -> $t {
                x.tan()
            }
            /// `asin x`.
            #[inline]
            pub fn asin(x: $t) -> $t {
                x.asin()
            }
            /// `acos x`.
            #[inline]
            pub fn acos(x: $t) -> $t {
                x.acos()
            }
            /// `atan x`.
            #[inline]
            pub fn atan(x: $t) -> $t {
                x.atan()
            }
            /// `atan2(y, x)`.
            #[inline]
            pub fn atan2(y: $t, x: $t) -> $t {
                y.atan2(x)
            }
            /// `√x`.
            #[inline]
            pub fn sqrt(x: $t) -> $t {
                x.sqrt()
            }
            /// `eˣ`.
            #[inline]
            pub fn exp(x: $t) -> $t {
                x.exp()
            }
            /// `ln x`.
            #[inline]
            pub fn ln(x: $t) -> $t {
                x.ln()
            }
            /// `sinh x`.
            #[inline]
            pub fn sinh(x: $t) -> $t {
                x.sinh()
            }
            /// `cosh x`.
            #[inline]
            pub fn cosh(x: $t) -> $t {
                x.cosh()
            }
            /// `tanh x`.
            #[inline]
            pub fn tanh(x: $t) -> $t {
                x.tanh()
            }
            /// `asinh x`.
            #[inline]
            pub fn asinh(x: $t) -> $t {
                x.asinh()
            }
            /// `atanh x`.
            #[inline]
            pub fn atanh(x: $t) -> $t {
                x.atanh()
            }
            /// `⌊x⌋`.
            #[inline]
            pub fn floor(x: $t) -> $t {
                x.floor()
            }
            /// `x` rounded to the nearest integer, halves away from zero.
            #[inline]
            pub fn round(x: $t) -> $t {
                x.round()
            }
            /// `xʸ`.
            #[inline]
            pub fn powf(x: $t, y: $t) -> $t {
                x.powf(y)
            }
            /// `xⁿ`.
            #[inline]
            pub fn powi(x: $t, n: i32) -> $t {
                x.powi(n)
            }
        }
    };
}

platform!(m64, f64);
platform!(m32, f32);
