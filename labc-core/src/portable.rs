//! The runtime functions generated controllers call, written against `core` alone and generic
//! over the number type ([`Real`]: `f64`, `f32`, and the interpreter's dual numbers): the angle
//! helpers, the extrapolation of decided references (paper eq. (30)), the checks of gains,
//! parameters and integral action, the integrators (paper eq. (37)), the exact bounded
//! least-squares search of a block (`bounded.rs`), and the numeric solves of blocks no closed form
//! covers (`solve.rs`: the minimum-norm least squares `A⁺ b` by a one-sided Jacobi SVD, and
//! Levenberg–Marquardt). The elementary functions come from the platform (`math.rs`: the standard
//! library's). The crate re-exports them from their topical modules (`angle`, `extrapolation`,
//! `model`, `constrain`, `solve`); `labc emit` copies these files' text into standalone
//! controllers (with `libm`'s functions for `math.rs` where asked), so the two cannot drift apart.
//!
//! Every index in this module is into a fixed-size array within its constant bounds, or a
//! slice whose length the caller fixed.

// Index loops over small fixed-size arrays read as the algebra they implement.
#![allow(clippy::needless_range_loop)]

use core::fmt;
use core::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

mod bounded;
mod math;
mod solve;
pub use bounded::*;
pub use solve::*;

/// The number type the runtime computes in: `f64` (the macro's controllers), `f32` (standalone
/// single-precision controllers), or a dual number (the linearisation of a closed loop).
///
/// Every decision the runtime takes (a branch, a wrap by 2π, a clamp) is a comparison of two
/// numbers; a dual number compares its value parts, so it follows the branch the plain value
/// takes and its derivative is that branch's. The tolerances of the solvers are the type's own
/// (single precision cannot meet double precision's).
pub trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// π.
    const PI: Self;
    /// 2π.
    const TAU: Self;
    /// π/2.
    const FRAC_PI_2: Self;
    /// The machine epsilon.
    const EPSILON: Self;
    /// The smallest positive normal number.
    const MIN_POSITIVE: Self;
    /// The most negative finite number.
    const MIN: Self;
    /// The largest finite number.
    const MAX: Self;
    /// Relative size below which a pivot of the bounded search's Cholesky factorisation is a
    /// direction `A` does not see.
    const PIVOT_TOLERANCE: Self;
    /// Relative tolerance of the bounded search's KKT check on the gradient.
    const KKT_TOLERANCE: Self;
    /// Relative slack of the bounded search's KKT check on a free unknown's bounds.
    const BOUND_SLACK: Self;
    /// Relative rank tolerance of [`least_squares`]: singular values below it times the largest
    /// are treated as zero.
    const LEAST_SQUARES_RANK_TOLERANCE: Self;
    /// Relative residual tolerance of [`levenberg_marquardt`].
    const SOLVE_TOLERANCE: Self;

    /// The constant `v` (rounded to the type; a nonzero `v` below the type's smallest normal
    /// number becomes that number, so that a guard against a division by zero stays a guard).
    fn lit(v: f64) -> Self;
    /// The value as `f64` (exact for `f32`; the value part of a dual number).
    fn to_f64(self) -> f64;

    /// `sin`.
    fn sin(self) -> Self;
    /// `cos`.
    fn cos(self) -> Self;
    /// `(sin, cos)`.
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        (self.sin(), self.cos())
    }
    /// `tan`.
    fn tan(self) -> Self;
    /// `asin`.
    fn asin(self) -> Self;
    /// `acos`.
    fn acos(self) -> Self;
    /// `atan`.
    fn atan(self) -> Self;
    /// `atan2(self, x)`.
    fn atan2(self, x: Self) -> Self;
    /// `√self`.
    fn sqrt(self) -> Self;
    /// `exp`.
    fn exp(self) -> Self;
    /// The natural logarithm.
    fn ln(self) -> Self;
    /// `sinh`.
    fn sinh(self) -> Self;
    /// `cosh`.
    fn cosh(self) -> Self;
    /// `tanh`.
    fn tanh(self) -> Self;
    /// `asinh`.
    fn asinh(self) -> Self;
    /// `atanh`.
    fn atanh(self) -> Self;
    /// `⌊self⌋` (a constant: its derivative is zero).
    fn floor(self) -> Self;
    /// The nearest integer, halves away from zero (a constant).
    fn round(self) -> Self;
    /// `self^y`.
    fn powf(self, y: Self) -> Self;
    /// `self^n`.
    fn powi(self, n: i32) -> Self;
    /// `|self|`.
    fn abs(self) -> Self;
    /// The sign, `±1` (NaN for NaN; a constant).
    fn signum(self) -> Self;
    /// The larger of the two (the other when one is NaN).
    fn max(self, other: Self) -> Self;
    /// The smaller of the two (the other when one is NaN).
    fn min(self, other: Self) -> Self;
    /// `self` within `[lo, hi]` (NaN passing through).
    fn clamp(self, lo: Self, hi: Self) -> Self;
    /// Whether the value is finite.
    fn is_finite(self) -> bool;
    /// Whether the value is NaN.
    fn is_nan(self) -> bool;
}

