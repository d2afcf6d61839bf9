//! The C renderer (`labc emit --lang c`): the same lowered controller program as the macro's, as a
//! C99 header and source file with no dependency but `<math.h>`, `<stdint.h>`, `<stdbool.h>` and
//! `<stddef.h>`.
//!
//! The files hold the model's functions (drift, input matrix, derivative), the controller's
//! memory as a struct, its constructor (`<model>_init`, which checks gains, parameters and the
//! period as the Rust constructor does) and its step, one C statement group per statement of the
//! program, in the program's order. The runtime the step calls ([`RUNTIME`]) is written into the
//! source file as `static inline` functions, so several controllers link into one program. No
//! allocation, no recursion, no variable-length array, no mutable global, and every loop bound is
//! a constant. With [`Float::F32`] every value, literal and maths function is `float`.
//!
//! Numeric blocks (least squares, Levenberg–Marquardt) and bounded blocks are not rendered yet:
//! such a design is refused with a message naming the block.

use crate::emit::local_ident;
use crate::expr::{Arena, Func, Node, NodeId, VarId};
use crate::lower::{Local, Program, StmtKind};
use crate::model::{Model, NoSolution};
use crate::standalone::{EmitError, Float};
use crate::Derived;
use std::collections::{HashMap, HashSet};

use std::fmt::Write as _;

mod step;

/// The runtime the generated step calls, in C over `labc_real` (the file's number type), `LABC_LIT`
/// (a literal of that type) and `LABC_M` (a `<math.h>` function of that type).
pub const RUNTIME: &str = include_str!("runtime.c");

/// A controller rendered as C: the header and the source file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CFiles {
    /// The model's name.
    pub model: String,
    /// The prefix of every name the files declare (the model's name in snake case).
    pub prefix: String,
    /// The header's text.
    pub header: String,
    /// The source file's text; it includes the header by the name it was given.
    pub source: String,
}

/// C keywords and the names `<math.h>` and the other headers may declare, which a model's
/// parameter, state or input may not be named in C.
const RESERVED: &[&str] = &[
    "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else",
    "enum", "extern", "float", "for", "goto", "if", "inline", "int", "long", "register",
    "restrict", "return", "short", "signed", "sizeof", "static", "struct", "switch", "typedef",
    "union", "unsigned", "void", "volatile", "while", "bool", "true", "false", "errno", "NAN",
    "INFINITY",
];

/// Renders a derived model and its controller as C99 (`header_name` is the name the source
/// file includes the header by; `prefix` that of every name the files declare, by default the
/// model's name in snake case).
///
/// # Errors
/// [`EmitError`] when the model declares no design, a name is reserved in C, the prefix is not
/// a lower-case C identifier, or a numeric or bounded block has more unknowns than the C
/// runtime's fixed workspace (six, as the Rust runtime's bounded search).
pub fn render_c(
    d: &Derived,
    float: Float,
    header_name: &str,
    prefix: Option<&str>,
) -> Result<CFiles, EmitError> {
    let model = &d.model;
    let Some(c) = d.controller.as_ref() else {
        return Err(EmitError::message(format!(
            "model `{}` declares no design: there is no controller to emit",
            model.name
        )));
    };
    let p = &c.program;
    check_names(model)?;
    check_supported(model, p)?;
    let prefix = match prefix {
        Some(given) => {
            let ok = given.chars().next().is_some_and(|c| c.is_ascii_lowercase())
                && given
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
                && !given.starts_with("labc")
                && !RESERVED.contains(&given);
            if !ok {
                return Err(EmitError::message(format!(
                    "prefix `{given}`: give a lower-case C identifier (letters, digits, `_`, starting with a letter, not `labc…` or a keyword)"
                )));
            }
            given.to_string()
        }
        None => snake(&model.name.to_string()),
    };
    let r = Renderer::new(model, p, float, prefix.clone());
    Ok(CFiles {
        model: model.name.to_string(),
        prefix,
        header: r.header(),
        source: r.source(header_name),
    })
}

/// Parses a Rust source file, derives one of its models and renders it as C ([`render_c`]).
///
/// # Errors
/// As [`crate::derive_source`] and [`render_c`].
pub fn emit_c(
    source: &str,
    model: Option<&str>,
    float: Float,
    header_name: &str,
    prefix: Option<&str>,
) -> Result<CFiles, EmitError> {
    let d = crate::derive_source(source, model)?;
    render_c(&d, float, header_name, prefix)
}

fn check_names(model: &Model) -> Result<(), EmitError> {
    let groups = [
        ("parameter", &model.params),
        ("state", &model.states),
        ("input", &model.inputs),
    ];
    for (what, names) in groups {
        for n in names.iter() {
            let s = n.to_string();
            if RESERVED.contains(&s.as_str()) || s.starts_with("labc_") || s.starts_with('_') {
                return Err(EmitError::message(format!(
                    "{what} `{s}` cannot be named so in C (a keyword, a name the C headers declare, or a reserved prefix): rename it to emit C"
                )));
            }
        }
    }
    Ok(())
}

