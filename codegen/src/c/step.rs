//! The controller's functions in C: its constructor and settings, and its step, the program's
//! statements one after the other as the Rust renderer writes them.

use super::*;
use crate::analysis::ScalarFunc;

impl Renderer<'_> {
    /// `init`, `reset`, `clamped`, the reference bounds and the integral action.
    pub(super) fn settings_functions(&self, s: &mut String) {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let m = self.model;
        let params = if self.np() > 0 {
            format!("const {pre}_params *params, ")
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "{pre}_status {pre}_init({pre}_controller *ctl, {params}const {pre}_gains *gains, {real} period,\n    {pre}_extrapolation extrapolation) {{"
        );
        let _ = writeln!(s, "    {pre}_controller c;\n    int i;");
        let _ = writeln!(
            s,
            "    if (ctl == NULL || gains == NULL{}) {{\n        return {up}_NULL_ARGUMENT;\n    }}",
            if self.np() > 0 { " || params == NULL" } else { "" }
        );
        for g in self.gain_names() {
            let ok = if self.p.continuous() {
                format!("isfinite(gains->{g}) && gains->{g} > LABC_LIT(0.0)")
            } else {
                format!("gains->{g} >= LABC_LIT(0.0) && gains->{g} < LABC_LIT(1.0)")
            };
            let _ = writeln!(
                s,
                "    if (!({ok})) {{\n        return {up}_GAIN_OUT_OF_RANGE;\n    }}"
            );
        }
        for pn in &m.params {
            let _ = writeln!(
                s,
                "    if (!isfinite(params->{pn})) {{\n        return {up}_NON_FINITE_PARAMETER;\n    }}"
            );
        }
        let _ = writeln!(
            s,
            "    if (!(isfinite(period) && period > LABC_LIT(0.0))) {{\n        return {up}_INVALID_PERIOD;\n    }}\n    if ((int)extrapolation < 0 || (int)extrapolation > 3) {{\n        return {up}_INVALID_EXTRAPOLATION;\n    }}"
        );
        if self.np() > 0 {
            s.push_str("    c.model = *params;\n");
        }
        s.push_str("    c.gains = *gains;\n    c.period = period;\n    c.extrapolation = (int)extrapolation;\n    c.clamped = false;\n");
        if self.nd() > 0 {
            let _ = writeln!(
                s,
                "    for (i = 0; i < {up}_ND; i++) {{\n        c.history[i].values[0] = LABC_LIT(0.0);\n        c.history[i].values[1] = LABC_LIT(0.0);\n        c.history[i].known = 0u;\n        c.last_now[i] = LABC_LIT(0.0);\n        c.last_next[i] = LABC_LIT(0.0);\n        c.reference_lower[i] = -(labc_real)INFINITY;\n        c.reference_upper[i] = (labc_real)INFINITY;\n    }}"
            );
        }
        if !self.p.fifo.is_empty() {
            let _ = writeln!(
                s,
                "    for (i = 0; i < {}; i++) {{\n        c.fifo[i] = LABC_LIT(0.0);\n    }}\n    c.fifo_valid = false;",
                self.p.fifo.len()
            );
        }
        if self.p.remembers_command() {
            let _ = writeln!(
                s,
                "    for (i = 0; i < {up}_NU; i++) {{\n        c.prev_command[i] = LABC_LIT(0.0);\n    }}"
            );
        }
        if self.p.warm > 0 {
            let _ = writeln!(
                s,
                "    for (i = 0; i < {}; i++) {{\n        c.warm[i] = LABC_LIT(0.0);\n    }}\n    c.warm_valid = false;",
                self.p.warm
            );
        }
        if self.ni() > 0 {
            let q = self.p.integral_order;
            let _ = writeln!(s, "    for (i = 0; i < {up}_NT; i++) {{");
            for j in 1..=q {
                let _ = writeln!(
                    s,
                    "        c.integral.{}[i] = LABC_LIT(0.0);",
                    Self::order_field(j)
                );
            }
            let _ = writeln!(
                s,
                "    }}\n    c.integral.window = (labc_real)INFINITY;\n    c.integral.limit = (labc_real)INFINITY;\n    c.integral.back_calculation = LABC_LIT(0.0);\n    for (i = 0; i < {up}_NI; i++) {{\n        c.integrator[i] = LABC_LIT(0.0);\n    }}\n    for (i = 0; i < {up}_NX; i++) {{\n        c.last_state[i] = LABC_LIT(0.0);\n    }}\n    for (i = 0; i < {up}_NU; i++) {{\n        c.last_command[i] = LABC_LIT(0.0);\n    }}\n    c.applied_pending = false;"
            );
        }
        let uses_i =
            self.nd() > 0 || !self.p.fifo.is_empty() || self.p.remembers_command() || self.ni() > 0;
        if !uses_i {
            s.push_str("    (void)i;\n");
        }
        s.push_str("    *ctl = c;\n");
        let _ = writeln!(s, "    return {up}_OK;\n}}\n");

        let _ = writeln!(s, "void {pre}_reset({pre}_controller *ctl) {{");
        let mut body = String::new();
        if self.nd() > 0 {
            let _ = writeln!(
                body,
                "    for (i = 0; i < {up}_ND; i++) {{\n        ctl->history[i].known = 0u;\n    }}"
            );
        }
        if !self.p.fifo.is_empty() {
            body.push_str("    ctl->fifo_valid = false;\n");
        }
        if self.p.warm > 0 {
            body.push_str("    ctl->warm_valid = false;\n");
        }
        if self.p.remembers_command() {
            let _ = writeln!(body, "    for (i = 0; i < {up}_NU; i++) {{\n        ctl->prev_command[i] = LABC_LIT(0.0);\n    }}");
        }
        if self.ni() > 0 {
            let _ = writeln!(body, "    for (i = 0; i < {up}_NI; i++) {{\n        ctl->integrator[i] = LABC_LIT(0.0);\n    }}\n    ctl->applied_pending = false;");
        }
        if body.contains("(i = 0") {
            s.push_str("    int i;\n");
        }
        s.push_str(&body);
        s.push_str("    ctl->clamped = false;\n}\n\n");
        let _ = writeln!(
            s,
            "bool {pre}_clamped(const {pre}_controller *ctl) {{\n    return ctl->clamped;\n}}\n"
        );
        if self.nd() > 0 {
            let _ = writeln!(
                s,
                "void {pre}_sacrificed_reference(const {pre}_controller *ctl, {real} out[{up}_ND]) {{\n    int i;\n    for (i = 0; i < {up}_ND; i++) {{\n        out[i] = ctl->last_now[i];\n    }}\n}}\n"
            );
            let _ = writeln!(
                s,
                "{pre}_status {pre}_set_reference_bounds({pre}_controller *ctl, const {real} lower[{up}_ND],\n    const {real} upper[{up}_ND]) {{\n    int i;\n    if (ctl == NULL || lower == NULL || upper == NULL) {{\n        return {up}_NULL_ARGUMENT;\n    }}\n    for (i = 0; i < {up}_ND; i++) {{\n        if (isnan(lower[i]) || isnan(upper[i]) || lower[i] > upper[i]) {{\n            return {up}_INVALID_REFERENCE_BOUNDS;\n        }}\n    }}\n    for (i = 0; i < {up}_ND; i++) {{\n        ctl->reference_lower[i] = lower[i];\n        ctl->reference_upper[i] = upper[i];\n    }}\n    return {up}_OK;\n}}\n"
            );
        }
        if self.ni() > 0 {
            self.integral_functions(s);
        }
        if self.ni() > 0 || self.p.remembers_command() {
            self.applied_function(s);
        }
    }

    /// `set_integral`, `applied` (back-calculation) and `integrator`.
    fn integral_functions(&self, s: &mut String) {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let m = self.model;
        let d = self.design();
        let q = self.p.integral_order;
        let _ = writeln!(
            s,
            "{pre}_status {pre}_set_integral({pre}_controller *ctl, const {pre}_integral *integral) {{\n    int i;\n    if (ctl == NULL || integral == NULL) {{\n        return {up}_NULL_ARGUMENT;\n    }}"
        );
        for (pos, &state) in d.tracked.iter().enumerate() {
            let g = &m.states[state];
            let ks: Vec<String> = (1..=q)
                .map(|j| format!("integral->{}[{pos}]", Self::order_field(j)))
                .collect();
            let _ = writeln!(
                s,
                "    {{\n        const labc_real ki[{q}] = {{{}}};\n        if (!labc_integral_stable(ctl->gains.{g}, ki, {q}, ctl->period)) {{\n            return {up}_UNSTABLE_INTEGRAL;\n        }}\n    }}",
                ks.join(", ")
            );
        }
        let _ = writeln!(
            s,
            "    if (!(integral->window > LABC_LIT(0.0)) || !(integral->limit > LABC_LIT(0.0)) ||\n        !(integral->back_calculation >= LABC_LIT(0.0) && integral->back_calculation <= LABC_LIT(1.0))) {{\n        return {up}_INVALID_ANTI_WINDUP;\n    }}\n    ctl->integral = *integral;\n    for (i = 0; i < {up}_NI; i++) {{\n        ctl->integrator[i] = LABC_LIT(0.0);\n    }}\n    ctl->applied_pending = false;\n    return {up}_OK;\n}}\n"
        );
        let _ = writeln!(
            s,
            "void {pre}_integrator(const {pre}_controller *ctl, {real} out[{up}_NI]) {{\n    int i;\n    for (i = 0; i < {up}_NI; i++) {{\n        out[i] = ctl->integrator[i];\n    }}\n}}\n"
        );
    }

    /// `applied`: the command the actuators applied (the trapezoidal rule's present input, the
    /// back-calculation anti-windup).
    fn applied_function(&self, s: &mut String) {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let _ = writeln!(
            s,
            "void {pre}_applied({pre}_controller *ctl, const {real} applied[{up}_NU]) {{\n    int j;\n    bool finite = true;\n    for (j = 0; j < {up}_NU; j++) {{\n        finite = finite && isfinite(applied[j]);\n    }}"
        );
        if self.p.remembers_command() {
            let _ = writeln!(
                s,
                "    for (j = 0; j < {up}_NU && finite; j++) {{\n        ctl->prev_command[j] = applied[j];\n    }}"
            );
        }
        if self.ni() > 0 {
            let d = self.design();
            let q = self.p.integral_order;
            let model_arg = if self.np() > 0 { "&ctl->model, " } else { "" };
            let _ = writeln!(
                s,
                "    {{\n    labc_real g[{up}_NX][{up}_NU];\n    labc_real du[{up}_NU];\n    const bool pending = ctl->applied_pending;\n    ctl->applied_pending = false;\n    if (!pending || ctl->integral.back_calculation == LABC_LIT(0.0) || !finite) {{\n        return;\n    }}\n    {pre}_input_matrix({model_arg}ctl->last_state, g);\n    for (j = 0; j < {up}_NU; j++) {{\n        du[j] = applied[j] - ctl->last_command[j];\n    }}"
            );
            for (pos, &state) in d.tracked.iter().enumerate() {
                let slot = pos * q;
                let _ = writeln!(
                    s,
                    "    {{\n        labc_real dz = LABC_LIT(0.0);\n        labc_real ki;\n        for (j = 0; j < {up}_NU; j++) {{\n            dz += g[{state}][j] * du[j];\n        }}\n        dz = ctl->period * dz;\n        ki = ctl->integral.ki[{pos}];\n        if (ki != LABC_LIT(0.0) && isfinite(dz)) {{\n            ctl->integrator[{slot}] = labc_back_calculate(ctl->integrator[{slot}], ctl->integral.back_calculation * dz / ki);\n        }}\n    }}"
                );
            }
            s.push_str("    }\n");
        }
        s.push_str("}\n\n");
    }

    /// The step's implementation and its public entry points.
    pub(super) fn step_functions(&self, s: &mut String) {
        let (pre, up, real) = (&self.prefix, &self.upper, &self.real);
        let second = self.second();
        let extra = self.extra();
        let extra_param = extra
            .as_ref()
            .map(|(_, d)| format!("{d}, "))
            .unwrap_or_default();
        let extra_arg = extra
            .as_ref()
            .map(|(n, _)| format!("{n}, "))
            .unwrap_or_default();
        let measured_param = if self.measures() {
            format!("const {real} *measured, ")
        } else {
            String::new()
        };
        let (body, functions) = self.step_body();
        for f in functions {
            s.push_str(&f);
        }
        let _ = writeln!(
            s,
            "static {pre}_status {pre}_run({pre}_controller *ctl, const {real} state[{up}_NX],\n    const {real} ref_now[{up}_NT], const {real} {second}[{up}_NT], {extra_param}{measured_param}{real} u_out[{up}_NU]) {{"
        );
        let body = drop_unused(body);
        if body.iter().any(|l| l.contains("(i = 0")) {
            s.push_str("    int i;\n");
        }
        if self.p.saturates() {
            s.push_str("    bool clamped = false;\n");
        }
        for l in body {
            s.push_str("    ");
            s.push_str(&l);
            s.push('\n');
        }
        let _ = writeln!(s, "    return {up}_OK;\n}}\n");
        let null_checks = {
            let mut v = vec!["ctl", "state", "ref_now", second];
            if let Some((n, _)) = &extra {
                v.push(n);
            }
            v.push("u_out");
            v.iter()
                .map(|n| format!("{n} == NULL"))
                .collect::<Vec<_>>()
                .join(" || ")
        };
        let _ = writeln!(
            s,
            "{pre}_status {pre}_step({pre}_controller *ctl, const {real} state[{up}_NX], const {real} ref_now[{up}_NT],\n    const {real} {second}[{up}_NT], {extra_param}{real} u_out[{up}_NU]) {{\n    if ({}) {{\n        return {up}_NULL_ARGUMENT;\n    }}\n    return {pre}_run(ctl, state, ref_now, {second}, {extra_arg}{}u_out);\n}}\n",
            null_checks,
            if self.measures() { "NULL, " } else { "" }
        );
        if self.has_limits() {
            let model_arg = if self.np() > 0 { "&ctl->model, " } else { "" };
            let decided: String = self
                .p
                .design_matrix_slots()
                .iter()
                .enumerate()
                .map(|(k, m)| format!("    x[{}] = ctl->last_now[{k}];\n", m.state))
                .collect();
            let _ = writeln!(
                s,
                "{pre}_status {pre}_step_within_limits({pre}_controller *ctl, const {real} state[{up}_NX], const {real} ref_now[{up}_NT],\n    const {real} {second}[{up}_NT], {extra_param}{real} u_out[{up}_NU]) {{\n    labc_real u[{up}_NU], lower[{up}_NU], out[{up}_NU], x[{up}_NX], b[{up}_NX];\n    labc_real g[{up}_NX][{up}_NU];\n    bool inside = true;\n    int i, j;\n    const {pre}_status status = {pre}_step(ctl, state, ref_now, {second}, {extra_arg}u);\n    if (status != {up}_OK) {{\n        return status;\n    }}\n    for (j = 0; j < {up}_NU; j++) {{\n        inside = inside && LABC_M(fabs)(u[j]) <= {pre}_input_limits[j];\n        lower[j] = -{pre}_input_limits[j];\n    }}\n    if (inside) {{\n        for (j = 0; j < {up}_NU; j++) {{\n            u_out[j] = u[j];\n        }}\n        return {up}_OK;\n    }}\n    for (i = 0; i < {up}_NX; i++) {{\n        x[i] = state[i];\n    }}\n{decided}    {pre}_input_matrix({model_arg}x, g);\n    for (i = 0; i < {up}_NX; i++) {{\n        b[i] = -LABC_LIT(0.0);\n        for (j = 0; j < {up}_NU; j++) {{\n            b[i] += g[i][j] * u[j];\n        }}\n    }}\n    labc_bounded_block({up}_NX, {up}_NU, &g[0][0], b, u, lower, {pre}_input_limits, out);\n    for (j = 0; j < {up}_NU; j++) {{\n        u_out[j] = out[j];\n    }}\n    return {up}_OK;\n}}\n"
            );
        }
        if self.measures() {
            let _ = writeln!(
                s,
                "{pre}_status {pre}_step_measured({pre}_controller *ctl, const {real} state[{up}_NX],\n    const {real} ref_now[{up}_NT], const {real} {second}[{up}_NT], {extra_param}const {real} *measured,\n    {real} u_out[{up}_NU]) {{\n    if ({}) {{\n        return {up}_NULL_ARGUMENT;\n    }}\n    return {pre}_run(ctl, state, ref_now, {second}, {extra_arg}measured, u_out);\n}}\n",
                null_checks
            );
        }
    }

    /// The step's statements, one C line each (blocks on one line), and the functions they
    /// call (numeric blocks' residuals).
    fn step_body(&self) -> (Vec<String>, Vec<String>) {
        let mut st = StepC {
            r: self,
            lines: Vec::new(),
            declared: HashSet::new(),
            functions: Vec::new(),
        };
        for stmt in &self.p.stmts {
            st.statement(&stmt.kind);
        }
        (st.lines, st.functions)
    }
}