/// [`Real`] for a floating-point type, its elementary functions from the platform's module.
macro_rules! float_real {
    ($t:ident, $m:ident, $consts:path, [$pivot:expr, $kkt:expr, $slack:expr, $rank:expr, $solve:expr]) => {
        impl Real for $t {
            const ZERO: $t = 0.0;
            const ONE: $t = 1.0;
            const PI: $t = {
                use $consts as c;
                c::PI
            };
            const TAU: $t = {
                use $consts as c;
                c::TAU
            };
            const FRAC_PI_2: $t = {
                use $consts as c;
                c::FRAC_PI_2
            };
            const EPSILON: $t = $t::EPSILON;
            const MIN_POSITIVE: $t = $t::MIN_POSITIVE;
            const MIN: $t = $t::MIN;
            const MAX: $t = $t::MAX;
            const PIVOT_TOLERANCE: $t = $pivot;
            const KKT_TOLERANCE: $t = $kkt;
            const BOUND_SLACK: $t = $slack;
            const LEAST_SQUARES_RANK_TOLERANCE: $t = $rank;
            const SOLVE_TOLERANCE: $t = $solve;

            #[inline]
            fn lit(v: f64) -> $t {
                let x = v as $t;
                if v != 0.0 && $t::abs(x) < $t::MIN_POSITIVE {
                    if v > 0.0 {
                        $t::MIN_POSITIVE
                    } else {
                        -$t::MIN_POSITIVE
                    }
                } else {
                    x
                }
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn sin(self) -> $t {
                math::$m::sin(self)
            }
            #[inline]
            fn cos(self) -> $t {
                math::$m::cos(self)
            }
            #[inline]
            fn tan(self) -> $t {
                math::$m::tan(self)
            }
            #[inline]
            fn asin(self) -> $t {
                math::$m::asin(self)
            }
            #[inline]
            fn acos(self) -> $t {
                math::$m::acos(self)
            }
            #[inline]
            fn atan(self) -> $t {
                math::$m::atan(self)
            }
            #[inline]
            fn atan2(self, x: $t) -> $t {
                math::$m::atan2(self, x)
            }
            #[inline]
            fn sqrt(self) -> $t {
                math::$m::sqrt(self)
            }
            #[inline]
            fn exp(self) -> $t {
                math::$m::exp(self)
            }
            #[inline]
            fn ln(self) -> $t {
                math::$m::ln(self)
            }
            #[inline]
            fn sinh(self) -> $t {
                math::$m::sinh(self)
            }
            #[inline]
            fn cosh(self) -> $t {
                math::$m::cosh(self)
            }
            #[inline]
            fn tanh(self) -> $t {
                math::$m::tanh(self)
            }
            #[inline]
            fn asinh(self) -> $t {
                math::$m::asinh(self)
            }
            #[inline]
            fn atanh(self) -> $t {
                math::$m::atanh(self)
            }
            #[inline]
            fn floor(self) -> $t {
                math::$m::floor(self)
            }
            #[inline]
            fn round(self) -> $t {
                math::$m::round(self)
            }
            #[inline]
            fn powf(self, y: $t) -> $t {
                math::$m::powf(self, y)
            }
            #[inline]
            fn powi(self, n: i32) -> $t {
                math::$m::powi(self, n)
            }
            #[inline]
            fn abs(self) -> $t {
                $t::abs(self)
            }
            #[inline]
            fn signum(self) -> $t {
                $t::signum(self)
            }
            #[inline]
            fn max(self, other: $t) -> $t {
                $t::max(self, other)
            }
            #[inline]
            fn min(self, other: $t) -> $t {
                $t::min(self, other)
            }
            #[inline]
            fn clamp(self, lo: $t, hi: $t) -> $t {
                $t::clamp(self, lo, hi)
            }
            #[inline]
            fn is_finite(self) -> bool {
                $t::is_finite(self)
            }
            #[inline]
            fn is_nan(self) -> bool {
                $t::is_nan(self)
            }
        }
    };
}

float_real!(
    f64,
    m64,
    core::f64::consts,
    [1e-12, 1e-9, 1e-12, 1e-10, 1e-12]
);
float_real!(f32, m32, core::f32::consts, [1e-6, 1e-4, 1e-6, 1e-5, 1e-5]);

/// A controller cannot be built with the given settings.
#[derive(Clone, Debug, PartialEq)]
pub enum DesignError {
    /// A discrete-time gain outside `[0, 1)` (or NaN); paper step (4) of §4.
    GainOutOfRange {
        /// The state the gain belongs to.
        state: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A gain of a hand-written controller that must be finite and positive.
    InvalidGain {
        /// The gain's name.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// An integral gain that makes the error poles of `z² − (1 + k − K_I T) z + k` leave the unit
    /// circle (paper eq. (37)): it must satisfy `0 ≤ K_I T < 2 (1 + k)`.
    UnstableIntegral {
        /// The tracked state.
        state: &'static str,
        /// Its gain `k`.
        gain: f64,
        /// The rejected `K_I`.
        integral: f64,
    },
    /// Integral gains of order 2 or 3 that put an error pole outside the unit circle: a root of
    /// `z (z − 1)^q − k (z − 1)^q + z Σ_j K_j T^j (z − 1)^(q − j)`.
    UnstableIntegrals {
        /// The tracked state.
        state: &'static str,
        /// Its gain `k`.
        gain: f64,
        /// The rejected gains `K_1 … K_q`, then zeros.
        ki: [f64; 3],
        /// The order `q`.
        order: usize,
    },
    /// An anti-windup setting that is not positive, or a back-calculation gain outside [0, 1]
    /// (NaN included).
    InvalidAntiWindup {
        /// `window` or `limit`.
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// The sampling period is not a finite positive number.
    InvalidPeriod(f64),
    /// Bounds on a decided sacrificed reference with NaN or `lower > upper`.
    InvalidReferenceBounds {
        /// The sacrificed state.
        state: &'static str,
        /// The lower bound.
        lower: f64,
        /// The upper bound.
        upper: f64,
    },
    /// A parameter of the design model is NaN or infinite.
    NonFiniteParameter {
        /// The parameter's name.
        name: &'static str,
        /// The value.
        value: f64,
    },
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DesignError::GainOutOfRange { state, value } => write!(
                f,
                "gain of `{state}` is {value}; discrete-time LABC gains must lie in [0, 1) (0 is deadbeat)"
            ),
            DesignError::InvalidGain { name, value } => {
                write!(f, "gain `{name}` is {value}; it must be finite and positive")
            }
            DesignError::InvalidPeriod(t) => write!(f, "sampling period {t} must be finite and positive"),
            DesignError::InvalidReferenceBounds { state, lower, upper } => write!(
                f,
                "bounds [{lower}, {upper}] on the reference of `{state}` are not an interval"
            ),
            DesignError::UnstableIntegral { state, gain, integral } => write!(
                f,
                "integral gain {integral} of `{state}` (with k = {gain}) puts an error pole of \
                 z² − (1 + k − K_I T) z + k outside the unit circle; it needs 0 ≤ K_I T < 2 (1 + k)"
            ),
            DesignError::UnstableIntegrals {
                state,
                gain,
                ki,
                order,
            } => write!(
                f,
                "integral gains {:?} of `{state}` (order {order}, k = {gain}) put an error pole of \
                 z (z − 1)^q − k (z − 1)^q + z Σ_j K_j T^j (z − 1)^(q − j) outside the unit circle",
                &ki[..*order]
            ),
            DesignError::InvalidAntiWindup { name, value } if *name == "back_calculation" => {
                write!(f, "anti-windup `{name}` is {value}; it must lie in [0, 1] (0 is off)")
            }
            DesignError::InvalidAntiWindup { name, value } => {
                write!(f, "anti-windup `{name}` is {value}; it must be positive")
            }
            DesignError::NonFiniteParameter { name, value } => {
                write!(f, "model parameter `{name}` is {value}; parameters must be finite")
            }
        }
    }
}

/// A controller step could not produce a command; the controller's memory is left unchanged.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// A measured value or a reference is NaN or infinite.
    NonFinite {
        /// What was non-finite: `"state"`, `"reference"`, `"reference (next)"`, ….
        what: &'static str,
        /// The name of the quantity.
        name: &'static str,
        /// The value.
        value: f64,
    },
    /// The pivot of a row (the coefficient of its unknown) vanished at this state.
    Singular {
        /// The row, e.g. `der(theta)`.
        row: &'static str,
    },
    /// A row has no exact solution at this state: the value its function must take is outside
    /// the function's range (e.g. `sin s = 1.5`).
    OutOfRange {
        /// The row, e.g. `der(theta)`.
        row: &'static str,
    },
    /// The numeric solve of a block did not converge: the block has no exact solution near the
    /// previous one (or a value was not finite).
    NoConvergence {
        /// The block's first row, e.g. `der(a)`.
        row: &'static str,
    },
    /// The computed command was not finite (an overflow); nothing is output.
    NonFiniteCommand {
        /// The input whose command overflowed.
        input: &'static str,
    },
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::NonFinite { what, name, value } => write!(f, "{what} `{name}` is {value}"),
            StepError::Singular { row } => write!(
                f,
                "row `{row}` is singular at this state (its pivot is zero)"
            ),
            StepError::OutOfRange { row } => write!(
                f,
                "row `{row}` has no exact solution at this state (outside its function's range)"
            ),
            StepError::NoConvergence { row } => write!(
                f,
                "the numeric solve of the block of row `{row}` did not converge"
            ),
            StepError::NonFiniteCommand { input } => {
                write!(f, "the command for `{input}` is not finite")
            }
        }
    }
}