fn check_supported(model: &Model, p: &Program) -> Result<(), EmitError> {
    for s in &p.stmts {
        let (n, row) = match &s.kind {
            StmtKind::Newton { row, unknowns, .. } => (unknowns.len(), Some(*row)),
            StmtKind::BoundBlock { unknowns, .. } => (unknowns.len(), None),
            _ => continue,
        };
        if n <= labc_core::portable::MAX_BLOCK_UNKNOWNS {
            continue;
        }
        let place = row
            .and_then(|r| model.states.get(r))
            .map_or_else(String::new, |x| format!(" (the block of row der({x}))"));
        return Err(EmitError::message(format!(
            "the C renderer does not render a block of {n} unknowns{place}: at most {} (emit this controller as Rust, `--lang rust`)",
            labc_core::portable::MAX_BLOCK_UNKNOWNS
        )));
    }
    Ok(())
}

/// The model's documentation (its `///` lines), as plain text.
fn doc_text(m: &Model) -> String {
    let mut lines = Vec::new();
    for a in &m.attrs {
        if !a.path().is_ident("doc") {
            continue;
        }
        if let syn::Meta::NameValue(nv) = &a.meta {
            if let syn::Expr::Lit(syn::ExprLit {
                lit: syn::Lit::Str(s),
                ..
            }) = &nv.value
            {
                lines.push(s.value().trim().to_string());
            }
        }
    }
    // Rust intra-doc links (`[`Name`]`) mean nothing in C: keep the code span.
    lines
        .join("\n")
        .trim()
        .replace("[`", "`")
        .replace("`]", "`")
}