/// The step's lines being written, and the locals declared so far.
struct StepC<'a> {
    r: &'a Renderer<'a>,
    lines: Vec<String>,
    /// By name: a predictive design's later stage may rebind a name (Rust shadows it; here it
    /// is assigned).
    declared: HashSet<String>,
    /// The static functions the step calls, rendered before it.
    functions: Vec<String>,
}

impl StepC<'_> {
    fn l(&self, l: Local) -> String {
        local_c(self.r.p, l)
    }

    fn line(&mut self, s: impl Into<String>) {
        self.lines.push(s.into());
    }

    /// `labc_real l = v;`, or `l = v;` when `l` is already declared.
    fn define(&mut self, l: Local, value: String) {
        let name = self.l(l);
        if self.declared.insert(name.clone()) {
            self.line(format!("labc_real {name} = {value};"));
        } else {
            self.line(format!("{name} = {value};"));
        }
    }

    /// Declares `l` without a value (it is written through a pointer next).
    fn declare(&mut self, l: Local) -> String {
        let name = self.l(l);
        if self.declared.insert(name.clone()) {
            self.line(format!("labc_real {name};"));
        }
        name
    }

    fn expr(&self, id: NodeId) -> String {
        let p = self.r.p;
        program_c(p, id, self.r)
    }

    fn status(&self, name: &str) -> String {
        format!("return {}_{name};", self.r.upper)
    }

    /// One statement of the step.
    fn statement(&mut self, kind: &StmtKind) {
        let p = self.r.p;
        let up = self.r.upper.clone();
        match kind {
            StmtKind::ReadState(_)
            | StmtKind::ReadReferences { .. }
            | StmtKind::ReadAhead(_)
            | StmtKind::Recall { .. }
            | StmtKind::Period(_)
            | StmtKind::Param { .. }
            | StmtKind::PresentInputs { .. }
            | StmtKind::ReferenceRate { .. }
            | StmtKind::PreviousReference { .. }
            | StmtKind::Bound { .. }
            | StmtKind::IntegralGain { .. }
            | StmtKind::Integrate { .. }
            | StmtKind::Gain { .. } => self.read(kind),
            StmtKind::Let { .. }
            | StmtKind::Divide { .. }
            | StmtKind::PolarAngle { .. }
            | StmtKind::ChordAngle { .. }
            | StmtKind::ChordSpeed { .. }
            | StmtKind::RotationOffset { .. }
            | StmtKind::Invert { .. } => self.closed_form(kind),
            StmtKind::SingularBlock {
                det,
                unknowns,
                matrix,
                rhs,
                ..
            } => {
                let d = self.l(*det);
                let fabs = self.r.math("fabs");
                if p.no_solution == NoSolution::Best {
                    // Where the pivot vanishes, the least-squares best, flagged.
                    let solve = self.least_squares_block(unknowns, matrix, rhs);
                    self.line(format!(
                        "if (!({fabs}({d}) > LABC_PIVOT_TOLERANCE)) {{\n        clamped = true;\n        {solve}\n    }}"
                    ));
                } else {
                    self.line(format!(
                        "if (!({fabs}({d}) > LABC_PIVOT_TOLERANCE)) {{ {} }}",
                        self.status("SINGULAR")
                    ));
                }
            }
            StmtKind::LeastSquares {
                unknowns,
                matrix,
                rhs,
                ..
            } => {
                for &u in unknowns {
                    self.declare(u);
                }
                let solve = self.least_squares_block(unknowns, matrix, rhs);
                self.line(solve);
            }
            StmtKind::Extrapolate { local, now, slot } => {
                let angle = p.memory[*slot].angle;
                let z = self.l(*now);
                self.define(
                    *local,
                    format!("labc_history_extrapolate(&ctl->history[{slot}], {z}, ctl->extrapolation, {angle})"),
                );
            }
            StmtKind::Command(us) => {
                let us: Vec<String> = us.iter().map(|&u| self.l(u)).collect();
                self.line(format!(
                    "const labc_real command[{up}_NU] = {{{}}};",
                    us.join(", ")
                ));
                self.line(format!(
                    "for (i = 0; i < {up}_NU; i++) {{ if (!isfinite(command[i])) {{ {} }} }}",
                    self.status("NON_FINITE_COMMAND")
                ));
            }
            StmtKind::Remember => self.remember(),
            StmtKind::Newton {
                unknowns,
                residuals,
                jacobian,
                start,
                offset,
                ..
            } => self.newton(unknowns, residuals, jacobian, start, *offset),
            StmtKind::BoundBlock {
                unknowns,
                slots,
                matrix,
                rhs,
            } => self.bound_block(unknowns, slots, matrix, rhs),
        }
    }

    /// A statement that reads the inputs, the settings or the memory.
    fn read(&mut self, kind: &StmtKind) {
        let p = self.r.p;
        let up = self.r.upper.clone();
        match kind {
            StmtKind::ReadState(ls) => {
                self.line(format!(
                    "for (i = 0; i < {up}_NX; i++) {{ if (!isfinite(state[i])) {{ {} }} }}",
                    self.status("NON_FINITE")
                ));
                for (i, &l) in ls.iter().enumerate() {
                    self.define(l, format!("state[{i}]"));
                }
            }
            StmtKind::ReadReferences {
                now, next, accel, ..
            } => {
                let second = self.r.second();
                if !accel.is_empty() {
                    self.line(format!(
                        "for (i = 0; i < {up}_NT; i++) {{ if (!isfinite(ref_accel[i])) {{ {} }} }}",
                        self.status("NON_FINITE")
                    ));
                    for (i, &l) in accel.iter().enumerate() {
                        self.define(l, format!("ref_accel[{i}]"));
                    }
                }
                self.line(format!(
                    "for (i = 0; i < {up}_NT; i++) {{ if (!isfinite(ref_now[i]) || !isfinite({second}[i])) {{ {} }} }}",
                    self.status("NON_FINITE")
                ));
                for (i, &l) in now.iter().enumerate() {
                    self.define(l, format!("ref_now[{i}]"));
                }
                for (i, &l) in next.iter().enumerate() {
                    self.define(l, format!("{second}[{i}]"));
                }
            }
            StmtKind::ReadAhead(samples) => {
                self.line(format!(
                    "for (i = 0; i < {up}_AHEAD * {up}_NT; i++) {{ if (!isfinite(ref_ahead[i])) {{ {} }} }}",
                    self.status("NON_FINITE")
                ));
                let nt = self.r.nt();
                for (k, row) in samples.iter().enumerate() {
                    for (i, &l) in row.iter().enumerate() {
                        self.define(l, format!("ref_ahead[{}]", k * nt + i));
                    }
                }
            }
            StmtKind::Recall {
                local,
                measured,
                entry,
                angle,
            } => {
                let m = self.l(*measured);
                let v = if *angle {
                    format!("labc_unwrap_near(ctl->fifo[{entry}], {m})")
                } else {
                    format!("ctl->fifo[{entry}]")
                };
                self.define(*local, format!("ctl->fifo_valid ? {v} : {m}"));
            }
            StmtKind::Period(t) => self.define(*t, "ctl->period".into()),
            StmtKind::Param { local, param } => {
                let name = &self.r.model.params[*param];
                self.define(*local, format!("ctl->model.{name}"));
            }
            StmtKind::PresentInputs { locals, measured } => {
                for (j, &l) in locals.iter().enumerate() {
                    if *measured && self.r.measures() {
                        self.line(format!(
                            "if (measured != NULL && !isfinite(measured[{j}])) {{ {} }}",
                            self.status("NON_FINITE")
                        ));
                        self.define(
                            l,
                            format!("measured != NULL ? measured[{j}] : ctl->prev_command[{j}]"),
                        );
                    } else {
                        self.define(l, format!("ctl->prev_command[{j}]"));
                    }
                }
            }
            StmtKind::ReferenceRate { local, now, slot } => {
                let angle = p.memory[*slot].angle;
                let z = self.l(*now);
                self.define(
                    *local,
                    format!("labc_backward_rate({z}, &ctl->history[{slot}], ctl->period, {angle})"),
                );
            }
            StmtKind::PreviousReference {
                local,
                measured,
                slot,
                angle,
            } => {
                let m = self.l(*measured);
                let last = format!("ctl->history[{slot}].values[0]");
                let v = if *angle {
                    format!("labc_unwrap_near({last}, {m})")
                } else {
                    last
                };
                self.define(
                    *local,
                    format!("ctl->history[{slot}].known > 0u ? {v} : {m}"),
                );
            }
            StmtKind::Bound { local, slot } => {
                let z = self.l(*local);
                self.define(
                    *local,
                    format!(
                        "labc_clamp({z}, ctl->reference_lower[{slot}], ctl->reference_upper[{slot}])"
                    ),
                );
            }
            StmtKind::IntegralGain { local, pos, order } => {
                let f = Renderer::order_field(*order);
                self.define(*local, format!("ctl->integral.{f}[{pos}]"));
            }
            StmtKind::Integrate {
                local,
                error,
                slot,
                lower,
            } => {
                let e = self.expr(*error);
                let below = match lower {
                    Some(l) => format!("ctl->integrator[{l}]"),
                    None => e.clone(),
                };
                self.define(
                    *local,
                    format!(
                        "labc_integrate_higher(ctl->integrator[{slot}], {below}, {e}, ctl->period, ctl->integral.window, ctl->integral.limit)"
                    ),
                );
            }
            StmtKind::Gain { local, state } => {
                let g = &self.r.model.states[*state];
                self.define(*local, format!("ctl->gains.{g}"));
            }
            _ => unreachable!("not a read"),
        }
    }

    /// A closed form of the step.
    fn closed_form(&mut self, kind: &StmtKind) {
        let p = self.r.p;
        match kind {
            StmtKind::Let { local, expr } => {
                let e = self.expr(*expr);
                self.define(*local, e);
            }
            StmtKind::Divide {
                local,
                num,
                den,
                fallback,
                ..
            } => {
                let (d, n) = (self.l(*den), self.expr(*num));
                let fabs = self.r.math("fabs");
                if p.no_solution == NoSolution::Best {
                    let f = fallback.map_or_else(|| "LABC_LIT(0.0)".to_string(), |f| self.l(f));
                    let v = self.declare(*local);
                    self.line(format!(
                        "if ({fabs}({d}) > LABC_PIVOT_TOLERANCE) {{ {v} = ({n}) / {d}; }} else {{ clamped = true; {v} = {f}; }}"
                    ));
                } else {
                    self.line(format!(
                        "if (!({fabs}({d}) > LABC_PIVOT_TOLERANCE)) {{ {} }}",
                        self.status("SINGULAR")
                    ));
                    self.define(*local, format!("({n}) / {d}"));
                }
            }
            StmtKind::PolarAngle {
                local,
                p1,
                p2,
                measured,
                slot,
            }
            | StmtKind::ChordAngle {
                local,
                p1,
                p2,
                measured,
                slot,
            } => {
                let f = if matches!(kind, StmtKind::PolarAngle { .. }) {
                    "labc_polar_angle"
                } else {
                    "labc_chord_angle"
                };
                let (a, b, m) = (self.l(*p1), self.l(*p2), self.l(*measured));
                self.define(*local, format!("{f}({a}, {b}, {m}, &ctl->history[{slot}])"));
            }
            StmtKind::ChordSpeed {
                local,
                p1,
                p2,
                measured,
                half_turn,
                ..
            } => {
                let (a, b, m, h) = (
                    self.l(*p1),
                    self.l(*p2),
                    self.l(*measured),
                    self.l(*half_turn),
                );
                let v = self.declare(*local);
                self.line(format!(
                    "if (!labc_chord_speed({a}, {b}, {m}, {h}, &{v})) {{ {} }}",
                    self.status("OUT_OF_RANGE")
                ));
            }
            StmtKind::RotationOffset {
                angle,
                magnitude,
                p1,
                p2,
                lateral,
                measured,
                slot,
            } => {
                let (a, b, w, x) = (
                    self.l(*p1),
                    self.l(*p2),
                    self.l(*lateral),
                    self.l(*measured),
                );
                let s = self.declare(*magnitude);
                self.define(
                    *angle,
                    format!(
                        "labc_rotation_offset({a}, {b}, {w}, {x}, &ctl->history[{slot}], &{s})"
                    ),
                );
            }
            StmtKind::Invert {
                local,
                func,
                arg,
                measured,
                ..
            } => {
                let (h, n) = inverse_c(*func);
                let a = self.l(*arg);
                let (has, m) = match measured {
                    Some(m) => ("true".to_string(), self.l(*m)),
                    None => ("false".to_string(), "LABC_LIT(0.0)".to_string()),
                };
                let v = self.declare(*local);
                self.line(format!(
                    "{{ bool moved = false; if (!labc_invert_saturating({h}, {n}, {a}, {has}, {m}, &{v}, &moved)) {{ {} }} clamped = clamped || moved; }}",
                    self.status("OUT_OF_RANGE")
                ));
            }
            _ => unreachable!("not a closed form"),
        }
    }

    /// [`StmtKind::Newton`]: the residuals and Jacobian as a static function of the block's
    /// unknowns and the values it reads, and Levenberg–Marquardt on it from the measured values
    /// (sacrificed unknowns) or the last solution (inputs).
    fn newton(
        &mut self,
        unknowns: &[Local],
        residuals: &[NodeId],
        jacobian: &[Vec<NodeId>],
        start: &[Option<Local>],
        offset: usize,
    ) {
        let p = self.r.p;
        let n = unknowns.len();
        let name = format!("{}_block{}", self.r.prefix, self.functions.len());
        let unknown_names: Vec<String> = unknowns.iter().map(|&u| self.l(u)).collect();
        let roots: Vec<NodeId> = residuals
            .iter()
            .chain(jacobian.iter().flatten())
            .copied()
            .collect();
        // The values the block reads, by their locals' names (the unknowns apart).
        let mut read: Vec<String> = Vec::new();
        for &r in &roots {
            for v in p.arena.vars_of(r) {
                let name = local_c(p, p.local_of(v));
                if !read.contains(&name) {
                    read.push(name);
                }
            }
        }
        let captured: Vec<String> = read
            .iter()
            .filter(|v| !unknown_names.contains(v))
            .cloned()
            .collect();
        let mut f = format!(
            "/* The residuals and Jacobian of a numeric block of the step. */\nstatic void {name}(const labc_real *env, const labc_real *z, labc_real *r, labc_real *j) {{\n"
        );
        if captured.is_empty() {
            f.push_str("    (void)env;\n");
        }
        for (k, c) in captured.iter().enumerate() {
            let _ = writeln!(f, "    const labc_real {c} = env[{k}];");
        }
        for (k, u) in unknown_names.iter().enumerate() {
            if read.contains(u) {
                let _ = writeln!(f, "    const labc_real {u} = z[{k}];");
            } else {
                let _ = writeln!(f, "    (void)z[{k}];");
            }
        }
        for (i, &e) in residuals.iter().enumerate() {
            let _ = writeln!(f, "    r[{i}] = {};", self.expr(e));
        }
        for (i, row) in jacobian.iter().enumerate() {
            for (k, &e) in row.iter().enumerate() {
                let _ = writeln!(f, "    j[{}] = {};", i * n + k, self.expr(e));
            }
        }
        f.push_str("}\n\n");
        self.functions.push(f);
        let first: Vec<String> = start
            .iter()
            .enumerate()
            .map(|(k, s)| match s {
                Some(m) => self.l(*m),
                None => format!(
                    "(ctl->warm_valid ? ctl->warm[{}] : LABC_LIT(0.0))",
                    offset + k
                ),
            })
            .collect();
        for &u in unknowns {
            self.declare(u);
        }
        let env = if captured.is_empty() {
            "LABC_LIT(0.0)".to_string()
        } else {
            captured.join(", ")
        };
        let on_miss = if p.no_solution == NoSolution::Best {
            "clamped = clamped || !labc_converged;".to_string()
        } else {
            format!(
                "if (!labc_converged) {{ {} }}",
                self.status("NO_CONVERGENCE")
            )
        };
        let assign: Vec<String> = unknowns
            .iter()
            .enumerate()
            .map(|(k, &u)| format!("{} = labc_z[{k}];", self.l(u)))
            .collect();
        self.line(format!(
            "{{\n        const labc_real labc_env[{}] = {{{env}}};\n        labc_real labc_z[{n}] = {{{}}};\n        bool labc_converged = false;\n        if (!labc_levenberg_marquardt({n}, {name}, labc_env, labc_z, &labc_converged)) {{ {} }}\n        {on_miss}\n        {}\n    }}",
            captured.len().max(1),
            first.join(", "),
            self.status("NO_CONVERGENCE"),
            assign.join(" ")
        ));
    }

    /// [`StmtKind::BoundBlock`]: the block's solution kept within the decided references'
    /// bounds by the exact bounded search where it is outside them.
    fn bound_block(
        &mut self,
        unknowns: &[Local],
        slots: &[Option<usize>],
        matrix: &[Vec<NodeId>],
        rhs: &[NodeId],
    ) {
        let (nr, nc) = (rhs.len(), unknowns.len());
        let side = |field: &str, inf: &str| -> Vec<String> {
            slots
                .iter()
                .map(|s| match s {
                    Some(s) => format!("ctl->{field}[{s}]"),
                    None => inf.to_string(),
                })
                .collect()
        };
        let lower = side("reference_lower", "-(labc_real)INFINITY");
        let upper = side("reference_upper", "(labc_real)INFINITY");
        let us: Vec<String> = unknowns.iter().map(|&u| self.l(u)).collect();
        let a: Vec<String> = matrix.iter().flatten().map(|&e| self.expr(e)).collect();
        let b: Vec<String> = rhs.iter().map(|&e| self.expr(e)).collect();
        let assign: Vec<String> = us
            .iter()
            .enumerate()
            .map(|(k, u)| format!("{u} = labc_out[{k}];"))
            .collect();
        self.line(format!(
            "{{\n        const labc_real labc_zz[{nc}] = {{{}}};\n        const labc_real labc_lo[{nc}] = {{{}}};\n        const labc_real labc_hi[{nc}] = {{{}}};\n        bool labc_inside = true;\n        int labc_k;\n        for (labc_k = 0; labc_k < {nc}; labc_k++) {{ labc_inside = labc_inside && labc_zz[labc_k] >= labc_lo[labc_k] && labc_zz[labc_k] <= labc_hi[labc_k]; }}\n        if (!labc_inside) {{\n            const labc_real labc_a[{}] = {{{}}};\n            const labc_real labc_b[{nr}] = {{{}}};\n            labc_real labc_out[{nc}];\n            labc_bounded_block({nr}, {nc}, labc_a, labc_b, labc_zz, labc_lo, labc_hi, labc_out);\n            {}\n        }}\n    }}",
            us.join(", "),
            lower.join(", "),
            upper.join(", "),
            nr * nc,
            a.join(", "),
            b.join(", "),
            assign.join(" ")
        ));
    }

    /// `{ A, b; unknowns = A⁺ b }` (the unknowns declared already): a braced block that returns
    /// `SINGULAR` where the solve fails.
    fn least_squares_block(
        &mut self,
        unknowns: &[Local],
        matrix: &[Vec<NodeId>],
        rhs: &[NodeId],
    ) -> String {
        let (nr, nc) = (rhs.len(), unknowns.len());
        let a: Vec<String> = matrix.iter().flatten().map(|&e| self.expr(e)).collect();
        let b: Vec<String> = rhs.iter().map(|&e| self.expr(e)).collect();
        let assign: Vec<String> = unknowns
            .iter()
            .enumerate()
            .map(|(k, &u)| format!("{} = labc_z[{k}];", self.l(u)))
            .collect();
        format!(
            "{{\n        labc_real labc_a[{}] = {{{}}};\n        const labc_real labc_b[{nr}] = {{{}}};\n        labc_real labc_v[{}];\n        labc_real labc_s2[{nc}];\n        labc_real labc_z[{nc}];\n        if (!labc_least_squares({nr}, {nc}, labc_a, labc_b, labc_v, labc_s2, labc_z)) {{ {} }}\n        {}\n    }}",
            nr * nc,
            a.join(", "),
            b.join(", "),
            nc * nc,
            self.status("SINGULAR"),
            assign.join(" ")
        )
    }

    /// [`StmtKind::Remember`]: the memory, written only once the step has succeeded.
    fn remember(&mut self) {
        let p = self.r.p;
        let up = self.r.upper.clone();
        for (k, e) in p.fifo.iter().enumerate() {
            let v = self.l(e.source);
            self.line(format!("ctl->fifo[{k}] = {v};"));
        }
        if !p.fifo.is_empty() {
            self.line("ctl->fifo_valid = true;");
        }
        self.line(if p.saturates() {
            "ctl->clamped = clamped;"
        } else {
            "ctl->clamped = false;"
        });
        for (k, slot) in p.memory.iter().enumerate() {
            let (now, next) = (self.l(slot.now), self.l(slot.next));
            self.line(format!("labc_history_push(&ctl->history[{k}], {now});"));
            self.line(format!("ctl->last_now[{k}] = {now};"));
            self.line(format!("ctl->last_next[{k}] = {next};"));
        }
        let warm = p.warm_slots();
        for (k, u) in &warm {
            let v = self.l(*u);
            self.line(format!("ctl->warm[{k}] = {v};"));
        }
        if !warm.is_empty() {
            self.line("ctl->warm_valid = true;");
        }
        for (k, &u) in p.integrators.iter().enumerate() {
            let v = self.l(u);
            self.line(format!("ctl->integrator[{k}] = {v};"));
        }
        if !p.integrators.is_empty() {
            self.line(format!(
                "for (i = 0; i < {up}_NX; i++) {{ ctl->last_state[i] = state[i]; }}"
            ));
            self.line(format!(
                "for (i = 0; i < {up}_NU; i++) {{ ctl->last_command[i] = command[i]; }}"
            ));
            self.line("ctl->applied_pending = true;");
        }
        if p.remembers_command() {
            self.line(format!(
                "for (i = 0; i < {up}_NU; i++) {{ ctl->prev_command[i] = command[i]; }}"
            ));
        }
        self.line(format!(
            "for (i = 0; i < {up}_NU; i++) {{ u_out[i] = command[i]; }}"
        ));
    }
}

/// The C expression of a program node, its variables the step's locals.
fn program_c(p: &Program, id: NodeId, r: &Renderer<'_>) -> String {
    node_c(&p.arena, id, r, &mut |c| program_c(p, c, r), &mut |v| {
        local_c(p, p.local_of(v))
    })
}

/// The runtime's code of an inverted function, and its odd power (0 otherwise).
fn inverse_c(f: ScalarFunc) -> (&'static str, i32) {
    match f {
        ScalarFunc::Tan => ("LABC_INV_TAN", 0),
        ScalarFunc::Atan => ("LABC_INV_ATAN", 0),
        ScalarFunc::Sin => ("LABC_INV_SIN", 0),
        ScalarFunc::Asin => ("LABC_INV_ASIN", 0),
        ScalarFunc::Exp => ("LABC_INV_EXP", 0),
        ScalarFunc::Ln => ("LABC_INV_LN", 0),
        ScalarFunc::Sinh => ("LABC_INV_SINH", 0),
        ScalarFunc::Tanh => ("LABC_INV_TANH", 0),
        ScalarFunc::OddPower(n) => ("LABC_INV_ODD_POWER", n),
    }
}