/// Wraps an angle into `[−π, π)`. An angle already in range is returned unchanged (to the bit);
/// others are shifted by the whole number of turns `floor((a + π) / 2π)`, which is cheaper than a
/// floating-point remainder and lands on the same branch.
#[inline]
pub fn wrap_pi<R: Real>(a: R) -> R {
    if a >= -R::PI && a < R::PI {
        a
    } else {
        let w = a - R::TAU * ((a + R::PI) / R::TAU).floor();
        // Rounding can leave `w` a hair outside the interval; fold it back.
        if w >= R::PI {
            w - R::TAU
        } else if w < -R::PI {
            w + R::TAU
        } else {
            w
        }
    }
}

/// The representative of `angle` (mod 2π) nearest to `near`: `near + wrap(angle − near)`.
///
/// Used so that a sacrificed angle reference never jumps by 2π, however many turns the
/// measured angle has wound.
#[inline]
pub fn unwrap_near<R: Real>(angle: R, near: R) -> R {
    let d = angle - near;
    if d >= -R::PI && d < R::PI {
        // Already the nearest branch: keep `angle` exactly rather than `near + (angle − near)`.
        angle
    } else {
        near + wrap_pi(d)
    }
}

/// The angle `q` of the polar pair `s cos q = p1`, `s sin q = p2` (paper eq. (27)), on the branch
/// nearest `measured`. When `(p1, p2)` is (numerically) zero the angle is undetermined
/// (`atan2(0, 0)`); the previous reference is then held, or the measured angle when there is none,
/// so that the heading does not snap to 0. "Numerically zero" is `|(p1, p2)| ≤ 1e-12`, tested on
/// the squared norm (no square root; the same decision as `hypot` except within rounding of the
/// threshold itself).
#[inline]
pub fn polar_angle<R: Real>(p1: R, p2: R, measured: R, previous: Option<R>) -> R {
    let tiny = R::lit(1e-12);
    if p1 * p1 + p2 * p2 > tiny * tiny {
        unwrap_near(p2.atan2(p1), measured)
    } else {
        previous.map_or(measured, |p| unwrap_near(p, measured))
    }
}