/// `PioneerKinematic` → `pioneer_kinematic`.
pub fn snake(name: &str) -> String {
    let mut out = String::new();
    let chars: Vec<char> = name.chars().collect();
    for (i, &c) in chars.iter().enumerate() {
        if c.is_ascii_uppercase() {
            let after_lower =
                i > 0 && (chars[i - 1].is_ascii_lowercase() || chars[i - 1].is_ascii_digit());
            let before_lower = i > 0
                && chars[i - 1].is_ascii_uppercase()
                && chars.get(i + 1).is_some_and(|n| n.is_ascii_lowercase());
            if after_lower || before_lower {
                out.push('_');
            }
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// A `float`/`double` literal of `v` (finite), as the Rust renderer rounds it.
pub(crate) fn literal(v: f64, float: Float) -> String {
    match float {
        Float::F64 => {
            let s = format!("{v:?}");
            s
        }
        Float::F32 => {
            let x = if v != 0.0 && v.abs() < f64::from(f32::MIN_POSITIVE) {
                f32::MIN_POSITIVE.copysign(v as f32)
            } else {
                v as f32
            };
            format!("{x:?}f")
        }
    }
}

/// What the files are rendered from.
pub(crate) struct Renderer<'a> {
    pub(crate) model: &'a Model,
    pub(crate) p: &'a Program,
    pub(crate) float: Float,
    /// `pioneer_kinematic`.
    pub(crate) prefix: String,
    /// `PIONEER_KINEMATIC`.
    pub(crate) upper: String,
    /// `pioneer_kinematic_real`.
    pub(crate) real: String,
}

/// The status codes of every function that can fail, with their meaning.
pub(crate) const STATUSES: [(&str, &str); 14] = [
    ("OK", "success"),
    ("NON_FINITE", "an input (state, reference or measured input) is not finite"),
    ("SINGULAR", "a pivot of the design vanishes"),
    ("OUT_OF_RANGE", "a closed form has no solution (an argument outside its function's range, a turn that leaves no chord)"),
    ("NO_CONVERGENCE", "a numeric block did not converge"),
    ("NON_FINITE_COMMAND", "the command came out non-finite"),
    ("GAIN_OUT_OF_RANGE", "a gain is outside [0, 1) (discrete time) or not positive (continuous time), or NaN"),
    ("NON_FINITE_PARAMETER", "a model parameter is not finite"),
    ("INVALID_PERIOD", "the period is not finite and positive"),
    ("INVALID_EXTRAPOLATION", "the extrapolation order is not one of the enumeration's"),
    ("UNSTABLE_INTEGRAL", "integral gains put an error pole on or outside the unit circle"),
    ("INVALID_ANTI_WINDUP", "a window or limit is not positive, or the back-calculation gain is outside [0, 1]"),
    ("INVALID_REFERENCE_BOUNDS", "a reference bound is NaN, or a lower bound exceeds its upper bound"),
    ("NULL_ARGUMENT", "a pointer argument is NULL"),
];

impl<'a> Renderer<'a> {
    fn new(model: &'a Model, p: &'a Program, float: Float, prefix: String) -> Self {
        Renderer {
            model,
            p,
            float,
            upper: prefix.to_ascii_uppercase(),
            real: format!("{prefix}_real"),
            prefix,
        }
    }

    pub(crate) fn nx(&self) -> usize {
        self.model.states.len()
    }
    pub(crate) fn nu(&self) -> usize {
        self.model.inputs.len()
    }
    pub(crate) fn nt(&self) -> usize {
        self.design().tracked.len()
    }
    pub(crate) fn nd(&self) -> usize {
        self.p.memory.len()
    }
    pub(crate) fn np(&self) -> usize {
        self.model.params.len()
    }
    pub(crate) fn ni(&self) -> usize {
        self.p.integrators.len()
    }
    pub(crate) fn design(&self) -> &crate::model::DesignSpec {
        self.model
            .design
            .as_ref()
            .expect("a program implies a design")
    }
    /// A `<math.h>` function of the number type: `sin` or `sinf`.
    pub(crate) fn math(&self, f: &str) -> String {
        match self.float {
            Float::F64 => f.to_string(),
            Float::F32 => format!("{f}f"),
        }
    }
    pub(crate) fn lit(&self, v: f64) -> String {
        literal(v, self.float)
    }
    /// `(pioneer_kinematic_real)INFINITY`, or the literal of a finite `v`.
    pub(crate) fn value(&self, v: f64) -> String {
        if v.is_finite() {
            self.lit(v)
        } else if v > 0.0 {
            format!("({})INFINITY", self.real)
        } else {
            format!("(-({})INFINITY)", self.real)
        }
    }
    /// The parameters' argument of a model function (none without parameters).
    pub(crate) fn params_arg(&self) -> String {
        if self.np() == 0 {
            String::new()
        } else {
            format!("const {}_params *params, ", self.prefix)
        }
    }
    pub(crate) fn flavour(&self) -> &'static str {
        match self.float {
            Float::F64 => "double",
            Float::F32 => "float",
        }
    }
    /// The step's extra argument: the reference accelerations or the preview, if any.
    pub(crate) fn extra(&self) -> Option<(&'static str, String)> {
        if self.p.ahead() > 0 {
            Some((
                "ref_ahead",
                format!(
                    "const {} ref_ahead[{}_AHEAD * {}_NT]",
                    self.real, self.upper, self.upper
                ),
            ))
        } else if self.p.reads_accelerations() {
            Some((
                "ref_accel",
                format!("const {} ref_accel[{}_NT]", self.real, self.upper),
            ))
        } else {
            None
        }
    }
    /// Whether the step takes measured inputs (a rule that needs the present inputs).
    /// Whether the model declares an actuator limit (and so `step_within_limits` exists: at
    /// most six inputs, the bounded search's limit).
    pub(crate) fn has_limits(&self) -> bool {
        self.model.input_limits.iter().any(|l| l.is_finite())
            && self.model.inputs.len() <= labc_core::portable::MAX_BLOCK_UNKNOWNS
    }

    pub(crate) fn measures(&self) -> bool {
        self.p
            .stmts
            .iter()
            .any(|s| matches!(s.kind, StmtKind::PresentInputs { measured: true, .. }))
    }
    pub(crate) fn second(&self) -> &'static str {
        if self.p.continuous() {
            "ref_rate"
        } else {
            "ref_next"
        }
    }
    /// `x`, `y`, … in the order of `p.gain_states`.
    pub(crate) fn gain_names(&self) -> Vec<String> {
        self.p
            .gain_states
            .iter()
            .map(|&i| self.model.states[i].to_string())
            .collect()
    }
    pub(crate) fn order_field(j: usize) -> String {
        if j == 1 {
            "ki".to_string()
        } else {
            format!("ki{j}")
        }
    }

    fn header(&self) -> String {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let m = self.model;
        let mut h = String::new();
        let _ = writeln!(
            h,
            "/* @generated by labc {} with `labc emit --lang c --model {} --float {}`.\n * The `{}` model and its LABC controller in {} (C99). Do not edit: change the\n * `labc_model!` declaration and emit again. */",
            env!("CARGO_PKG_VERSION"),
            m.name,
            self.float.name(),
            m.name,
            self.flavour()
        );
        let guard = format!("{up}_H");
        let _ = writeln!(h, "#ifndef {guard}\n#define {guard}\n");
        h.push_str("#include <stdbool.h>\n#include <stddef.h>\n#include <stdint.h>\n\n");
        h.push_str("#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n");
        let _ = writeln!(
            h,
            "/* The number type of every value. */\ntypedef {} {real};\n",
            self.flavour()
        );
        // The Rust controller's methods named in the model's documentation are this file's
        // functions.
        let doc = doc_text(m).replace(&format!("{}Controller::", m.name), &format!("{pre}_"));
        if !doc.is_empty() {
            let _ = writeln!(
                h,
                "/* {} */\n",
                doc.replace("*/", "* /").replace('\n', "\n * ")
            );
        }
        let counts = [
            ("NX", self.nx(), "states"),
            ("NU", self.nu(), "inputs (the command's length)"),
            ("NT", self.nt(), "tracked states (the references' length)"),
            ("ND", self.nd(), "decided sacrificed references"),
            ("NP", self.np(), "model parameters"),
            ("NG", self.p.gain_states.len(), "gains"),
            ("NI", self.ni(), "integrators"),
            (
                "PREVIEW",
                self.p.preview(),
                "samples ahead of z_ref,n the step reads (1: z_ref,n+1)",
            ),
            (
                "AHEAD",
                self.p.ahead(),
                "samples of ref_ahead (z_ref,n+2 ... ) the step reads",
            ),
        ];
        for (n, v, what) in counts {
            let _ = writeln!(h, "/* Number of {what}. */\n#define {up}_{n} {v}");
        }
        h.push('\n');
        h.push_str("/* What a function returns. */\ntypedef enum {\n");
        for (k, (name, what)) in STATUSES.iter().enumerate() {
            let _ = writeln!(h, "    /* {what}. */\n    {up}_{name} = {k},");
        }
        let _ = writeln!(h, "}} {pre}_status;\n");
        h.push_str(
            "/* The extrapolation of the decided references, paper eq. (30). */\ntypedef enum {\n",
        );
        for (k, (name, what)) in [
            ("ZERO", "z_n+1 = z_n"),
            ("FIRST", "z_n+1 = 2 z_n - z_n-1, eq. (23)"),
            ("SECOND", "z_n+1 = z_n + D_n + (D_n - D_n-1) / 2"),
            ("QUADRATIC", "z_n+1 = 3 z_n - 3 z_n-1 + z_n-2"),
        ]
        .iter()
        .enumerate()
        {
            let _ = writeln!(h, "    /* {what}. */\n    {up}_EXTRAPOLATION_{name} = {k},");
        }
        let _ = writeln!(h, "}} {pre}_extrapolation;\n");
        let default = match self.p.extrapolation {
            crate::model::ExtrapolationOrder::Zero => "ZERO",
            crate::model::ExtrapolationOrder::First => "FIRST",
            crate::model::ExtrapolationOrder::Second => "SECOND",
            crate::model::ExtrapolationOrder::Quadratic => "QUADRATIC",
        };
        let _ = writeln!(
            h,
            "/* The extrapolation order declared in the model. */\n#define {up}_DEFAULT_EXTRAPOLATION {up}_EXTRAPOLATION_{default}\n"
        );
        if self.np() > 0 {
            h.push_str("/* The model's parameters. */\ntypedef struct {\n");
            for pname in &m.params {
                let _ = writeln!(h, "    {real} {pname};");
            }
            let _ = writeln!(h, "}} {pre}_params;\n");
        }
        let gain_doc = if self.p.continuous() {
            "each positive, paper eq. (12)"
        } else {
            "each in [0, 1), paper eq. (21)"
        };
        let _ = writeln!(
            h,
            "/* The gains: one per tracked and decided sacrificed state, {gain_doc}. */\ntypedef struct {{"
        );
        for g in self.gain_names() {
            let _ = writeln!(h, "    {real} {g};");
        }
        let _ = writeln!(h, "}} {pre}_gains;\n");
        if self.ni() > 0 {
            let q = self.p.integral_order;
            let _ = writeln!(
                h,
                "/* Integral action of order {q}, paper eq. (37): the gains K_1 ... K_{q} per tracked state (in\n * {pre}_tracked_names order) and the anti-windup: every integral is frozen while |e| > window\n * and clamped to +-limit; back_calculation in [0, 1] (0: off) unwinds the first-order integral\n * by the displacement an undelivered command cost ({pre}_applied). */\ntypedef struct {{"
            );
            for j in 1..=q {
                let _ = writeln!(h, "    {real} {}[{up}_NT];", Self::order_field(j));
            }
            let _ = writeln!(h, "    {real} window;\n    {real} limit;\n    {real} back_calculation;\n}} {pre}_integral;\n");
        }
        let _ = writeln!(
            h,
            "/* The last two decided values of one sacrificed reference. */\ntypedef struct {{\n    {real} values[2];\n    unsigned char known;\n}} {pre}_history;\n"
        );
        self.controller_declarations(&mut h);
        h.push_str(&self.prototypes());
        h.push_str("\n#ifdef __cplusplus\n}\n#endif\n\n");
        let _ = writeln!(h, "#endif /* {guard} */");
        h
    }

    /// The controller struct, the name arrays and the limits of the header.
    fn controller_declarations(&self, h: &mut String) {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let _ = writeln!(h, "/* The controller: its settings and memory. Build it with {pre}_init; its fields are\n * private. */\ntypedef struct {{");
        if self.np() > 0 {
            let _ = writeln!(h, "    {pre}_params model;");
        }
        let _ = writeln!(
            h,
            "    {pre}_gains gains;\n    {real} period;\n    int extrapolation;\n    bool clamped;"
        );
        if self.nd() > 0 {
            let _ = writeln!(
                h,
                "    {pre}_history history[{up}_ND];\n    {real} last_now[{up}_ND];\n    {real} last_next[{up}_ND];\n    {real} reference_lower[{up}_ND];\n    {real} reference_upper[{up}_ND];"
            );
        }
        if !self.p.fifo.is_empty() {
            let _ = writeln!(
                h,
                "    {real} fifo[{}];\n    bool fifo_valid;",
                self.p.fifo.len()
            );
        }
        if self.p.remembers_command() {
            let _ = writeln!(h, "    {real} prev_command[{up}_NU];");
        }
        if self.p.warm > 0 {
            let _ = writeln!(h, "    {real} warm[{}];\n    bool warm_valid;", self.p.warm);
        }
        if self.ni() > 0 {
            let _ = writeln!(
                h,
                "    {pre}_integral integral;\n    {real} integrator[{up}_NI];\n    {real} last_state[{up}_NX];\n    {real} last_command[{up}_NU];\n    bool applied_pending;"
            );
        }
        let _ = writeln!(h, "}} {pre}_controller;\n");
        let arrays = [
            (
                "state_names",
                "NX",
                "State names, in state-vector order.",
                true,
            ),
            ("input_names", "NU", "Input names, in command order.", true),
            (
                "tracked_names",
                "NT",
                "Tracked state names, in the order of the references.",
                true,
            ),
            (
                "gain_names",
                "NG",
                "Gain names (their states), in the order of the gains' fields.",
                true,
            ),
            (
                "sacrificed_names",
                "ND",
                "Sacrificed states whose references the controller decides, in decision order.",
                self.nd() > 0,
            ),
            (
                "param_names",
                "NP",
                "Parameter names, in the order of the parameters' fields.",
                self.np() > 0,
            ),
        ];
        for (name, n, doc, on) in arrays {
            if on {
                let _ = writeln!(
                    h,
                    "/* {doc} */\nextern const char *const {pre}_{name}[{up}_{n}];"
                );
            }
        }
        let _ = writeln!(
            h,
            "/* The actuator limits |u_j| <= {pre}_input_limits[j] declared in the model (INFINITY where none is). */\nextern const {real} {pre}_input_limits[{up}_NU];\n"
        );
    }

    /// The public functions' declarations, with their documentation.
    fn prototypes(&self) -> String {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let pa = self.params_arg();
        let mut h = String::new();
        let _ = writeln!(h, "/* The name of a status code. */\nconst char *{pre}_status_name({pre}_status status);\n");
        let _ = writeln!(h, "/* Drift f(x) of dx/dt = f(x) + g(x) u. */\nvoid {pre}_drift({pa}const {real} x[{up}_NX], {real} f[{up}_NX]);\n");
        let _ = writeln!(h, "/* Input matrix g(x) of dx/dt = f(x) + g(x) u, g[state][input]. */\nvoid {pre}_input_matrix({pa}const {real} x[{up}_NX], {real} g[{up}_NX][{up}_NU]);\n");
        let _ = writeln!(h, "/* dx/dt = f(x) + g(x) u. */\nvoid {pre}_derivative({pa}const {real} x[{up}_NX], const {real} u[{up}_NU], {real} dx[{up}_NX]);\n");
        let params = if self.np() > 0 {
            format!("const {pre}_params *params, ")
        } else {
            String::new()
        };
        let _ = writeln!(
            h,
            "/* Builds the controller into *ctl: {up}_OK, or why not ({up}_GAIN_OUT_OF_RANGE, {up}_NON_FINITE_PARAMETER,\n * {up}_INVALID_PERIOD, {up}_INVALID_EXTRAPOLATION); *ctl is written only on success. */\n{pre}_status {pre}_init({pre}_controller *ctl, {params}const {pre}_gains *gains, {real} period,\n    {pre}_extrapolation extrapolation);\n"
        );
        let _ = writeln!(h, "/* Forgets the decided references' history{}. */\nvoid {pre}_reset({pre}_controller *ctl);\n", if self.ni() > 0 { " and the integrators" } else { "" });
        let _ = writeln!(h, "/* Whether the last successful step took a closed form's least-squares best (an argument moved\n * into its function's range, a vanishing pivot's fallback). */\nbool {pre}_clamped(const {pre}_controller *ctl);\n");
        if self.nd() > 0 {
            let _ = writeln!(h, "/* The decided references z_ez,n of the last successful step, in {pre}_sacrificed_names order. */\nvoid {pre}_sacrificed_reference(const {pre}_controller *ctl, {real} out[{up}_ND]);\n");
            let _ = writeln!(h, "/* Bounds on the decided references (+-INFINITY for none; unbounded until set): each is kept\n * within its bounds before a later level uses it. {up}_INVALID_REFERENCE_BOUNDS for NaN or\n * lower > upper (the bounds are then unchanged). */\n{pre}_status {pre}_set_reference_bounds({pre}_controller *ctl, const {real} lower[{up}_ND],\n    const {real} upper[{up}_ND]);\n");
        }
        if self.ni() > 0 {
            let _ = writeln!(h, "/* Sets the integral action (off until set: every gain 0) and clears the integrators;\n * {up}_UNSTABLE_INTEGRAL or {up}_INVALID_ANTI_WINDUP leave it unchanged. */\n{pre}_status {pre}_set_integral({pre}_controller *ctl, const {pre}_integral *integral);\n");
            let _ = writeln!(h, "/* The integrators U_n, per tracked state its orders 1 ... q. */\nvoid {pre}_integrator(const {pre}_controller *ctl, {real} out[{up}_NI]);\n");
        }
        if self.ni() > 0 || self.p.remembers_command() {
            let mut doc = String::from("The command the actuators really applied at the last successful step (after\n * their limits); ignored when not finite.");
            if self.p.remembers_command() {
                doc.push_str(" The trapezoidal rule takes it as the present input u_n of the\n * next step where the plant does not measure the input.");
            }
            if self.ni() > 0 {
                doc.push_str(" Back-calculation anti-windup: it unwinds each first-order\n * integral by the displacement the undelivered command cost (ignored before a step or twice\n * for one step).");
            }
            let _ = writeln!(h, "/* {doc} */\nvoid {pre}_applied({pre}_controller *ctl, const {real} applied[{up}_NU]);\n");
        }
        let second = self.second();
        let second_doc = if self.p.continuous() {
            "their rates"
        } else {
            "z_ref,n+1"
        };
        let extra_doc = match self.extra() {
            Some(("ref_ahead", _)) => {
                ", the preview ref_ahead = z_ref,n+2 ... (AHEAD samples of NT values, by sample)"
            }
            Some(_) => ", their accelerations",
            None => "",
        };
        let extra = self
            .extra()
            .map(|(_, d)| format!("{d}, "))
            .unwrap_or_default();
        let _ = writeln!(
            h,
            "/* One control step: the command u_n into u_out from the measured state x_n and the tracked\n * references z_ref,n and {second_doc}{extra_doc}. {up}_OK, or why not ({up}_NON_FINITE, {up}_SINGULAR,\n * {up}_OUT_OF_RANGE, {up}_NON_FINITE_COMMAND); on failure the memory and u_out are unchanged. */\n{pre}_status {pre}_step({pre}_controller *ctl, const {real} state[{up}_NX], const {real} ref_now[{up}_NT],\n    const {real} {second}[{up}_NT], {extra}{real} u_out[{up}_NU]);\n"
        );
        if self.measures() {
            let _ = writeln!(
                h,
                "/* {pre}_step with the inputs the plant measures (measured, NU values; NULL: none): the rule,\n * which needs the present inputs, uses them instead of the previous command. */\n{pre}_status {pre}_step_measured({pre}_controller *ctl, const {real} state[{up}_NX],\n    const {real} ref_now[{up}_NT], const {real} {second}[{up}_NT], {extra}const {real} *measured,\n    {real} u_out[{up}_NU]);\n"
            );
        }
        if self.has_limits() {
            let _ = writeln!(
                h,
                "/* {pre}_step with the command kept within the declared actuator limits\n * (|u_j| <= {pre}_input_limits[j]): where the step's command u* is outside them, the exact\n * solution of min |A (u - u*)|^2 over the limits, A the design matrix of the step, by the exact\n * bounded active-set search (for orthogonal columns of A, the clipped command). */\n{pre}_status {pre}_step_within_limits({pre}_controller *ctl, const {real} state[{up}_NX], const {real} ref_now[{up}_NT],\n    const {real} {second}[{up}_NT], {extra}{real} u_out[{up}_NU]);\n"
            );
        }
        h
    }

    fn source(&self, header_name: &str) -> String {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let m = self.model;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "/* @generated by labc {} with `labc emit --lang c --model {} --float {}`.\n * The `{}` model and its LABC controller in {} (C99, no allocation). Do not edit: change\n * the `labc_model!` declaration and emit again. */\n",
            env!("CARGO_PKG_VERSION"),
            m.name,
            self.float.name(),
            m.name,
            self.flavour()
        );
        let _ = writeln!(s, "#include \"{header_name}\"\n\n#include <math.h>\n");
        let _ = writeln!(
            s,
            "typedef {real} labc_real;\ntypedef {pre}_history labc_history;\n"
        );
        s.push_str(&runtime_source(self.float));
        s.push('\n');
        self.name_arrays(&mut s);
        self.model_functions(&mut s);
        let _ = writeln!(
            s,
            "const char *{pre}_status_name({pre}_status status) {{\n    switch (status) {{"
        );
        for (name, what) in STATUSES {
            let _ = writeln!(s, "    case {up}_{name}:\n        return \"{what}\";");
        }
        s.push_str("    default:\n        return \"unknown status\";\n    }\n}\n\n");
        self.settings_functions(&mut s);
        self.step_functions(&mut s);
        s
    }

    fn name_arrays(&self, s: &mut String) {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let m = self.model;
        let d = self.design();
        let quoted = |v: Vec<String>| {
            v.iter()
                .map(|n| format!("\"{n}\""))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let all = |v: &[proc_macro2::Ident]| v.iter().map(ToString::to_string).collect::<Vec<_>>();
        let tracked: Vec<String> = d.tracked.iter().map(|&i| m.states[i].to_string()).collect();
        let decided: Vec<String> = self
            .p
            .memory
            .iter()
            .map(|sl| m.states[sl.state].to_string())
            .collect();
        let mut arrays = vec![
            ("state_names", "NX", quoted(all(&m.states))),
            ("input_names", "NU", quoted(all(&m.inputs))),
            ("tracked_names", "NT", quoted(tracked)),
            ("gain_names", "NG", quoted(self.gain_names())),
        ];
        if self.nd() > 0 {
            arrays.push(("sacrificed_names", "ND", quoted(decided)));
        }
        if self.np() > 0 {
            arrays.push(("param_names", "NP", quoted(all(&m.params))));
        }
        for (name, n, v) in arrays {
            let _ = writeln!(s, "const char *const {pre}_{name}[{up}_{n}] = {{{v}}};");
        }
        let limits: Vec<String> = m.input_limits.iter().map(|&l| self.value(l)).collect();
        let _ = writeln!(
            s,
            "const {real} {pre}_input_limits[{up}_NU] = {{{}}};\n",
            limits.join(", ")
        );
    }

    /// `drift`, `input_matrix` and `derivative` of the model.
    fn model_functions(&self, s: &mut String) {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let m = self.model;
        let pa = self.params_arg();
        let mut names: HashMap<VarId, String> = HashMap::new();
        for (i, &v) in m.state_vars.iter().enumerate() {
            names.insert(v, format!("x[{i}]"));
        }
        for (j, &v) in m.input_vars.iter().enumerate() {
            names.insert(v, format!("u[{j}]"));
        }
        for (p, &v) in m.params.iter().zip(&m.param_vars) {
            names.insert(v, format!("params->{p}"));
        }
        let unused = |s: &mut String, with_u: bool| {
            if self.np() > 0 {
                s.push_str("    (void)params;\n");
            }
            s.push_str("    (void)x;\n");
            if with_u {
                s.push_str("    (void)u;\n");
            }
        };
        let nu = self.nu();
        let g_flat: Vec<NodeId> = m.g.iter().flatten().copied().collect();
        let g_out: Vec<String> = (0..g_flat.len())
            .map(|k| format!("g[{}][{}]", k / nu, k % nu))
            .collect();
        let f_out: Vec<String> = (0..m.f.len()).map(|i| format!("f[{i}]")).collect();
        let dx_out: Vec<String> = (0..m.rhs.len()).map(|i| format!("dx[{i}]")).collect();
        let functions: [(String, &[NodeId], &[String], bool); 3] = [
            (
                format!("void {pre}_drift({pa}const {real} x[{up}_NX], {real} f[{up}_NX])"),
                &m.f,
                &f_out,
                false,
            ),
            (
                format!("void {pre}_input_matrix({pa}const {real} x[{up}_NX], {real} g[{up}_NX][{up}_NU])"),
                &g_flat,
                &g_out,
                false,
            ),
            (
                format!("void {pre}_derivative({pa}const {real} x[{up}_NX], const {real} u[{up}_NU], {real} dx[{up}_NX])"),
                &m.rhs,
                &dx_out,
                true,
            ),
        ];
        for (sig, roots, outs, with_u) in functions {
            let _ = writeln!(s, "{sig} {{");
            unused(s, with_u);
            let mut e = CExpr::new(&m.arena, &names, roots, self);
            let exprs: Vec<String> = roots.iter().map(|&r| e.expr(r)).collect();
            for l in e.lets {
                let _ = writeln!(s, "    {l}");
            }
            for (o, x) in outs.iter().zip(&exprs) {
                let _ = writeln!(s, "    {o} = {x};");
            }
            s.push_str("}\n\n");
        }
    }
}

