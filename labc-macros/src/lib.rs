//! The `labc_model!` procedural macro: a thin shim over `labc-codegen`, where the derivation
//! lives.

#![forbid(unsafe_code)]

use proc_macro::TokenStream;

/// Declares an affine-in-control plant `ẋ = f(x) + g(x) u` and, when `tracked`/`sacrificed` are
/// given, derives its LABC tracking controller at compile time.
///
/// # Syntax
///
/// ```text
/// labc_model! {
///     /// Doc comments and attributes go on the generated model struct.
///     pub struct Name;                 // any visibility
///     params { a, b }                  // optional: f64 fields of `Name`
///     states { x, y, theta }           // at least one
///     inputs { v, w }                  // at least one
///     dynamics {                       // one row per state
///         der(x) = v * cos(theta);
///         der(y) = v * sin(theta);
///         der(theta) = w;
///     }
///     tracked { x, y }                 // optional: the controller design (at most one per input)
///     sacrificed { theta }             // the states whose references may be decided
///     discretization = euler;          // optional: euler (19) | trapezoidal (31) |
///                                      //   exact (38) | continuous (9)
///     integral = 0;                    // optional: integral action on the tracked states, 0 to 3
///     internal { }                     // optional: sacrificed-like states never decided
///     decided { }                      // optional: sacrificed states to decide regardless
///     limits { v = 0.75, w = 1.745 }   // optional: actuator limits |u| ≤ value by input
///     extrapolation = zero;            // optional, euler only: zero | first | second (30) |
///                                      //   quadratic
///     least_squares = reference;       // optional: reference (28) | measured (13)
///     solve = closed_form;             // optional: closed_form (numeric where none) | numeric
///     no_solution = best;              // optional: a numeric block without an exact solution
///                                      //   takes its least-squares best, flagged | error
///     present_input = measured;        // optional, trapezoidal only: measured | command
///     reference_rates = backward;      // optional, continuous only: backward (Remark 1) |
///                                      //   analytic (the chain rule)
///     cascade = per_step;              // optional, euler only: per_step (the paper's) |
///                                      //   predictive (lead-shifted levels)
///     crate = ::labc;                  // optional: the path of the labc runtime, for crates
///                                      // that reach it under another name (e.g. `::labc_core`)
/// }
/// ```
///
/// Sections may come in any order after the struct; `discretization` defaults to `euler`,
/// `extrapolation` to `zero`. Without `tracked`/`sacrificed` only the plant is declared. Names are
/// identifiers that are not Rust keywords (`type`, `fn`, `self`, … are rejected) and not raw
/// identifiers; they become fields and string constants of the generated code, never its local
/// variables, so any other name is safe. The model's own name cannot be a primitive type (`f64`,
/// `bool`, …), a prelude name the generated code uses (`Option`, `Vec`, …) or `labc_rt`.
///
/// Expressions: f64 literals, names, `+ - * /`, unary minus, `^` with an integer exponent (binding
/// tighter than `*`), and `sin cos tan asin acos atan atan2 sqrt exp ln abs tanh sinh cosh`. Each
/// row must be affine in the inputs; the macro splits it into `f + g u` and rejects anything else
/// with an error on the offending term. An expression nests at most 256 deep (parentheses,
/// calls, signs, or a chain of about 256 products or quotients); a deeper one is an error at the
/// token that crosses the limit. A sum of 64 terms or more is built as a balanced tree, so a row
/// of 10,000 terms derives and its code stays shallow.
///
/// # What is generated
///
/// - `Name` (parameters as `pub` fields) with `drift`, `input_matrix`, `derivative`, the constants
///   `NX`, `NU`, `STATE_NAMES`, `INPUT_NAMES`, `INPUT_LIMITS` (from `limits { … }`, `∞` where
///   none), `PARAM_NAMES`, and `labc::Model`. The controller's `constrained(fallback)` keeps its
///   command within `INPUT_LIMITS` by the constrained least-squares step.
/// - With a design, `NameGains` (one gain per tracked state and per decided sacrificed state) and
///   `NameController`, whose `new` validates gains (`0 ≤ k < 1`; any `k > 0` in continuous time), parameters and period, and
///   whose allocation-free `step(x_n, z_ref,n, z_ref,n+1)` (`z_ref,n+1` replaced by the rates in
///   continuous time) returns the command or a `StepError`
///   (never a non-finite command). It implements `labc::Controller`; its rustdoc shows the
///   derivation, statement by statement.
///
/// # How the controller is derived
///
/// The rows are discretised (Euler, paper eq. (19)) and each asks the next value
/// `z_des,n+1 = z_ref,n+1 − k (z_ref,n − z_n)` (eq. (21)), so every row reads `A u = b`. Level 1 is
/// the tracked rows; each next level is the rows of the sacrificed states just decided, aimed at
/// their decided references (extrapolated to `n + 1` by eq. (30)). In a level, every undetermined
/// input of its rows is an unknown; sacrificed states become unknowns only as far as the inputs
/// alone cannot give a square, structurally nonsingular system, preferring those whose own row
/// reaches an input in the fewest levels (then declaration order). A row without an input decides
/// references of the sacrificed states in it (cascades may be uneven). A sacrificed state no level
/// needs, and every state listed in `internal { … }`, is internal dynamics: its measured value is
/// used. Where several structures are possible (a sacrificed state decided, or left as internal
/// dynamics, such as a ship's sway decidable only through a pivot `−m11 u / m22` that vanishes at
/// rest), each is stepped from the zero state, from rest away from the origin and from 20 random
/// states, and the one that fails least is taken; `decided { … }` keeps states decided regardless
/// (`labc derive` lists the structures considered). Inputs that reach the tracked rows only in
/// fixed combinations (a drive commanded by its wheel speeds, whose rows see `r (wl + wr) / 2`)
/// are derived in those combinations and their orthogonal complements, and the command mapped
/// back; a combination no row reaches is set to zero (the minimum-norm choice). A block whose
/// Jacobian is singular at every generic point is refused, with its rank. Within a level the rows
/// and unknowns are put in block-triangular order (a matching, then strongly connected
/// components). A block that decides an input uses measured values for every
/// other state (paper (18)); a block deciding only references uses the references decided before
/// it in the level. Each block is solved in closed form by a pattern:
///
/// - *linear in one unknown*: `a·s + d = b`, guarded for `a ≈ 0`;
/// - *linear system* (2×2, 3×3): `A(x) s + d = b` by Cramer's rule, the determinant guarded;
/// - *invertible scalar function*: `a·h(s) + d = b`, `h` among tan, atan, sin, asin, exp, ln, sinh,
///   tanh and odd powers of the unknown itself; where `(b − d) / a` leaves the range of `h` at run
///   time, the nearest value inside is taken (the row's least-squares best) and the step flagged
///   (`Controller::clamped`);
/// - *polar pair*: `c·s·M·[cos q; sin q] + d = b` with `M` constant orthogonal (signs, a swap, a
///   fixed rotation): `q = atan2` on the branch nearest the measured angle, eqs. (27)–(28);
/// - *rotation with a known offset*: `c·M·R(q)·[s + a; w] + d = b` with `w` known (the vessel's
///   sway): `s + a = √(|p|² − w²)`, the least-squares best `0` when `|p| < |w|`.
///
/// A pivot (a row's coefficient or a block's determinant, `|·| ≤ 1e-12`) that vanishes at run
/// time gives the unknowns' least-squares best instead of a failure: a sacrificed reference is
/// held where its state is measured, an input is 0, a singular square block takes `A⁺ b`, and the
/// step is flagged (`no_solution = error;` makes it a `StepError::Singular`).
///
/// Any other block is solved numerically (Levenberg–Marquardt on its symbolic Jacobian, sacrificed
/// unknowns started at their measured values, inputs at the previous solution; a point where no
/// damped step helps is left by nudging one unknown at a time). Where it finds no exact solution
/// it takes the least-squares best it reached and flags the step (`Controller::clamped`);
/// `no_solution = error;` makes that a `StepError::NoConvergence` instead. `solve = numeric;` solves every block numerically.
/// `least_squares = measured;` evaluates the polar pair's magnitude at the measured angle (paper
/// (13)) instead of the reference (28). A non-square level linear in its unknowns (an
/// over-actuated base) takes the minimum-norm least-squares solution `A⁺ b` (a fixed-size SVD,
/// singular values below 1e-10 of the largest treated as zero, at most 6 × 6). Structures this
/// version cannot derive (other non-square or structurally singular levels, blocks an unknown has
/// no effect on) are compile errors on the `der(…)` rows involved.
///
/// # Discretisations and integral action
///
/// - `euler`: as above. `trapezoidal`: each row's rate at `n + 1` is
///   `2 (z_des,n+1 − z_n) / T − (f(x_n) + g(x_n) u_n)` (paper (33)), a decided reference is
///   `z̄_ez,n+1` itself; `u_n` is the measured input where the plant measures it
///   (`step_measured`), else the previous command (`present_input = command;` always; the law
///   then has an undamped `(−1)^n` mode).
/// - `continuous`: each row's rate is `ż_ref + k (z_ref − z)` with any `k > 0` (paper (9),
///   (15)); `step`'s third argument is the references' rates. The decided references' rates come
///   by backward difference (Remark 1), or with `reference_rates = analytic;` by the chain rule
///   through the step from the references' rates and accelerations (a fourth argument), every
///   state moving at its row's design rate and the references' third derivatives taken as zero.
/// - `exact`: the zero-order-hold map (paper (38)). Rows driven by inputs and parameters alone
///   keep Euler's target, where it is exact; the unicycle pair `s cos q, s sin q` is the *chord
///   of an arc*: `q_ez,n+1 = q_n + 2α` (α the angle between heading and chord, in (−π/2, π/2]),
///   the turn rate from `q`'s row, then the speed by (44), or by the arc-consistent
///   `V = (Δ · e(θ + φ)) / T · φ / sin φ` (`φ = W T / 2`) where `|sin α| < 1e-2`. Any other row is a
///   compile error.
/// - `integral = q;` (1 to 3): each tracked row aims at `z_ref,n+1 − k e_n + Σ_j K_j U^(j)_n+1`
///   with `U^(1)_n+1 = U^(1)_n + T e_n` (paper (37)) and `U^(j)_n+1 = U^(j)_n + T U^(j−1)_n`.
///   `NameIntegralGains { ki, ki2, ki3, window, limit, back_calculation }` (fields up to the
///   order) is set by `set_integral`, which checks the error poles (Schur–Cohn); the anti-windup
///   freezes the integrals while `|e| > window`, clamps them to `±limit`, and `applied(u)` (or
///   `labc::Controller::applied`, which the harness calls with the command after the actuator
///   limits) unwinds each first-order integral by `β T g_z(x_n) (u − u_n) / K_I` toward zero.
///   Integral action in continuous time is not derived.
///
/// # Cascades
///
/// In the per-step design (the paper's) a state decided at level L reaches the tracked states
/// L − 1 samples later, so deep plants need gains near 1 and first-order extrapolation.
/// `cascade = predictive;` (Euler) derives the lead-shifted design instead: each level is aimed
/// at the sample its command can still reach, from remembered past decisions and a preview of
/// the references (`step`'s `reference_ahead`, `NameController::PREVIEW` samples beyond
/// `n + 1`). Integral action and rules other than Euler are refused for it.
///
/// Keys that have no effect with the chosen discretisation (`extrapolation` outside `euler`,
/// `present_input` outside `trapezoidal`, `reference_rates` in discrete time) are rejected.
///
/// The same derivation is available as text (`labc derive FILE.rs`) and as formatted source
/// (`labc_codegen::generate_source`).
#[proc_macro]
pub fn labc_model(input: TokenStream) -> TokenStream {
    labc_codegen::expand(proc_macro2::TokenStream::from(input)).into()
}