/// The angle `q` and the magnitude `s ≥ 0` of a rotation with a known offset:
/// `R(q)·[s; w] = p`, i.e. `s cos q − w sin q = p1`, `s sin q + w cos q = p2` (the vessel's
/// position rows with the sway velocity `w` known). `s = √(|p|² − w²)` and
/// `q = atan2(p2, p1) − atan2(w, s)`, on the branch nearest `measured`. When `|p| < |w|` there is
/// no exact solution: the least-squares best `s = 0` (the rotation that points `w` along `p`) is
/// returned. When `p` and `w` are both numerically zero the angle is undetermined and the previous
/// reference (else the measured angle) is held, as in [`polar_angle`].
#[inline]
pub fn rotation_offset<R: Real>(p1: R, p2: R, w: R, measured: R, previous: Option<R>) -> (R, R) {
    let tiny = R::lit(1e-12);
    let r2 = p1 * p1 + p2 * p2;
    let w2 = w * w;
    if r2 <= tiny * tiny && w2 <= tiny * tiny {
        let q = previous.map_or(measured, |p| unwrap_near(p, measured));
        return (q, R::ZERO);
    }
    let s = if r2 > w2 { (r2 - w2).sqrt() } else { R::ZERO };
    let q = p2.atan2(p1) - w.atan2(s);
    (unwrap_near(q, measured), s)
}

/// The heading at the end of the arc from the robot to a target point (the chord of an arc,
/// paper eqs. (41), (43)): with a constant speed and turn rate over the sample, a unicycle
/// starting at heading `measured` moves along a circular arc whose chord `p` makes the angle `α`
/// with the starting heading, and the arc turns by `2α`. The result is `measured + 2α`, with `α`
/// taken in `(−π/2, π/2]` (the target ahead is reached driving forward, one behind driving
/// backward), so the heading never jumps by 2π. When the chord `p = (p1, p2)` is numerically zero
/// (`|p| ≤ 1e-12`) every heading is consistent with standing still: the previous decision is held
/// (the measured heading when there is none), as in [`polar_angle`].
#[inline]
pub fn chord_angle<R: Real>(p1: R, p2: R, measured: R, previous: Option<R>) -> R {
    let tiny = R::lit(1e-12);
    if p1 * p1 + p2 * p2 <= tiny * tiny {
        return previous.map_or(measured, |p| unwrap_near(p, measured));
    }
    let mut alpha = wrap_pi(p2.atan2(p1) - measured);
    if alpha > R::FRAC_PI_2 {
        alpha -= R::PI;
    } else if alpha <= -R::FRAC_PI_2 {
        alpha += R::PI;
    }
    measured + R::lit(2.0) * alpha
}

/// Below this `|sin α|` (the sine of the angle between the heading and the chord, about 0.57°)
/// [`chord_speed`] uses the arc-consistent form instead of paper eq. (44).
pub const CHORD_SIN_MIN: f64 = 1e-2;