/// Renders expressions of one arena as C, shared sub-expressions (and those whose inline tree
/// would be too deep) bound to `const` temporaries first.
pub(crate) struct CExpr<'a> {
    arena: &'a Arena,
    names: &'a HashMap<VarId, String>,
    uses: HashMap<NodeId, usize>,
    bound: HashMap<NodeId, String>,
    /// The temporaries' definitions, in order.
    pub(crate) lets: Vec<String>,
    last_height: usize,
    r: &'a Renderer<'a>,
}

impl<'a> CExpr<'a> {
    pub(crate) fn new(
        arena: &'a Arena,
        names: &'a HashMap<VarId, String>,
        roots: &[NodeId],
        r: &'a Renderer<'a>,
    ) -> Self {
        CExpr {
            arena,
            names,
            uses: crate::lower::use_counts(arena, roots),
            bound: HashMap::new(),
            lets: Vec::new(),
            last_height: 0,
            r,
        }
    }

    pub(crate) fn expr(&mut self, id: NodeId) -> String {
        if let Some(n) = self.bound.get(&id) {
            self.last_height = 1;
            return n.clone();
        }
        let (text, height) = self.inline(id);
        let leaf = matches!(self.arena.node(id), Node::Const(_) | Node::Var(_));
        let shared = self.uses.get(&id).copied().unwrap_or(0) > 1;
        if !leaf && (shared || height >= crate::lower::SPLIT_HEIGHT) {
            let name = format!("t{}", self.bound.len());
            self.lets
                .push(format!("const {} {name} = {text};", self.r.real));
            self.bound.insert(id, name.clone());
            self.last_height = 1;
            return name;
        }
        self.last_height = height;
        text
    }

