//! The runtime functions generated controllers call, written against `core` alone: the angle
//! helpers, the extrapolation of decided references (paper eq. (30)), the checks of gains,
//! parameters and integral action, the integrators (paper eq. (37)), the exact bounded
//! least-squares search of a block, and the numeric solves of blocks no closed form covers (the
//! minimum-norm least squares `A⁺ b` by a one-sided Jacobi SVD, and Levenberg–Marquardt). The
//! crate re-exports them from their topical modules (`angle`, `extrapolation`, `model`,
//! `constrain`, `solve`); `labc emit` copies this file's text into
//! standalone controllers (with `f32` for `f64` where asked), so the two cannot drift apart.
//!
//! Every index in this module is into a fixed-size array within its constant bounds, or a
//! slice whose length the caller fixed.

// Index loops over small fixed-size arrays read as the algebra they implement.
#![allow(clippy::needless_range_loop)]

use core::f64::consts::{PI, TAU};
use core::fmt;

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

/// Wraps an angle into `[−π, π)`. An angle already in range is returned unchanged (to the bit);
/// others are shifted by the whole number of turns `floor((a + π) / 2π)`, which is cheaper than a
/// floating-point remainder and lands on the same branch.
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    if (-PI..PI).contains(&a) {
        a
    } else {
        let w = a - TAU * ((a + PI) / TAU).floor();
        // Rounding can leave `w` a hair outside the interval; fold it back.
        if w >= PI {
            w - TAU
        } else if w < -PI {
            w + TAU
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
pub fn unwrap_near(angle: f64, near: f64) -> f64 {
    let d = angle - near;
    if (-PI..PI).contains(&d) {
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
pub fn polar_angle(p1: f64, p2: f64, measured: f64, previous: Option<f64>) -> f64 {
    const TINY: f64 = 1e-12;
    if p1 * p1 + p2 * p2 > TINY * TINY {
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
pub fn rotation_offset(
    p1: f64,
    p2: f64,
    w: f64,
    measured: f64,
    previous: Option<f64>,
) -> (f64, f64) {
    const TINY: f64 = 1e-12;
    let r2 = p1 * p1 + p2 * p2;
    let w2 = w * w;
    if r2 <= TINY * TINY && w2 <= TINY * TINY {
        let q = previous.map_or(measured, |p| unwrap_near(p, measured));
        return (q, 0.0);
    }
    let s = if r2 > w2 { (r2 - w2).sqrt() } else { 0.0 };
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
pub fn chord_angle(p1: f64, p2: f64, measured: f64, previous: Option<f64>) -> f64 {
    use core::f64::consts::FRAC_PI_2;
    const TINY: f64 = 1e-12;
    if p1 * p1 + p2 * p2 <= TINY * TINY {
        return previous.map_or(measured, |p| unwrap_near(p, measured));
    }
    let mut alpha = wrap_pi(p2.atan2(p1) - measured);
    if alpha > FRAC_PI_2 {
        alpha -= PI;
    } else if alpha <= -FRAC_PI_2 {
        alpha += PI;
    }
    measured + 2.0 * alpha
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
pub fn chord_speed(p1: f64, p2: f64, theta: f64, phi: f64) -> Option<f64> {
    let (sin_t, cos_t) = theta.sin_cos();
    let den = p2 * cos_t - p1 * sin_t;
    let n2 = p1 * p1 + p2 * p2;
    if den * den >= CHORD_SIN_MIN * CHORD_SIN_MIN * n2 && den != 0.0 {
        return Some(phi * n2 / den);
    }
    // φ / sin φ: a series below 1e-4 (error below 1e-17), else the ratio.
    let ratio = if phi.abs() < 1e-4 {
        let p2 = phi * phi;
        1.0 + p2 / 6.0 + 7.0 * p2 * p2 / 360.0
    } else {
        let s = phi.sin();
        if s.abs() < 1e-9 {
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
pub fn invert(h: Inverse, y: f64, measured: Option<f64>) -> Option<f64> {
    use core::f64::consts::FRAC_PI_2;
    let v = match h {
        Inverse::Tan => {
            let a = y.atan();
            match measured {
                Some(m) => a + PI * ((m - a) / PI).round(),
                None => a,
            }
        }
        Inverse::Atan if y.abs() < FRAC_PI_2 => y.tan(),
        Inverse::Sin if y.abs() <= 1.0 => y.asin(),
        Inverse::Asin if y.abs() <= FRAC_PI_2 => y.sin(),
        Inverse::Exp if y > 0.0 => y.ln(),
        Inverse::Ln => y.exp(),
        Inverse::Sinh => y.asinh(),
        Inverse::Tanh if y.abs() < 1.0 => y.atanh(),
        Inverse::OddPower(n) => y.signum() * y.abs().powf(1.0 / n as f64),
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
pub fn invert_saturating(h: Inverse, y: f64, measured: Option<f64>) -> Option<(f64, bool)> {
    let (y, moved) = saturate_argument(h, y)?;
    match invert(h, y, measured) {
        Some(v) => Some((v, moved)),
        // At the edge of the range the inverse itself can round out of it (`exp` of
        // `ln f64::MAX`): the largest finite value of that sign.
        None => Some((if y < 0.0 { f64::MIN } else { f64::MAX }, true)),
    }
}

/// The value of `h`'s range nearest `y` ([`invert_saturating`]'s argument), and whether `y` had
/// to be moved there; `None` for a `y` that is not finite.
pub fn saturate_argument(h: Inverse, y: f64) -> Option<(f64, bool)> {
    use core::f64::consts::FRAC_PI_2;
    if !y.is_finite() {
        return None;
    }
    let clamp = |lo: f64, hi: f64| {
        if y < lo {
            (lo, true)
        } else if y > hi {
            (hi, true)
        } else {
            (y, false)
        }
    };
    Some(match h {
        Inverse::Sin => clamp(-1.0, 1.0),
        Inverse::Asin => clamp(-FRAC_PI_2, FRAC_PI_2),
        Inverse::Atan => {
            let top = FRAC_PI_2 * (1.0 - f64::EPSILON);
            clamp(-top, top)
        }
        Inverse::Tanh => {
            let top = 1.0 - 0.5 * f64::EPSILON;
            clamp(-top, top)
        }
        Inverse::Exp => clamp(f64::MIN_POSITIVE, f64::MAX),
        Inverse::Ln => clamp(f64::MIN, f64::MAX.ln()),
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
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct History {
    values: [f64; 2],
    len: u8,
}

impl History {
    /// An empty history.
    pub const fn new() -> Self {
        History {
            values: [0.0; 2],
            len: 0,
        }
    }

    /// The most recent value, if any.
    #[inline]
    pub fn last(&self) -> Option<f64> {
        (self.len > 0).then_some(self.values[0])
    }

    /// Records `z̄_ez,n` once the step has succeeded.
    #[inline]
    pub fn push(&mut self, value: f64) {
        self.values[1] = self.values[0];
        self.values[0] = value;
        self.len = (self.len + 1).min(2);
    }

    /// Forgets every value.
    #[inline]
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// `z̄_ez,n+1` from `z̄_ez,n = now` and the stored past values, eq. (30).
    #[inline]
    pub fn extrapolate(&self, now: f64, order: Extrapolation, angle: bool) -> f64 {
        let diff = |a: f64, b: f64| if angle { wrap_pi(a - b) } else { a - b };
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
                    now + d1 + (d1 - d0) / 2.0
                }
            }
        }
    }
}

/// Checks a discrete-time LABC gain: `0 ≤ k < 1` (paper §4 step (4); `k = 0` is deadbeat).
///
/// # Errors
/// [`DesignError::GainOutOfRange`] for `k < 0`, `k ≥ 1` or NaN.
pub fn check_gain(state: &'static str, value: f64) -> Result<f64, DesignError> {
    if (0.0..1.0).contains(&value) {
        Ok(value)
    } else {
        Err(DesignError::GainOutOfRange { state, value })
    }
}

/// Checks a continuous-time LABC gain: finite and positive (paper §3: `k > 0`).
///
/// # Errors
/// [`DesignError::GainOutOfRange`] otherwise.
pub fn check_continuous_gain(state: &'static str, value: f64) -> Result<f64, DesignError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(DesignError::GainOutOfRange { state, value })
    }
}

/// The backward-difference rate `(now − previous) / T` of a decided reference (wrapped for
/// angles), 0 without a previous value (paper Remark 1).
#[inline]
pub fn backward_rate(now: f64, previous: Option<f64>, period: f64, angle: bool) -> f64 {
    match previous {
        None => 0.0,
        Some(p) if angle => wrap_pi(now - p) / period,
        Some(p) => (now - p) / period,
    }
}

/// Checks a model parameter: finite.
///
/// # Errors
/// [`DesignError::NonFiniteParameter`] otherwise.
pub fn check_parameter(name: &'static str, value: f64) -> Result<f64, DesignError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(DesignError::NonFiniteParameter { name, value })
    }
}

/// Checks an integral gain against its state's gain `k` and the period: the error poles, the
/// roots of `z² − (1 + k − K_I T) z + k` (paper eq. (37)), lie inside the unit circle (Jury:
/// `0 < K_I T < 2 (1 + k)`), or `K_I = 0` (no integral action).
///
/// # Errors
/// [`DesignError::UnstableIntegral`] otherwise (NaN included).
pub fn check_integral(
    state: &'static str,
    gain: f64,
    integral: f64,
    period: f64,
) -> Result<f64, DesignError> {
    // The order-1 case of the Schur–Cohn check, with the order-1 error.
    match check_integral_orders(state, gain, &[integral], period) {
        Ok(()) => Ok(integral),
        Err(_) => Err(DesignError::UnstableIntegral {
            state,
            gain,
            integral,
        }),
    }
}

/// Whether every root of the real polynomial `c[0] zⁿ + c[1] zⁿ⁻¹ + … + c[n]` (`c[0] ≠ 0`,
/// `n ≤ 7`) lies strictly inside the unit circle, by the Schur–Cohn recursion: with
/// `a = c[n] / c[0]`, the polynomial is stable iff `|a| < 1` and the degree-`n − 1` polynomial
/// `c[i] − a c[n − i]` is. NaN coefficients are unstable, and so (not a polynomial it takes) is
/// an empty slice or a degree above 7.
pub fn schur_stable(c: &[f64]) -> bool {
    if c.is_empty() || c.len() > 8 {
        return false;
    }
    let mut p = [0.0; 8];
    p[..c.len()].copy_from_slice(c);
    let mut n = c.len() - 1;
    while n > 0 {
        if !(p[0] != 0.0 && p[..=n].iter().all(|v| v.is_finite())) {
            return false;
        }
        let a = p[n] / p[0];
        if a.abs() >= 1.0 || a.is_nan() {
            return false;
        }
        let mut q = [0.0; 8];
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
pub fn integral_polynomial(gain: f64, ki: &[f64], period: f64) -> [f64; 5] {
    let q = ki.len();
    if !(1..=3).contains(&q) {
        return [0.0; 5];
    }
    // (z − 1)^m, highest first, padded to length 5.
    let binom = |m: usize| -> [f64; 5] {
        let mut c = [0.0; 5];
        c[0] = 1.0;
        for _ in 0..m {
            for i in (1..5).rev() {
                c[i] -= c[i - 1];
            }
        }
        c
    };
    let mut p = [0.0; 5];
    let zq = binom(q); // (z − 1)^q: degree q, coefficients c[0..=q]
    for i in 0..=q {
        p[i] += zq[i]; // z (z − 1)^q: degree q + 1
        p[i + 1] -= gain * zq[i];
    }
    let mut t = 1.0;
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
pub fn check_integral_orders(
    state: &'static str,
    gain: f64,
    ki: &[f64],
    period: f64,
) -> Result<(), DesignError> {
    let order = ki.iter().rposition(|&k| k != 0.0).map_or(0, |i| i + 1);
    if order == 0 {
        return Ok(());
    }
    let p = integral_polynomial(gain, &ki[..order], period);
    if schur_stable(&p[..order + 2]) {
        Ok(())
    } else {
        let mut padded = [0.0; 3];
        padded[..ki.len().min(3)].copy_from_slice(&ki[..ki.len().min(3)]);
        Err(DesignError::UnstableIntegrals {
            state,
            gain,
            ki: padded,
            order: ki.len(),
        })
    }
}

/// One step of the integrator of order `j ≥ 2`: `U^(j)_n+1 = U^(j)_n + T U^(j−1)_n`, frozen
/// while `|e_n| > window` (as the first order, [`integrate`]), and clamped to `±limit`.
#[inline]
pub fn integrate_higher(
    previous: f64,
    lower: f64,
    error: f64,
    period: f64,
    window: f64,
    limit: f64,
) -> f64 {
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
pub fn back_calculate(u: f64, c: f64) -> f64 {
    if u > 0.0 && c < 0.0 {
        (u + c).max(0.0)
    } else if u < 0.0 && c > 0.0 {
        (u + c).min(0.0)
    } else {
        u
    }
}

/// Checks a back-calculation gain: `0 ≤ β ≤ 1` (0 is off).
///
/// # Errors
/// [`DesignError::InvalidAntiWindup`] otherwise (NaN included).
pub fn check_back_calculation(value: f64) -> Result<f64, DesignError> {
    if (0.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(DesignError::InvalidAntiWindup {
            name: "back_calculation",
            value,
        })
    }
}

/// Checks an anti-windup setting: positive (infinity allowed: no limit).
///
/// # Errors
/// [`DesignError::InvalidAntiWindup`] otherwise.
pub fn check_anti_windup(name: &'static str, value: f64) -> Result<f64, DesignError> {
    if value > 0.0 {
        Ok(value)
    } else {
        Err(DesignError::InvalidAntiWindup { name, value })
    }
}

/// One step of an integrator with anti-windup, paper eq. (37): `U_n+1 = U_n + T e_n`, frozen
/// (conditional integration) while `|e_n| > window`, and clamped to `±limit`.
#[inline]
pub fn integrate(previous: f64, error: f64, period: f64, window: f64, limit: f64) -> f64 {
    integrate_higher(previous, error, error, period, window, limit)
}

/// Checks a sampling period: finite and positive.
///
/// # Errors
/// [`DesignError::InvalidPeriod`] otherwise.
pub fn check_period(period: f64) -> Result<f64, DesignError> {
    if period.is_finite() && period > 0.0 {
        Ok(period)
    } else {
        Err(DesignError::InvalidPeriod(period))
    }
}

/// Relative size below which a pivot of the bounded search's Cholesky factorisation is a
/// direction `A` does not see.
pub const PIVOT_TOLERANCE: f64 = 1e-12;
/// Relative tolerance of the bounded search's KKT check on the gradient.
pub const KKT_TOLERANCE: f64 = 1e-9;
/// Relative slack of the bounded search's KKT check on a free unknown's bounds.
pub const BOUND_SLACK: f64 = 1e-12;

/// `H = AᵀA` and `c = Aᵀb` of `a` (`b.len() × N`, by rows).
#[inline]
pub fn normal_equations<const N: usize>(a: &[f64], b: &[f64]) -> ([[f64; N]; N], [f64; N]) {
    let m = N;
    let mut h = [[0.0; N]; N];
    let mut c = [0.0; N];
    for r in 0..b.len() {
        let row = &a[r * m..(r + 1) * m];
        for i in 0..m {
            c[i] += row[i] * b[r];
            for j in 0..m {
                h[i][j] += row[i] * row[j];
            }
        }
    }
    (h, c)
}

/// The active-set search of `solve_box_from` on the normal equations `H u = c`.
pub fn solve_box_normal<const N: usize>(
    h: &[[f64; N]; N],
    c: &[f64; N],
    lower: &[f64],
    upper: &[f64],
    guess: Option<&[f64]>,
) -> [f64; N] {
    let m = N;
    // |H_ij| ≤ max H_ii (H is positive semidefinite): the diagonal and c give the scale.
    let mut scale = f64::MIN_POSITIVE;
    for i in 0..m {
        scale = scale.max(h[i][i]).max(c[i].abs());
    }
    // The unconstrained solution, clipped: its active bounds are the first guess.
    let u0 = match guess {
        Some(g) => {
            let mut u = [0.0; N];
            u.copy_from_slice(g);
            u
        }
        None => reduced_solve(h, c, &[Bound::Free; N], lower, upper, scale),
    };
    let mut first = [Bound::Free; N];
    for i in 0..m {
        first[i] = if u0[i] < lower[i] {
            Bound::Lower
        } else if u0[i] > upper[i] {
            Bound::Upper
        } else {
            Bound::Free
        };
    }
    if let Some(u) = kkt_point(h, c, &first, lower, upper, scale) {
        return u;
    }
    // Every other assignment, fewest active bounds first.
    let total = 3usize.pow(m as u32);
    for active in 0..=m {
        for code in 0..total {
            let mut set = [Bound::Free; N];
            let mut k = code;
            let mut n_active = 0;
            for s in set.iter_mut().take(m) {
                *s = match k % 3 {
                    0 => Bound::Free,
                    1 => Bound::Lower,
                    _ => Bound::Upper,
                };
                n_active += usize::from(*s != Bound::Free);
                k /= 3;
            }
            if n_active != active || set == first {
                continue;
            }
            if let Some(u) = kkt_point(h, c, &set, lower, upper, scale) {
                return u;
            }
        }
    }
    // Unreachable for a convex problem with finite data (some assignment is the optimum's);
    // rounding at the tolerances could still miss it: the best feasible candidate is the clip.
    let mut u = [0.0; N];
    for i in 0..m {
        u[i] = u0[i].clamp(lower[i], upper[i]);
    }
    u
}

/// The most unknowns `bounded_block_slices` takes (the generated blocks' limit).
pub const MAX_BLOCK_UNKNOWNS: usize = 6;

/// A decided block's solution kept within bounds on its unknowns (the controller's reference
/// bounds on the sacrificed references it decides, `±∞` for inputs): `z` is the block's
/// unconstrained least-squares solution of `A z = b` (`a` by rows). Where `z` is within
/// `[lower, upper]` it is returned as it is; else the result is the exact solution of
/// `min ‖A z − b‖²` over the box, by the active-set search of `solve_box` (at most `3^C`
/// sets). Clamping each unknown gives the same for one unknown or orthogonal columns, and a
/// worse fit where the columns are coupled. Data that is not finite gives the clamp (the
/// step's finiteness check then reports it). Allocation-free; for generated code.
///
/// # Panics
/// When `C` exceeds [`MAX_BLOCK_UNKNOWNS`] (generated code never asks for more).
pub fn bounded_block<const R: usize, const C: usize>(
    a: &[[f64; C]; R],
    b: &[f64; R],
    z: [f64; C],
    lower: &[f64; C],
    upper: &[f64; C],
) -> [f64; C] {
    const {
        assert!(
            C <= MAX_BLOCK_UNKNOWNS,
            "a block of more unknowns than generated code has"
        )
    };
    bounded_block_n(a.as_flattened(), b, z, lower, upper)
}

/// [`bounded_block`] on `a` by rows as one slice (`b.len() × C`).
pub fn bounded_block_n<const C: usize>(
    a: &[f64],
    b: &[f64],
    z: [f64; C],
    lower: &[f64],
    upper: &[f64],
) -> [f64; C] {
    if (0..C).all(|i| z[i] >= lower[i] && z[i] <= upper[i]) {
        return z;
    }
    let finite = a.iter().chain(b).chain(&z).all(|v| v.is_finite());
    if C == 1 || !finite {
        let mut out = z;
        for i in 0..C {
            out[i] = if z[i] < lower[i] {
                lower[i]
            } else if z[i] > upper[i] {
                upper[i]
            } else {
                z[i]
            };
        }
        return out;
    }
    let (h, c) = normal_equations::<C>(a, b);
    solve_box_normal(&h, &c, lower, upper, Some(&z))
}

/// Where the bounded search puts an unknown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bound {
    /// Between its bounds.
    Free,
    /// At its lower bound.
    Lower,
    /// At its upper bound.
    Upper,
}

/// The inputs fixed at their bounds by `set`, the free ones solving their normal equations
/// `H_FF u_F = c_F − H_FB u_B`.
#[inline]
pub fn reduced_solve<const N: usize>(
    h: &[[f64; N]; N],
    c: &[f64; N],
    set: &[Bound; N],
    lower: &[f64],
    upper: &[f64],
    scale: f64,
) -> [f64; N] {
    let m = N;
    let mut u = [0.0; N];
    for i in 0..m {
        u[i] = match set[i] {
            Bound::Lower => lower[i],
            Bound::Upper => upper[i],
            Bound::Free => 0.0,
        };
    }
    // The free block and its right-hand side.
    let mut idx = [0usize; N];
    let mut nf = 0;
    for i in 0..m {
        if set[i] == Bound::Free {
            idx[nf] = i;
            nf += 1;
        }
    }
    let mut k = [[0.0; N]; N];
    let mut r = [0.0; N];
    for p in 0..nf {
        let i = idx[p];
        let mut rhs = c[i];
        for j in 0..m {
            if set[j] != Bound::Free {
                rhs -= h[i][j] * u[j];
            }
        }
        r[p] = rhs;
        for q in 0..nf {
            k[p][q] = h[i][idx[q]];
        }
    }
    // Cholesky K = L Lᵀ, leaving out pivots A does not see (they keep their input at 0).
    let tol = PIVOT_TOLERANCE * scale;
    let mut l = [[0.0; N]; N];
    let mut kept = [false; N];
    for p in 0..nf {
        let mut d = k[p][p];
        for s in 0..p {
            d -= l[p][s] * l[p][s];
        }
        if d > tol {
            kept[p] = true;
            let root = d.sqrt();
            l[p][p] = root;
            for q in p + 1..nf {
                let mut v = k[q][p];
                for s in 0..p {
                    v -= l[q][s] * l[p][s];
                }
                l[q][p] = v / root;
            }
        }
    }
    // L y = r, Lᵀ x = y over the kept pivots.
    let mut y = [0.0; N];
    for p in 0..nf {
        if kept[p] {
            let mut v = r[p];
            for s in 0..p {
                v -= l[p][s] * y[s];
            }
            y[p] = v / l[p][p];
        }
    }
    let mut x = [0.0; N];
    for p in (0..nf).rev() {
        if kept[p] {
            let mut v = y[p];
            for s in p + 1..nf {
                v -= l[s][p] * x[s];
            }
            x[p] = v / l[p][p];
        }
    }
    for p in 0..nf {
        u[idx[p]] = x[p];
    }
    u
}

/// The candidate of an active set when it satisfies the KKT conditions (to a tolerance relative
/// to the data's scale).
#[inline]
pub fn kkt_point<const N: usize>(
    h: &[[f64; N]; N],
    c: &[f64; N],
    set: &[Bound; N],
    lower: &[f64],
    upper: &[f64],
    scale: f64,
) -> Option<[f64; N]> {
    let m = N;
    for i in 0..m {
        if (set[i] == Bound::Lower && !lower[i].is_finite())
            || (set[i] == Bound::Upper && !upper[i].is_finite())
        {
            return None;
        }
    }
    let u = reduced_solve(h, c, set, lower, upper, scale);
    let size = u[..m].iter().fold(1.0f64, |s, v| s.max(v.abs()));
    let tol = KKT_TOLERANCE * scale * size;
    for i in 0..m {
        let mut g = -c[i];
        for j in 0..m {
            g += h[i][j] * u[j];
        }
        let ok = match set[i] {
            Bound::Free => {
                u[i] >= lower[i] - BOUND_SLACK * size
                    && u[i] <= upper[i] + BOUND_SLACK * size
                    && g.abs() <= tol
            }
            Bound::Lower => g >= -tol,
            Bound::Upper => g <= tol,
        };
        if !ok {
            return None;
        }
    }
    let mut out = u;
    for i in 0..m {
        out[i] = out[i].clamp(lower[i], upper[i]);
    }
    Some(out)
}

/// Relative rank tolerance of [`least_squares`]: singular values below it times the largest
/// are treated as zero.
pub const LEAST_SQUARES_RANK_TOLERANCE: f64 = 1e-10;

/// Relative residual tolerance of [`levenberg_marquardt`].
pub const SOLVE_TOLERANCE: f64 = 1e-12;

/// The minimum-norm least-squares solution `z = A⁺ b` by a one-sided Jacobi SVD of `A`
/// (columns rotated until orthogonal, `A V = U Σ`), singular values below
/// [`LEAST_SQUARES_RANK_TOLERANCE`] times the largest treated as zero. `None` when an entry is
/// not finite or `A` is zero.
pub fn least_squares<const R: usize, const C: usize>(
    a: [[f64; C]; R],
    b: [f64; R],
) -> Option<[f64; C]> {
    if a.iter().flatten().chain(b.iter()).any(|v| !v.is_finite()) {
        return None;
    }
    let mut w = a;
    let mut v = [[0.0; C]; C];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _sweep in 0..60 {
        let mut rotated = false;
        for p in 0..C {
            for q in p + 1..C {
                let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
                for row in &w {
                    alpha += row[p] * row[p];
                    beta += row[q] * row[q];
                    gamma += row[p] * row[q];
                }
                if gamma == 0.0 || gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let t = if zeta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                for row in w.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
                for row in v.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
            }
        }
        if !rotated {
            break;
        }
    }
    // Column j of W is σ_j u_j: z = Σ_j v_j (w_jᵀ b) / σ_j² over the kept σ_j.
    let mut sigma2 = [0.0; C];
    for (j, s) in sigma2.iter_mut().enumerate() {
        *s = w.iter().map(|row| row[j] * row[j]).sum();
    }
    let largest = sigma2.iter().fold(0.0f64, |m, s| m.max(*s));
    if largest <= 0.0 {
        return None;
    }
    let cut = LEAST_SQUARES_RANK_TOLERANCE * LEAST_SQUARES_RANK_TOLERANCE * largest;
    let mut z = [0.0; C];
    for j in 0..C {
        if sigma2[j] <= cut {
            continue;
        }
        let mut wb = 0.0;
        for (row, bi) in w.iter().zip(b.iter()) {
            wb += row[j] * bi;
        }
        let scale = wb / sigma2[j];
        for (zi, vrow) in z.iter_mut().zip(v.iter()) {
            *zi += vrow[j] * scale;
        }
    }
    z.iter().all(|x| x.is_finite()).then_some(z)
}

/// Iteration limits and tolerances of [`levenberg_marquardt`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveOptions {
    /// At most this many Jacobian evaluations.
    pub max_iterations: usize,
    /// Converged when `max |r_i| ≤ tolerance · (1 + max |r_i(z0)|)`.
    pub tolerance: f64,
}

impl SolveOptions {
    /// 60 iterations, relative tolerance [`SOLVE_TOLERANCE`].
    pub const DEFAULT: SolveOptions = SolveOptions {
        max_iterations: 60,
        tolerance: SOLVE_TOLERANCE,
    };
}

/// Why the iteration stopped without a solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SolveFailure {
    /// The iteration limit was reached; the smallest residual found.
    NoConvergence {
        /// `max |r_i|` at the best point found.
        residual: f64,
    },
    /// A residual or Jacobian entry was not finite.
    NonFinite,
}

fn max_abs<const N: usize>(r: &[f64; N]) -> f64 {
    r.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// `x` solving `a x = b` by Gaussian elimination with partial pivoting; `None` when singular.
fn solve_linear<const N: usize>(mut a: [[f64; N]; N], mut b: [f64; N]) -> Option<[f64; N]> {
    for k in 0..N {
        let mut p = k;
        for i in k + 1..N {
            if a[i][k].abs() > a[p][k].abs() {
                p = i;
            }
        }
        if a[p][k] == 0.0 || !a[p][k].is_finite() {
            return None;
        }
        a.swap(k, p);
        b.swap(k, p);
        for i in k + 1..N {
            let f = a[i][k] / a[k][k];
            for j in k..N {
                a[i][j] -= f * a[k][j];
            }
            b[i] -= f * b[k];
        }
    }
    let mut x = [0.0; N];
    for k in (0..N).rev() {
        let mut s = b[k];
        for j in k + 1..N {
            s -= a[k][j] * x[j];
        }
        x[k] = s / a[k][k];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The point a [`levenberg_marquardt_best`] iteration ended at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solved<const N: usize> {
    /// The point with the smallest residual found.
    pub z: [f64; N],
    /// Whether `z` meets the tolerance; otherwise it is the least-squares best reached.
    pub converged: bool,
    /// `max |r_i|` at `z`.
    pub residual: f64,
}

/// Solves `r(z) = 0` for `N` unknowns from `z0`; `f` returns the residuals and the Jacobian
/// `J[i][j] = ∂r_i/∂z_j`. See [`levenberg_marquardt_best`].
///
/// # Errors
/// [`SolveFailure`] when the tolerance is not met within the iteration limit or a value is not
/// finite.
pub fn levenberg_marquardt<const N: usize>(
    z0: [f64; N],
    f: impl Fn(&[f64; N]) -> ([f64; N], [[f64; N]; N]),
    opts: SolveOptions,
) -> Result<[f64; N], SolveFailure> {
    let s = levenberg_marquardt_best(z0, f, opts)?;
    if s.converged {
        Ok(s.z)
    } else {
        Err(SolveFailure::NoConvergence {
            residual: s.residual,
        })
    }
}

/// Newton steps [`levenberg_marquardt_best`] takes past its tolerance while they still reduce
/// the residual: the tolerance is relative to the residual at the start, and a far start would
/// otherwise leave an answer accurate only to that.
pub const POLISH: usize = 2;

/// The relative size of the nudge [`levenberg_marquardt_best`] takes off a point where the
/// residuals' gradient vanishes although they do not.
pub const NUDGE: f64 = 0.1;

/// Each iteration solves `(JᵀJ + λ s I) δ = −Jᵀ r` (`s` the largest diagonal entry of `JᵀJ`,
/// floored), accepts the step when the residual shrinks (then `λ /= 3`) and otherwise raises `λ`
/// fourfold; a square nonsingular `J` makes it Newton's method near the solution, a
/// rank-deficient one takes the minimum-norm step. Where the tolerance is not
/// met, the point of smallest residual reached is returned with `converged` false (the
/// least-squares best). A point no damped step leaves short of the tolerance (where the
/// gradient `Jᵀ r` vanishes although `r` does not) is left by nudging one unknown at a time by
/// `±NUDGE (1 + |z_k|)` to the first point of smaller residual.
///
/// # Errors
/// [`SolveFailure::NonFinite`] when a value at `z0` is not finite.
pub fn levenberg_marquardt_best<const N: usize>(
    z0: [f64; N],
    f: impl Fn(&[f64; N]) -> ([f64; N], [[f64; N]; N]),
    opts: SolveOptions,
) -> Result<Solved<N>, SolveFailure> {
    let finite = |r: &[f64; N], j: &[[f64; N]; N]| {
        r.iter().all(|v| v.is_finite()) && j.iter().flatten().all(|v| v.is_finite())
    };
    let mut z = z0;
    let (mut r, mut j) = f(&z);
    if !finite(&r, &j) {
        return Err(SolveFailure::NonFinite);
    }
    let tol = opts.tolerance * (1.0 + max_abs(&r));
    let mut lambda = 1e-3;
    // Past the tolerance (which is relative to the start's residual, so loose after a far
    // start), up to POLISH more steps, one trial each, while they still reduce the residual.
    let mut polished = 0;
    for _ in 0..opts.max_iterations {
        let met = max_abs(&r) <= tol;
        if met {
            if polished == POLISH || max_abs(&r) == 0.0 {
                break;
            }
            polished += 1;
        }
        let mut jtj = [[0.0; N]; N];
        let mut g = [0.0; N];
        for (row, ri) in j.iter().zip(r.iter()) {
            for a in 0..N {
                g[a] += row[a] * ri;
                for b in 0..N {
                    jtj[a][b] += row[a] * row[b];
                }
            }
        }
        // One damping for every unknown, relative to the largest curvature: the step is the
        // smallest one in the Euclidean norm.
        let mut scale = 1e-12;
        for (k, row) in jtj.iter().enumerate() {
            if row[k] > scale {
                scale = row[k];
            }
        }
        let mut accepted = false;
        for _ in 0..if met { 1 } else { 8 } {
            let mut a = jtj;
            for k in 0..N {
                a[k][k] += lambda * scale;
            }
            let mut rhs = g;
            for v in rhs.iter_mut() {
                *v = -*v;
            }
            let Some(delta) = solve_linear(a, rhs) else {
                lambda *= 4.0;
                continue;
            };
            let mut trial = z;
            for (t, d) in trial.iter_mut().zip(delta.iter()) {
                *t += d;
            }
            let (rt, jt) = f(&trial);
            if finite(&rt, &jt) && max_abs(&rt) < max_abs(&r) {
                z = trial;
                r = rt;
                j = jt;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                break;
            }
            lambda *= 4.0;
        }
        // No damped step reduces the residual short of the tolerance (the residuals' gradient
        // vanishes although they do not, or the largest residual's does): each unknown in turn
        // is nudged by ±NUDGE (1 + |z_k|), and the iteration goes on from the first point with
        // a smaller residual.
        if !accepted && !met {
            'nudge: for k in 0..N {
                for sign in [1.0, -1.0] {
                    let mut trial = z;
                    trial[k] += sign * NUDGE * (1.0 + z[k].abs());
                    let (rt, jt) = f(&trial);
                    if finite(&rt, &jt) && max_abs(&rt) < max_abs(&r) {
                        z = trial;
                        r = rt;
                        j = jt;
                        lambda = 1e-3;
                        accepted = true;
                        break 'nudge;
                    }
                }
            }
        }
        if !accepted {
            break;
        }
    }
    Ok(Solved {
        z,
        converged: max_abs(&r) <= tol,
        residual: max_abs(&r),
    })
}