/// The speed `s` that carries a unicycle along the chord `p = (p1, p2)` (the desired displacement
/// divided by `T`, in the pair's frame) while it turns by `2φ` in the sample, starting at heading
/// `theta`; `None` when the turn makes the chord unreachable (`sin φ ≈ 0` with `φ ≠ 0`: a half
/// turn or more per sample).
///
/// Where the chord is well off the heading (`|sin α| ≥` [`CHORD_SIN_MIN`], `α` the angle between
/// them) this is the paper's eq. (44), `s = φ |p|² / (p2 cos θ − p1 sin θ)` (with `φ = W T / 2`:
/// `V = W |Δ|² / (2 (Δy cos θ − Δx sin θ))`). Its denominator `|p| sin α` vanishes on straight
/// lines, where (44) is `0/0` or, when the turn `2φ` differs from the arc's `2α` (a damped heading
/// gain), unbounded. There the arc-consistent form is used instead: the least-squares speed along
/// the arc of turn `2φ`, `s = (p1 cos(θ + φ) + p2 sin(θ + φ)) · φ / sin φ` (a series near `φ = 0`),
/// which is `|p| φ / sin φ` when the chord lies along the arc and equals (44) whenever `φ = α`.
#[inline]
pub fn chord_speed<R: Real>(p1: R, p2: R, theta: R, phi: R) -> Option<R> {
    let (sin_t, cos_t) = theta.sin_cos();
    let den = p2 * cos_t - p1 * sin_t;
    let n2 = p1 * p1 + p2 * p2;
    let min = R::lit(CHORD_SIN_MIN);
    if den * den >= min * min * n2 && den != R::ZERO {
        return Some(phi * n2 / den);
    }
    // φ / sin φ: a series below 1e-4 (error below 1e-17), else the ratio.
    let ratio = if phi.abs() < R::lit(1e-4) {
        let p2 = phi * phi;
        R::ONE + p2 / R::lit(6.0) + R::lit(7.0) * p2 * p2 / R::lit(360.0)
    } else {
        let s = phi.sin();
        if s.abs() < R::lit(1e-9) {
            return None;
        }
        phi / s
    };
    let (sin_a, cos_a) = (theta + phi).sin_cos();
    Some((p1 * cos_a + p2 * sin_a) * ratio)
}

/// A function whose inverse a generated controller applies (`a·h(s) + d = b`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Inverse {
    /// `tan`: `atan`, shifted by a multiple of π to the branch nearest the measured value.
    Tan,
    /// `atan`: `tan` on (−π/2, π/2).
    Atan,
    /// `sin`: `asin` on [−1, 1] (principal branch).
    Sin,
    /// `asin`: `sin` on [−π/2, π/2].
    Asin,
    /// `exp`: `ln` on (0, ∞).
    Exp,
    /// `ln`: `exp`.
    Ln,
    /// `sinh`: `asinh`.
    Sinh,
    /// `tanh`: `atanh` on (−1, 1).
    Tanh,
    /// `s^n`, `n` odd: the real `n`-th root.
    OddPower(i32),
}

/// `h⁻¹(y)`, or `None` when `y` is outside the range of `h` (or the result is not finite).
/// `measured` (when the unknown is a measured state) picks the branch of `tan`'s inverse.
pub fn invert<R: Real>(h: Inverse, y: R, measured: Option<R>) -> Option<R> {
    let v = match h {
        Inverse::Tan => {
            let a = y.atan();
            match measured {
                Some(m) => a + R::PI * ((m - a) / R::PI).round(),
                None => a,
            }
        }
        Inverse::Atan if y.abs() < R::FRAC_PI_2 => y.tan(),
        Inverse::Sin if y.abs() <= R::ONE => y.asin(),
        Inverse::Asin if y.abs() <= R::FRAC_PI_2 => y.sin(),
        Inverse::Exp if y > R::ZERO => y.ln(),
        Inverse::Ln => y.exp(),
        Inverse::Sinh => y.asinh(),
        Inverse::Tanh if y.abs() < R::ONE => y.atanh(),
        Inverse::OddPower(n) => odd_root(y, n),
        _ => return None,
    };
    v.is_finite().then_some(v)
}

/// `h⁻¹` at the value of `h`'s range nearest `y`, and whether `y` had to be moved there: the
/// least-squares best of `h(s) = y` when it has no exact solution (`sin s = 1.5` gives `s = π/2`,
/// flagged), instead of no command. Where the range is open (`tanh`, `exp`, `atan`), the nearest
/// value is the last representable one inside it, so the result stays finite (`exp s = −1` gives
/// `s = ln(f64::MIN_POSITIVE)`); the actuator limits then clip such a command. `None` only for a
/// `y` that is not finite. `measured` picks the branch of `tan`'s inverse, as in [`invert`].
pub fn invert_saturating<R: Real>(h: Inverse, y: R, measured: Option<R>) -> Option<(R, bool)> {
    let (y, moved) = saturate_argument(h, y)?;
    match invert(h, y, measured) {
        Some(v) => Some((v, moved)),
        // At the edge of the range the inverse itself can round out of it (`exp` of
        // `ln f64::MAX`): the largest finite value of that sign.
        None => Some((if y < R::ZERO { R::MIN } else { R::MAX }, true)),
    }
}