    fn inline(&mut self, id: NodeId) -> (String, usize) {
        let mut tallest = 0;
        let names = self.names;
        let arena = self.arena;
        let r = self.r;
        let text = node_c(
            arena,
            id,
            r,
            &mut |c| {
                let t = self.expr(c);
                tallest = tallest.max(self.last_height);
                t
            },
            &mut |v| match names.get(&v) {
                Some(n) => n.clone(),
                None => panic!(
                    "variable `{}` has no binding in generated C",
                    arena.var_name(v)
                ),
            },
        );
        (text, tallest + 1)
    }
}

/// The C text of one node, fully parenthesised as the Rust renderer's tokens are, so that every
/// operation is the same IEEE operation; its children by `child`, its variables by `var`.
pub(crate) fn node_c(
    arena: &Arena,
    id: NodeId,
    r: &Renderer<'_>,
    child: &mut dyn FnMut(NodeId) -> String,
    var: &mut dyn FnMut(VarId) -> String,
) -> String {
    match arena.node(id) {
        Node::Const(bits) => {
            let v = f64::from_bits(bits);
            let lit = r.lit(v.abs());
            if v < 0.0 || (v == 0.0 && v.is_sign_negative()) {
                format!("(-{lit})")
            } else {
                lit
            }
        }
        Node::Var(v) => var(v),
        Node::Add(a, b) => match arena.node(b) {
            Node::Neg(nb) => {
                let (a, b) = (child(a), child(nb));
                format!("({a} - {b})")
            }
            _ => {
                let (a, b) = (child(a), child(b));
                format!("({a} + {b})")
            }
        },
        Node::Mul(a, b) => {
            let (a, b) = (child(a), child(b));
            format!("({a} * {b})")
        }
        Node::Div(a, b) => {
            let (a, b) = (child(a), child(b));
            format!("({a} / {b})")
        }
        Node::Neg(a) => {
            let a = child(a);
            format!("(-{a})")
        }
        Node::Powi(a, n) => {
            let a = child(a);
            format!("labc_powi({a}, {n})")
        }
        Node::Atan2(y, x) => {
            let (y, x) = (child(y), child(x));
            format!("{}({y}, {x})", r.math("atan2"))
        }
        Node::Call(f, a) => {
            let a = child(a);
            let name = match f {
                Func::Ln => "log",
                Func::Abs => "fabs",
                other => other.name(),
            };
            format!("{}({a})", r.math(name))
        }
    }
}

