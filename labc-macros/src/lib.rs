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
///     sacrificed { theta }             // every state not tracked
///     discretization = euler;          // optional, default euler (the only one derived so far)
///     integral = 0;                    // optional, integral action (only 0 so far)
///     extrapolation = zero;            // optional: zero | first | second, paper eq. (30)
///     crate = ::labc;                  // optional: the path of the labc runtime, for crates
///                                      // that reach it under another name (e.g. `::labc_core`)
/// }
/// ```
///
/// Sections may come in any order after the struct. Names are identifiers that are not Rust
/// keywords (`type`, `fn`, `self`, … are rejected) and not raw identifiers; they become fields and
/// string constants of the generated code, never its local variables, so any other name is safe.
///
/// Expressions: f64 literals, names, `+ - * /`, unary minus, `^` with an integer exponent (binding
/// tighter than `*`), and `sin cos tan asin acos atan atan2 sqrt exp ln abs tanh sinh cosh`. Each
/// row must be affine in the inputs; the macro splits it into `f + g u` and rejects anything else
/// with an error on the offending term.
///
/// # What is generated
///
/// - `Name` (parameters as `pub` fields) with `drift`, `input_matrix`, `derivative`, the constants
///   `NX`, `NU`, `STATE_NAMES`, `INPUT_NAMES`, `PARAM_NAMES`, and `labc::Model`.
/// - With a design, `NameGains` (one gain per tracked state and per decided sacrificed state) and
///   `NameController`, whose `new` validates gains (`0 ≤ k < 1`), parameters and period, and
///   whose allocation-free `step(x_n, z_ref,n, z_ref,n+1)` returns the command or a `StepError`
///   (never a non-finite command). It implements `labc::Controller`; its rustdoc shows the
///   derivation, statement by statement.
///
/// # How the controller is derived
///
/// The rows are discretised (Euler, paper eq. (19)) and each asks the next value
/// `z_des,n+1 = z_ref,n+1 − k (z_ref,n − z_n)` (eq. (21)), so every row reads `A u = b`. Level 1 is
/// the tracked rows: their unknowns are the inputs and the sacrificed states that appear in them.
/// Each next level is the rows of the sacrificed states just decided, aimed at their decided
/// references (extrapolated to `n + 1` by eq. (30)). Within a level the rows and unknowns are put in
/// block-triangular order (a matching, then strongly connected components), and each block is
/// solved in closed form by a pattern: *linear in one unknown* (`a·s + d = b`, guarded for
/// `a ≈ 0`) or *polar pair* (`c·s·cos q + d1 = b1`, `c·s·sin q + d2 = b2`: `q = atan2`, on the
/// branch nearest the measured angle, eqs. (27)–(28)). A sacrificed state no level decides is
/// internal dynamics (its measured value is used). Structures this version cannot derive yet
/// (cascaded input-free rows at level ≥ 2, non-square or structurally singular levels, blocks no
/// pattern matches) are compile errors on the `der(…)` rows involved.
///
/// The same derivation is available as text (`labc derive FILE.rs`) and as formatted source
/// (`labc_codegen::generate_source`).
#[proc_macro]
pub fn labc_model(input: TokenStream) -> TokenStream {
    labc_codegen::expand(proc_macro2::TokenStream::from(input)).into()
}