/// The real odd root `sign(y) |y|^(1/n)`.
#[inline]
pub fn odd_root<R: Real>(y: R, n: i32) -> R {
    y.signum() * y.abs().powf(R::ONE / R::lit(f64::from(n)))
}

/// The value of `h`'s range nearest `y` ([`invert_saturating`]'s argument), and whether `y` had
/// to be moved there; `None` for a `y` that is not finite.
pub fn saturate_argument<R: Real>(h: Inverse, y: R) -> Option<(R, bool)> {
    if !y.is_finite() {
        return None;
    }
    let clamp = |lo: R, hi: R| {
        if y < lo {
            (lo, true)
        } else if y > hi {
            (hi, true)
        } else {
            (y, false)
        }
    };
    Some(match h {
        Inverse::Sin => clamp(-R::ONE, R::ONE),
        Inverse::Asin => clamp(-R::FRAC_PI_2, R::FRAC_PI_2),
        Inverse::Atan => {
            let top = R::FRAC_PI_2 * (R::ONE - R::EPSILON);
            clamp(-top, top)
        }
        Inverse::Tanh => {
            let top = R::ONE - R::lit(0.5) * R::EPSILON;
            clamp(-top, top)
        }
        Inverse::Exp => clamp(R::MIN_POSITIVE, R::MAX),
        Inverse::Ln => clamp(R::MIN, R::MAX.ln()),
        Inverse::Tan | Inverse::Sinh | Inverse::OddPower(_) => (y, false),
    })
}

/// Order of the extrapolation of eq. (30).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Extrapolation {
    /// `z̄_ez,n+1 = z̄_ez,n` (the paper's recommendation for small T).
    #[default]
    Zero,
    /// `z̄_ez,n+1 = 2 z̄_ez,n − z̄_ez,n−1`, eq. (23).
    First,
    /// `z̄_ez,n+1 = z̄_ez,n + Δ_n + (Δ_n − Δ_{n−1})/2`, the last line of (30) (a Taylor step
    /// with backward differences: it halves the first-order error but is not exact for
    /// quadratic sequences).
    Second,
    /// `z̄_ez,n+1 = 3 z̄_ez,n − 3 z̄_ez,n−1 + z̄_ez,n−2`, the exact extrapolation of a quadratic
    /// sequence (`z_n + Δ_n + (Δ_n − Δ_{n−1})`).
    Quadratic,
}

impl Extrapolation {
    /// Parses `zero`/`first`/`second` (or `0`/`1`/`2`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "zero" | "0" => Some(Extrapolation::Zero),
            "first" | "1" => Some(Extrapolation::First),
            "second" | "2" => Some(Extrapolation::Second),
            "quadratic" => Some(Extrapolation::Quadratic),
            _ => None,
        }
    }
}

/// The last two values of one sacrificed reference (`z̄_ez,n−1`, `z̄_ez,n−2`).
///
/// Until enough values are known, a lower order is used (order 0 at the first step). For angles
/// the differences are wrapped, so values on different 2π branches extrapolate correctly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct History<R = f64> {
    values: [R; 2],
    len: u8,
}

impl<R: Real> Default for History<R> {
    fn default() -> Self {
        Self::new()
    }
}

impl<R: Real> History<R> {
    /// An empty history.
    pub const fn new() -> Self {
        History {
            values: [R::ZERO; 2],
            len: 0,
        }
    }

    /// The most recent value, if any.
    #[inline]
    pub fn last(&self) -> Option<R> {
        (self.len > 0).then_some(self.values[0])
    }

    /// Records `z̄_ez,n` once the step has succeeded.
    #[inline]
    pub fn push(&mut self, value: R) {
        self.values[1] = self.values[0];
        self.values[0] = value;
        self.len = (self.len + 1).min(2);
    }

    /// Forgets every value.
    #[inline]
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// A full history of `z̄_ez,n−1 = values[0]` and `z̄_ez,n−2 = values[1]`.
    #[inline]
    pub const fn full(values: [R; 2]) -> Self {
        History { values, len: 2 }
    }

    /// The stored values, the most recent first (those not yet known are zero).
    #[inline]
    pub fn values(&self) -> [R; 2] {
        self.values
    }

    /// How many values are known (0 to 2).
    #[inline]
    pub fn known(&self) -> u8 {
        self.len
    }

    /// `z̄_ez,n+1` from `z̄_ez,n = now` and the stored past values, eq. (30).
    #[inline]
    pub fn extrapolate(&self, now: R, order: Extrapolation, angle: bool) -> R {
        let diff = |a: R, b: R| if angle { wrap_pi(a - b) } else { a - b };
        let available = match order {
            Extrapolation::Zero => 0,
            Extrapolation::First => 1,
            Extrapolation::Second | Extrapolation::Quadratic => 2,
        }
        .min(self.len);
        match available {
            0 => now,
            1 => now + diff(now, self.values[0]),
            _ => {
                let d1 = diff(now, self.values[0]);
                let d0 = diff(self.values[0], self.values[1]);
                if order == Extrapolation::Quadratic {
                    now + d1 + (d1 - d0)
                } else {
                    now + d1 + (d1 - d0) / R::lit(2.0)
                }
            }
        }
    }
}