/// The C name of a local of the step: `l_` and the Rust renderer's name (`l_x0`, `l_ez2`).
pub(crate) fn local_c(p: &Program, l: Local) -> String {
    format!("l_{}", local_ident(p, l))
}

/// Drops the definitions `labc_real l_… = …;` of the step whose local nothing reads (they have no
/// side effect), until none is left, so the file compiles clean with `-Wunused`.
pub(crate) fn drop_unused(lines: Vec<String>) -> Vec<String> {
    let mut lines = lines;
    loop {
        let mut counts: HashMap<String, usize> = HashMap::new();
        for l in &lines {
            for w in l.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')) {
                if w.starts_with("l_") {
                    *counts.entry(w.to_string()).or_default() += 1;
                }
            }
        }
        let mut dropped: HashMap<usize, Option<String>> = HashMap::new();
        for (k, l) in lines.iter().enumerate() {
            let t = l.trim_start();
            if let Some(rest) = t.strip_prefix("labc_real ") {
                if let Some((name, value)) = rest.split_once(" = ") {
                    if counts.get(name) == Some(&1) && t.ends_with(';') && !t.contains('{') {
                        // A value that writes another local through a pointer is kept, its
                        // result cast away.
                        let kept = value
                            .contains("&l_")
                            .then(|| format!("(void)({});", value.trim_end_matches(';')));
                        dropped.insert(k, kept);
                    }
                }
            }
        }
        if dropped.is_empty() {
            return lines;
        }
        lines = lines
            .into_iter()
            .enumerate()
            .filter_map(|(k, l)| match dropped.remove(&k) {
                None => Some(l),
                Some(kept) => kept,
            })
            .collect();
    }
}