/// Checks a discrete-time LABC gain: `0 ≤ k < 1` (paper §4 step (4); `k = 0` is deadbeat).
///
/// # Errors
/// [`DesignError::GainOutOfRange`] for `k < 0`, `k ≥ 1` or NaN.
pub fn check_gain<R: Real>(state: &'static str, value: R) -> Result<R, DesignError> {
    if value >= R::ZERO && value < R::ONE {
        Ok(value)
    } else {
        Err(DesignError::GainOutOfRange {
            state,
            value: value.to_f64(),
        })
    }
}

/// Checks a continuous-time LABC gain: finite and positive (paper §3: `k > 0`).
///
/// # Errors
/// [`DesignError::GainOutOfRange`] otherwise.
pub fn check_continuous_gain<R: Real>(state: &'static str, value: R) -> Result<R, DesignError> {
    if value.is_finite() && value > R::ZERO {
        Ok(value)
    } else {
        Err(DesignError::GainOutOfRange {
            state,
            value: value.to_f64(),
        })
    }
}

/// The backward-difference rate `(now − previous) / T` of a decided reference (wrapped for
/// angles), 0 without a previous value (paper Remark 1).
#[inline]
pub fn backward_rate<R: Real>(now: R, previous: Option<R>, period: R, angle: bool) -> R {
    match previous {
        None => R::ZERO,
        Some(p) if angle => wrap_pi(now - p) / period,
        Some(p) => (now - p) / period,
    }
}

/// Checks a model parameter: finite.
///
/// # Errors
/// [`DesignError::NonFiniteParameter`] otherwise.
pub fn check_parameter<R: Real>(name: &'static str, value: R) -> Result<R, DesignError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(DesignError::NonFiniteParameter {
            name,
            value: value.to_f64(),
        })
    }
}

/// Checks an integral gain against its state's gain `k` and the period: the error poles, the
/// roots of `z² − (1 + k − K_I T) z + k` (paper eq. (37)), lie inside the unit circle (Jury:
/// `0 < K_I T < 2 (1 + k)`), or `K_I = 0` (no integral action).
///
/// # Errors
/// [`DesignError::UnstableIntegral`] otherwise (NaN included).
pub fn check_integral<R: Real>(
    state: &'static str,
    gain: R,
    integral: R,
    period: R,
) -> Result<R, DesignError> {
    // The order-1 case of the Schur–Cohn check, with the order-1 error.
    match check_integral_orders(state, gain, &[integral], period) {
        Ok(()) => Ok(integral),
        Err(_) => Err(DesignError::UnstableIntegral {
            state,
            gain: gain.to_f64(),
            integral: integral.to_f64(),
        }),
    }
}

/// Whether every root of the real polynomial `c[0] zⁿ + c[1] zⁿ⁻¹ + … + c[n]` (`c[0] ≠ 0`,
/// `n ≤ 7`) lies strictly inside the unit circle, by the Schur–Cohn recursion: with
/// `a = c[n] / c[0]`, the polynomial is stable iff `|a| < 1` and the degree-`n − 1` polynomial
/// `c[i] − a c[n − i]` is. NaN coefficients are unstable, and so (not a polynomial it takes) is
/// an empty slice or a degree above 7.
pub fn schur_stable<R: Real>(c: &[R]) -> bool {
    if c.is_empty() || c.len() > 8 {
        return false;
    }
    let mut p = [R::ZERO; 8];
    p[..c.len()].copy_from_slice(c);
    let mut n = c.len() - 1;
    while n > 0 {
        if !(p[0] != R::ZERO && p[..=n].iter().all(|v| v.is_finite())) {
            return false;
        }
        let a = p[n] / p[0];
        if a.abs() >= R::ONE || a.is_nan() {
            return false;
        }
        let mut q = [R::ZERO; 8];
        for i in 0..n {
            q[i] = p[i] - a * p[n - i];
        }
        p = q;
        n -= 1;
    }
    true
}

/// The error polynomial of integral action of order `q = ki.len()` (1 to 3) on the design model:
/// `z (z − 1)^q − k (z − 1)^q + z Σ_j K_j T^j (z − 1)^(q − j)`, highest power first (degree
/// `q + 1`). It comes from `e_n+1 = k e_n − Σ_j K_j U^(j)_n+1` with `U^(1)_n+1 = U^(1)_n + T e_n`
/// and `U^(j)_n+1 = U^(j)_n + T U^(j−1)_n` (so `U^(j) = T^j e / (z − 1)^j`); for `q = 1` it is
/// `z² − (1 + k − K_I T) z + k` (paper eq. (37)). Other orders give zeros (no polynomial, which
/// [`schur_stable`] calls unstable).
pub fn integral_polynomial<R: Real>(gain: R, ki: &[R], period: R) -> [R; 5] {
    let q = ki.len();
    if !(1..=3).contains(&q) {
        return [R::ZERO; 5];
    }
    // (z − 1)^m, highest first, padded to length 5.
    let binom = |m: usize| -> [R; 5] {
        let mut c = [R::ZERO; 5];
        c[0] = R::ONE;
        for _ in 0..m {
            for i in (1..5).rev() {
                let prev = c[i - 1];
                c[i] -= prev;
            }
        }
        c
    };
    let mut p = [R::ZERO; 5];
    let zq = binom(q); // (z − 1)^q: degree q, coefficients c[0..=q]
    for i in 0..=q {
        p[i] += zq[i]; // z (z − 1)^q: degree q + 1
        p[i + 1] -= gain * zq[i];
    }
    let mut t = R::ONE;
    for (j, &k_j) in ki.iter().enumerate() {
        t *= period;
        let b = binom(q - (j + 1)); // degree q − j − 1; times z: degree q − j
        let shift = (q + 1) - (q - (j + 1) + 1);
        for i in 0..=(q - (j + 1)) {
            p[shift + i] += k_j * t * b[i];
        }
    }
    p
}

/// Checks integral gains `K_1 … K_q` of orders 1 to 3 against the state's gain `k` and the
/// period: every root of [`integral_polynomial`] inside the unit circle (Schur–Cohn). Trailing
/// zero gains lower the order (their integrators do not act); all zero is no integral action.
///
/// # Errors
/// [`DesignError::UnstableIntegrals`] otherwise (NaN included).
pub fn check_integral_orders<R: Real>(
    state: &'static str,
    gain: R,
    ki: &[R],
    period: R,
) -> Result<(), DesignError> {
    let order = ki.iter().rposition(|&k| k != R::ZERO).map_or(0, |i| i + 1);
    if order == 0 {
        return Ok(());
    }
    let p = integral_polynomial(gain, &ki[..order], period);
    if schur_stable(&p[..order + 2]) {
        Ok(())
    } else {
        let mut padded = [0.0; 3];
        for (d, k) in padded.iter_mut().zip(ki) {
            *d = k.to_f64();
        }
        Err(DesignError::UnstableIntegrals {
            state,
            gain: gain.to_f64(),
            ki: padded,
            order: ki.len(),
        })
    }
}

/// One step of the integrator of order `j ≥ 2`: `U^(j)_n+1 = U^(j)_n + T U^(j−1)_n`, frozen
/// while `|e_n| > window` (as the first order, [`integrate`]), and clamped to `±limit`.
#[inline]
pub fn integrate_higher<R: Real>(
    previous: R,
    lower: R,
    error: R,
    period: R,
    window: R,
    limit: R,
) -> R {
    let next = if error.abs() <= window {
        previous + period * lower
    } else {
        previous
    };
    next.clamp(-limit, limit)
}

/// One back-calculation correction of an integral `u`: `u + c` when `c` moves it toward zero,
/// stopping at zero; `u` unchanged when `c` would push it further out (the integral gives back
/// its own share of an undeliverable push, it does not absorb the rest of the command's).
#[inline]
pub fn back_calculate<R: Real>(u: R, c: R) -> R {
    if u > R::ZERO && c < R::ZERO {
        (u + c).max(R::ZERO)
    } else if u < R::ZERO && c > R::ZERO {
        (u + c).min(R::ZERO)
    } else {
        u
    }
}

/// Checks a back-calculation gain: `0 ≤ β ≤ 1` (0 is off).
///
/// # Errors
/// [`DesignError::InvalidAntiWindup`] otherwise (NaN included).
pub fn check_back_calculation<R: Real>(value: R) -> Result<R, DesignError> {
    if value >= R::ZERO && value <= R::ONE {
        Ok(value)
    } else {
        Err(DesignError::InvalidAntiWindup {
            name: "back_calculation",
            value: value.to_f64(),
        })
    }
}

/// Checks an anti-windup setting: positive (infinity allowed: no limit).
///
/// # Errors
/// [`DesignError::InvalidAntiWindup`] otherwise.
pub fn check_anti_windup<R: Real>(name: &'static str, value: R) -> Result<R, DesignError> {
    if value > R::ZERO {
        Ok(value)
    } else {
        Err(DesignError::InvalidAntiWindup {
            name,
            value: value.to_f64(),
        })
    }
}

/// One step of an integrator with anti-windup, paper eq. (37): `U_n+1 = U_n + T e_n`, frozen
/// (conditional integration) while `|e_n| > window`, and clamped to `±limit`.
#[inline]
pub fn integrate<R: Real>(previous: R, error: R, period: R, window: R, limit: R) -> R {
    integrate_higher(previous, error, error, period, window, limit)
}

/// Checks a sampling period: finite and positive.
///
/// # Errors
/// [`DesignError::InvalidPeriod`] otherwise.
pub fn check_period<R: Real>(period: R) -> Result<R, DesignError> {
    if period.is_finite() && period > R::ZERO {
        Ok(period)
    } else {
        Err(DesignError::InvalidPeriod(period.to_f64()))
    }
}