/// The runtime's constants of the number type, from the Rust runtime's.
fn constants(float: Float) -> Vec<(&'static str, String)> {
    let solve = labc_core::portable::SolveOptions::<f64>::DEFAULT;
    let mut v = vec![
        (
            "MAX_BLOCK",
            labc_core::portable::MAX_BLOCK_UNKNOWNS.to_string(),
        ),
        ("MAX_ITERATIONS", solve.max_iterations.to_string()),
        ("POLISH", labc_core::portable::POLISH.to_string()),
        ("NUDGE", literal(labc_core::portable::NUDGE, float)),
    ];
    v.extend(real_constants(float));
    v
}

/// The runtime's constants of the number type that are numbers of that type.
fn real_constants(float: Float) -> Vec<(&'static str, String)> {
    match float {
        Float::F64 => real_constants_of::<f64>(float),
        Float::F32 => real_constants_of::<f32>(float),
    }
}

/// [`real_constants`] of `R`, each the literal of its value in `R`.
fn real_constants_of<R: labc_core::Real + Into<f64>>(float: Float) -> Vec<(&'static str, String)> {
    [
        ("PI", R::PI),
        ("TAU", R::TAU),
        ("FRAC_PI_2", R::FRAC_PI_2),
        ("EPSILON", R::EPSILON),
        ("MIN_POSITIVE", R::MIN_POSITIVE),
        ("MAX", R::MAX),
        ("PIVOT_TOLERANCE", R::PIVOT_TOLERANCE),
        (
            "LEAST_SQUARES_RANK_TOLERANCE",
            R::LEAST_SQUARES_RANK_TOLERANCE,
        ),
        ("SOLVE_TOLERANCE", R::SOLVE_TOLERANCE),
        ("KKT_TOLERANCE", R::KKT_TOLERANCE),
        ("BOUND_SLACK", R::BOUND_SLACK),
        ("CHORD_SIN_MIN", R::lit(labc_core::portable::CHORD_SIN_MIN)),
    ]
    .into_iter()
    .map(|(n, v)| (n, literal(v.into(), float)))
    .collect()
}

/// The C runtime of one number type: the `LABC_LIT` and `LABC_M` macros, the runtime's
/// constants (from the Rust runtime's, so that the two share their thresholds) and
/// [`RUNTIME`]. It needs `labc_real`, `labc_history` (`{ labc_real values[2]; unsigned char
/// known; }`), `<math.h>` and `<stdbool.h>`.
pub fn runtime_source(float: Float) -> String {
    let (lit, mf) = match float {
        Float::F64 => ("v", "name"),
        Float::F32 => ("v##f", "name##f"),
    };
    let mut s = format!("#define LABC_LIT(v) {lit}\n#define LABC_M(name) {mf}\n");
    for (n, v) in constants(float) {
        let _ = writeln!(s, "#define LABC_{n} {v}");
    }
    s.push('\n');
    s.push_str(RUNTIME);
    s
}
