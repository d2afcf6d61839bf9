//! The controller's `step`: the program's statements rendered one after the other, and the
//! integral action's parts.

use super::*;

/// The body of `step`: one group of tokens per statement of the program.
pub(super) fn step_body(model: &Model, p: &Program, opts: RenderOptions) -> Vec<TokenStream> {
    let rt = runtime(model, opts);
    let design = model.design.as_ref().expect("a program implies a design");
    let nt = design.tracked.len();
    let mut out = Vec::new();
    if p.saturates() {
        // Set by a range-limited inverse that took its least-squares best.
        out.push(quote!(let mut clamped = false;));
    }
    let mut last_note = String::new();
    for s in &p.stmts {
        if opts.notes {
            let text = crate::explain::provenance_text(&s.provenance);
            if text != last_note {
                let lit = lit_str(&text);
                out.push(quote!(__labc_note!(#lit);));
                last_note = text;
            }
        }
        let l = |l: &Local| local_ident(p, *l);
        out.push(match &s.kind {
            StmtKind::ReadState(ls) => {
                let ls: Vec<Ident> = ls.iter().map(l).collect();
                quote! {
                    for (i, v) in state.iter().enumerate() {
                        if !v.is_finite() {
                            return #rt::Result::Err(#rt::StepError::NonFinite { what: "state", name: Self::STATE_NAMES[i], value: *v });
                        }
                    }
                    let [#(#ls),*] = *state;
                }
            }
            StmtKind::ReadReferences {
                now,
                next,
                rates,
                accel,
            } => {
                let second = second_reference(*rates);
                let what = if *rates { "reference rate" } else { "reference (next)" };
                let now: Vec<Ident> = now.iter().map(l).collect();
                let next: Vec<Ident> = next.iter().map(l).collect();
                let accel = (!accel.is_empty()).then(|| {
                    let a: Vec<Ident> = accel.iter().map(l).collect();
                    quote! {
                        for i in 0..#nt {
                            if !reference_accel[i].is_finite() {
                                return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference acceleration", name: Self::TRACKED_NAMES[i], value: reference_accel[i] });
                            }
                        }
                        let [#(#a),*] = *reference_accel;
                    }
                });
                quote! {
                    #accel
                    for i in 0..#nt {
                        if !reference_now[i].is_finite() {
                            return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference", name: Self::TRACKED_NAMES[i], value: reference_now[i] });
                        }
                        if !#second[i].is_finite() {
                            return #rt::Result::Err(#rt::StepError::NonFinite { what: #what, name: Self::TRACKED_NAMES[i], value: #second[i] });
                        }
                    }
                    let [#(#now),*] = *reference_now;
                    let [#(#next),*] = *#second;
                }
            }
            StmtKind::ReadAhead(samples) => {
                let na = samples.len();
                let rows: Vec<TokenStream> = samples
                    .iter()
                    .enumerate()
                    .map(|(k, row)| {
                        let ls: Vec<Ident> = row.iter().map(l).collect();
                        quote!(let [#(#ls),*] = reference_ahead[#k];)
                    })
                    .collect();
                quote! {
                    for k in 0..#na {
                        for i in 0..#nt {
                            if !reference_ahead[k][i].is_finite() {
                                return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference (ahead)", name: Self::TRACKED_NAMES[i], value: reference_ahead[k][i] });
                            }
                        }
                    }
                    #(#rows)*
                }
            }
            StmtKind::Recall {
                local,
                measured,
                entry,
                angle,
            } => {
                let (z, m) = (l(local), l(measured));
                let v = if *angle {
                    quote!(#rt::unwrap_near(self.fifo[#entry], #m))
                } else {
                    quote!(self.fifo[#entry])
                };
                quote!(let #z: f64 = if self.fifo_valid { #v } else { #m };)
            }
            StmtKind::Period(t) => {
                let t = l(t);
                quote!(let #t: f64 = self.period;)
            }
            StmtKind::Param { local, param } => {
                let m = l(local);
                let f = &model.params[*param];
                quote!(let #m: f64 = self.model.#f;)
            }
            StmtKind::PresentInputs { locals, measured } => {
                let lets: Vec<TokenStream> = locals
                    .iter()
                    .enumerate()
                    .map(|(j, u)| {
                        let u = l(u);
                        quote! {
                            let #u: f64 = match measured_inputs[#j] {
                                #rt::Option::Some(v) if #measured => {
                                    if !v.is_finite() {
                                        return #rt::Result::Err(#rt::StepError::NonFinite { what: "measured input", name: Self::INPUT_NAMES[#j], value: v });
                                    }
                                    v
                                }
                                _ => self.prev_command[#j],
                            };
                        }
                    })
                    .collect();
                quote!(#(#lets)*)
            }
            StmtKind::ReferenceRate { local, now, slot } => {
                let (r, z) = (l(local), l(now));
                let angle = p.memory[*slot].angle;
                quote!(let #r: f64 = #rt::backward_rate(#z, self.history[#slot].last(), self.period, #angle);)
            }
            StmtKind::PreviousReference {
                local,
                measured,
                slot,
                angle,
            } => {
                let (z, m) = (l(local), l(measured));
                let v = if *angle {
                    quote!(#rt::unwrap_near(v, #m))
                } else {
                    quote!(v)
                };
                quote! {
                    let #z: f64 = match self.history[#slot].last() {
                        #rt::Option::Some(v) => #v,
                        #rt::Option::None => #m,
                    };
                }
            }
            StmtKind::Bound { local, slot } => {
                let z = l(local);
                quote! {
                    let #z: f64 = if #z < self.reference_lower[#slot] {
                        self.reference_lower[#slot]
                    } else if #z > self.reference_upper[#slot] {
                        self.reference_upper[#slot]
                    } else {
                        #z
                    };
                }
            }
            StmtKind::BoundBlock {
                unknowns,
                slots,
                matrix,
                rhs,
            } => {
                let (nr, nc) = (rhs.len(), unknowns.len());
                let us: Vec<Ident> = unknowns.iter().map(l).collect();
                let side = |field: &str, inf: TokenStream| -> Vec<TokenStream> {
                    let field = Ident::new(field, Span::call_site());
                    slots
                        .iter()
                        .map(|s| match s {
                            Some(s) => quote!(self.#field[#s]),
                            None => inf.clone(),
                        })
                        .collect()
                };
                let lower = side("reference_lower", quote!(f64::NEG_INFINITY));
                let upper = side("reference_upper", quote!(f64::INFINITY));
                let (a, b) = system_tokens(p, matrix, rhs);
                quote! {
                    let [#(#us),*]: [f64; #nc] = {
                        let z: [f64; #nc] = [#(#us),*];
                        let lower: [f64; #nc] = [#(#lower),*];
                        let upper: [f64; #nc] = [#(#upper),*];
                        if z.iter().zip(&lower).zip(&upper).all(|((v, lo), hi)| v >= lo && v <= hi) {
                            z
                        } else {
                            #rt::bounded_block::<_, #nr, #nc>(&[#(#a),*], &[#(#b),*], z, &lower, &upper)
                        }
                    };
                }
            }
            StmtKind::IntegralGain { local, pos, order } => {
                let k = l(local);
                let field = integral_field(*order);
                quote!(let #k: f64 = self.integral.#field[#pos];)
            }
            StmtKind::Integrate {
                local,
                error,
                slot,
                lower,
            } => {
                let u = l(local);
                let e = program_expr(p, *error);
                match lower {
                    None => quote! {
                        let #u: f64 = #rt::integrate(
                            self.integrator[#slot],
                            #e,
                            self.period,
                            self.integral.window,
                            self.integral.limit,
                        );
                    },
                    Some(lower) => quote! {
                        let #u: f64 = #rt::integrate_higher(
                            self.integrator[#slot],
                            self.integrator[#lower],
                            #e,
                            self.period,
                            self.integral.window,
                            self.integral.limit,
                        );
                    },
                }
            }
            StmtKind::Gain { local, state } => {
                let k = l(local);
                let f = &model.states[*state];
                quote!(let #k: f64 = self.gains.#f;)
            }
            StmtKind::Let { local, expr } => {
                let v = l(local);
                let e = program_expr(p, *expr);
                quote!(let #v: f64 = #e;)
            }
            StmtKind::Divide {
                local,
                num,
                den,
                fallback,
                row,
            } => {
                let (v, d) = (l(local), l(den));
                let n = program_expr(p, *num);
                if p.no_solution == crate::model::NoSolution::Best {
                    let f = match fallback {
                        Some(f) => {
                            let f = l(f);
                            quote!(#f)
                        }
                        None => quote!(0.0),
                    };
                    quote! {
                        let #v: f64 = if #d.abs() > #rt::PIVOT_EPS {
                            (#n) / #d
                        } else {
                            clamped = true;
                            #f
                        };
                    }
                } else {
                    let row = lit_str(&format!("der({})", model.states[*row]));
                    quote! {
                        if !(#d.abs() > #rt::PIVOT_EPS) {
                            return #rt::Result::Err(#rt::StepError::Singular { row: #row });
                        }
                        let #v: f64 = (#n) / #d;
                    }
                }
            }
            StmtKind::PolarAngle {
                local,
                p1,
                p2,
                measured,
                slot,
            } => {
                let (q, p1, p2, m) = (l(local), l(p1), l(p2), l(measured));
                quote!(let #q: f64 = #rt::polar_angle(#p1, #p2, #m, self.history[#slot].last());)
            }
            StmtKind::ChordAngle {
                local,
                p1,
                p2,
                measured,
                slot,
            } => {
                let (q, p1, p2, m) = (l(local), l(p1), l(p2), l(measured));
                quote!(let #q: f64 = #rt::chord_angle(#p1, #p2, #m, self.history[#slot].last());)
            }
            StmtKind::ChordSpeed {
                local,
                p1,
                p2,
                measured,
                half_turn,
                row,
            } => {
                let (v, p1, p2, m, h) = (l(local), l(p1), l(p2), l(measured), l(half_turn));
                let row = lit_str(&format!("der({})", model.states[*row]));
                quote! {
                    let #v: f64 = match #rt::chord_speed(#p1, #p2, #m, #h) {
                        #rt::Option::Some(v) => v,
                        #rt::Option::None => return #rt::Result::Err(#rt::StepError::OutOfRange { row: #row }),
                    };
                }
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
                let (q, m, p1, p2, w, x) =
                    (l(angle), l(magnitude), l(p1), l(p2), l(lateral), l(measured));
                quote!(let (#q, #m): (f64, f64) = #rt::rotation_offset(#p1, #p2, #w, #x, self.history[#slot].last());)
            }
            StmtKind::Invert {
                local,
                func,
                arg,
                measured,
                row,
            } => {
                let (v, a) = (l(local), l(arg));
                let h = inverse_tokens(&rt, *func);
                let m = match measured {
                    Some(m) => {
                        let m = l(m);
                        quote!(#rt::Option::Some(#m))
                    }
                    None => quote!(#rt::Option::None),
                };
                let row = lit_str(&format!("der({})", model.states[*row]));
                quote! {
                    let #v: f64 = match #rt::invert_saturating(#h, #a, #m) {
                        #rt::Option::Some((v, moved)) => {
                            clamped |= moved;
                            v
                        }
                        #rt::Option::None => return #rt::Result::Err(#rt::StepError::OutOfRange { row: #row }),
                    };
                }
            }
            StmtKind::Newton {
                unknowns,
                residuals,
                jacobian,
                start,
                offset,
                row,
            } => {
                let n = unknowns.len();
                let us: Vec<Ident> = unknowns.iter().map(l).collect();
                let idx: Vec<usize> = (0..n).collect();
                let warm: Vec<usize> = (0..n).map(|k| offset + k).collect();
                // Sacrificed unknowns start at their measured values (the branch nearest them),
                // inputs at the previous solution (0 at the first step).
                let first: Vec<TokenStream> = start
                    .iter()
                    .zip(&warm)
                    .map(|(s, w)| match s {
                        Some(m) => {
                            let m = l(m);
                            quote!(#m)
                        }
                        None => quote!(if self.warm_valid { self.warm[#w] } else { 0.0 }),
                    })
                    .collect();
                let r: Vec<TokenStream> = residuals.iter().map(|&e| program_expr(p, e)).collect();
                let j: Vec<TokenStream> = jacobian
                    .iter()
                    .map(|row| {
                        let row: Vec<TokenStream> = row.iter().map(|&e| program_expr(p, e)).collect();
                        quote!([#(#row),*])
                    })
                    .collect();
                let row = lit_str(&format!("der({})", model.states[*row]));
                let solve = if p.no_solution == crate::model::NoSolution::Best {
                    // Where there is no exact solution, the least-squares best it reached,
                    // flagged.
                    quote! {
                        match #rt::levenberg_marquardt_best::<_, #n>(
                            start,
                            |z: &[f64; #n]| {
                                #( let #us: f64 = z[#idx]; )*
                                ([#(#r),*], [#(#j),*])
                            },
                            #rt::SolveOptions::DEFAULT,
                        ) {
                            #rt::Result::Ok(s) => {
                                clamped |= !s.converged;
                                s.z
                            }
                            #rt::Result::Err(_) => return #rt::Result::Err(#rt::StepError::NoConvergence { row: #row }),
                        }
                    }
                } else {
                    quote! {
                        match #rt::levenberg_marquardt::<_, #n>(
                            start,
                            |z: &[f64; #n]| {
                                #( let #us: f64 = z[#idx]; )*
                                ([#(#r),*], [#(#j),*])
                            },
                            #rt::SolveOptions::DEFAULT,
                        ) {
                            #rt::Result::Ok(z) => z,
                            #rt::Result::Err(_) => return #rt::Result::Err(#rt::StepError::NoConvergence { row: #row }),
                        }
                    }
                };
                quote! {
                    let start: [f64; #n] = [#(#first),*];
                    let solved: [f64; #n] = #solve;
                    #( let #us: f64 = solved[#idx]; )*
                }
            }
            StmtKind::LeastSquares {
                unknowns,
                matrix,
                rhs,
                row,
            } => {
                let (nr, nc) = (rhs.len(), unknowns.len());
                let us: Vec<Ident> = unknowns.iter().map(l).collect();
                let idx: Vec<usize> = (0..nc).collect();
                let (a, b) = system_tokens(p, matrix, rhs);
                let row = lit_str(&format!("der({})", model.states[*row]));
                quote! {
                    let solved: [f64; #nc] = match #rt::least_squares::<_, #nr, #nc>([#(#a),*], [#(#b),*]) {
                        #rt::Option::Some(z) => z,
                        #rt::Option::None => return #rt::Result::Err(#rt::StepError::Singular { row: #row }),
                    };
                    #( let #us: f64 = solved[#idx]; )*
                }
            }
            StmtKind::SingularBlock {
                det,
                unknowns,
                matrix,
                rhs,
                row,
            } => {
                let (nr, nc) = (rhs.len(), unknowns.len());
                let us: Vec<Ident> = unknowns.iter().map(l).collect();
                let d = l(det);
                let (a, b) = system_tokens(p, matrix, rhs);
                let row = lit_str(&format!("der({})", model.states[*row]));
                let singular = quote!(#rt::StepError::Singular { row: #row });
                if p.no_solution == crate::model::NoSolution::Best {
                    quote! {
                        let [#(#us),*]: [f64; #nc] = if #d.abs() > #rt::PIVOT_EPS {
                            [#(#us),*]
                        } else {
                            clamped = true;
                            match #rt::least_squares::<_, #nr, #nc>([#(#a),*], [#(#b),*]) {
                                #rt::Option::Some(z) => z,
                                #rt::Option::None => return #rt::Result::Err(#singular),
                            }
                        };
                    }
                } else {
                    quote! {
                        if !(#d.abs() > #rt::PIVOT_EPS) {
                            return #rt::Result::Err(#singular);
                        }
                    }
                }
            }
            StmtKind::Extrapolate { local, now, slot } => {
                let (n, z) = (l(local), l(now));
                let angle = p.memory[*slot].angle;
                quote!(let #n: f64 = self.history[#slot].extrapolate(#z, self.extrapolation, #angle);)
            }
            StmtKind::Command(us) => {
                let us: Vec<Ident> = us.iter().map(l).collect();
                quote! {
                    let command: [f64; Self::NU] = [#(#us),*];
                    for (j, v) in command.iter().enumerate() {
                        if !v.is_finite() {
                            return #rt::Result::Err(#rt::StepError::NonFiniteCommand { input: Self::INPUT_NAMES[j] });
                        }
                    }
                }
            }
            StmtKind::Remember => {
                let now: Vec<Ident> = p.memory.iter().map(|m| l(&m.now)).collect();
                let next: Vec<Ident> = p.memory.iter().map(|m| l(&m.next)).collect();
                let slots = 0..p.memory.len();
                let (wi, wv): (Vec<usize>, Vec<Ident>) =
                    p.warm_slots().iter().map(|(i, u)| (*i, l(u))).unzip();
                let valid = (!wi.is_empty()).then(|| quote!(self.warm_valid = true;));
                let ints: Vec<Ident> = p.integrators.iter().map(l).collect();
                let integrators = (!ints.is_empty()).then(|| {
                    quote! {
                        self.integrator = [#(#ints),*];
                        self.last_state = *state;
                        self.last_command = command;
                        self.applied_pending = true;
                    }
                });
                let command = p.remembers_command().then(|| quote!(self.prev_command = command;));
                let fifo = (!p.fifo.is_empty()).then(|| {
                    let src: Vec<Ident> = p.fifo.iter().map(|e| l(&e.source)).collect();
                    quote! {
                        self.fifo = [#(#src),*];
                        self.fifo_valid = true;
                    }
                });
                let clamped = if p.saturates() {
                    quote!(self.clamped = clamped;)
                } else {
                    quote!(self.clamped = false;)
                };
                quote! {
                    #fifo
                    #clamped
                    #( self.history[#slots].push(#now); )*
                    self.last_now = [#(#now),*];
                    self.last_next = [#(#next),*];
                    #( self.warm[#wi] = #wv; )*
                    #valid
                    #integrators
                    #command
                }
            }
        });
    }
    out
}

/// The integral-action pieces of a controller (empty without integral action): the gains type,
/// the fields, their initial values, the reset and the setter that validates the poles.
pub(super) fn integral_parts(
    model: &Model,
    p: &Program,
    ctrl: &Ident,
    opts: RenderOptions,
) -> (
    TokenStream,
    TokenStream,
    TokenStream,
    TokenStream,
    TokenStream,
) {
    if p.integrators.is_empty() {
        return Default::default();
    }
    let rt = runtime(model, opts);
    let design = model.design.as_ref().expect("a program implies a design");
    let nt = design.tracked.len();
    let vis = &model.vis;
    let ty = format_ident!("{}IntegralGains", model.name);
    let tracked_fields: Vec<&Ident> = design.tracked.iter().map(|&i| &model.states[i]).collect();
    let idx = 0..nt;
    let q = p.integral_order;
    let ni = nt * q;
    let doc = if q == 1 {
        format!(
            "Integral action of [`{ctrl}`], paper eq. (37): `K_I` per tracked state (in \
             `TRACKED_NAMES` order) and the anti-windup: the integral is frozen while the tracked \
             error exceeds `window` and clamped to `±limit`."
        )
    } else {
        format!(
            "Integral action of order {q} of [`{ctrl}`] (paper eq. (37) and its repeated sums \
             `U^(j)_n+1 = U^(j)_n + T U^(j−1)_n`): the gains `K_1 … K_{q}` per tracked state (in \
             `TRACKED_NAMES` order) and the anti-windup: every integral is frozen while the \
             tracked error exceeds `window` and clamped to `±limit`."
        )
    };
    let orders: Vec<Ident> = (1..=q).map(integral_field).collect();
    let higher: Vec<&Ident> = orders[1..].iter().collect();
    let order_docs: Vec<String> = (1..=q)
        .map(|j| format!("`K_{j}` (order {j}) per tracked state."))
        .collect();
    let items = quote! {
        #[doc = #doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #vis struct #ty {
            #( #[doc = #order_docs] pub #orders: [f64; #nt], )*
            /// The integrals only accumulate while `|e| ≤ window`.
            pub window: f64,
            /// `|U| ≤ limit`.
            pub limit: f64,
            /// Back-calculation gain `β ∈ [0, 1]` (0: off): when the controller is told the
            /// command the actuators really applied, the first-order integral moves by `β` times
            /// the tracked displacement the difference cost, over `K_I`.
            pub back_calculation: f64,
        }

        impl #ty {
            /// The same first-order `K_I` for every tracked state (higher orders 0), integrating
            /// while `|e| ≤ window`, no clamp, full back-calculation (`β = 1`).
            pub const fn uniform(ki: f64, window: f64) -> Self {
                Self { ki: [ki; #nt], #( #higher: [0.0; #nt], )* window, limit: f64::INFINITY, back_calculation: 1.0 }
            }
        }
    };
    let nx = model.states.len();
    let nu = model.inputs.len();
    let fields = quote! {
        integral: #ty,
        integrator: [f64; #ni],
        last_state: [f64; #nx],
        last_command: [f64; #nu],
        applied_pending: bool,
    };
    let init = quote! {
        integral: #ty { #( #orders: [0.0; #nt], )* window: f64::INFINITY, limit: f64::INFINITY, back_calculation: 0.0 },
        integrator: [0.0; #ni],
        last_state: [0.0; #nx],
        last_command: [0.0; #nu],
        applied_pending: false,
    };
    let reset = quote! {
        self.integrator = [0.0; #ni];
        self.applied_pending = false;
    };
    let tracked_idx: Vec<usize> = design.tracked.clone();
    let first_slots: Vec<usize> = (0..nt).map(|pos| pos * q).collect();
    let pos_idx = 0..nt;
    let checks = if q == 1 {
        quote! {
            #( #rt::check_integral(Self::TRACKED_NAMES[#idx], self.gains.#tracked_fields, integral.ki[#idx], self.period)?; )*
        }
    } else {
        let per_state = tracked_fields.iter().enumerate().map(|(i, f)| {
            quote! {
                #rt::check_integral_orders(Self::TRACKED_NAMES[#i], self.gains.#f, &[#(integral.#orders[#i]),*], self.period)?;
            }
        });
        quote!(#(#per_state)*)
    };
    let (poles, layout) = if q == 1 {
        (
            "a `K_I` puts an error pole of `z² − (1 + k − K_I T) z + k` outside the unit circle",
            "one per tracked state",
        )
    } else {
        (
            "the gains of a tracked state put a root of `z (z − 1)^q − k (z − 1)^q + z Σ_j K_j T^j (z − 1)^(q − j)` outside the unit circle",
            "per tracked state its orders 1 … q",
        )
    };
    let set_doc = format!(
        "Sets the integral action (off until set: every gain 0) and clears the integrators.\n\n\
         # Errors\n`DesignError` when {poles}, or `window` or `limit` is not positive."
    );
    let get_doc = format!("The integrators `U_n`, {layout}.");
    let setter = quote! {
        #[doc = #set_doc]
        pub fn set_integral(&mut self, integral: #ty) -> #rt::Result<(), #rt::DesignError> {
            #checks
            #rt::check_anti_windup("window", integral.window)?;
            #rt::check_anti_windup("limit", integral.limit)?;
            #rt::check_back_calculation(integral.back_calculation)?;
            self.integral = integral;
            self.integrator = [0.0; #ni];
            self.applied_pending = false;
            #rt::Result::Ok(())
        }

        /// Back-calculation anti-windup, from the command the actuators really applied at the
        /// last successful step (see `applied`).
        fn back_calculate(&mut self, applied: &[f64; #nu]) {
            if !::core::mem::take(&mut self.applied_pending) || self.integral.back_calculation == 0.0 {
                return;
            }
            if !applied.iter().all(|v| v.is_finite()) {
                return;
            }
            let g = self.model.input_matrix(&self.last_state);
            let mut du = [0.0; #nu];
            for j in 0..#nu {
                du[j] = applied[j] - self.last_command[j];
            }
            #(
                {
                    let mut dz = 0.0;
                    for j in 0..#nu {
                        dz += g[#tracked_idx][j] * du[j];
                    }
                    let dz = self.period * dz;
                    let ki = self.integral.ki[#pos_idx];
                    if ki != 0.0 && dz.is_finite() {
                        self.integrator[#first_slots] = #rt::back_calculate(
                            self.integrator[#first_slots],
                            self.integral.back_calculation * dz / ki,
                        );
                    }
                }
            )*
        }

        #[doc = #get_doc]
        pub fn integrator(&self) -> [f64; #ni] {
            self.integrator
        }

        /// The integral action in use (every gain 0 until [`Self::set_integral`]).
        pub fn integral_gains(&self) -> #ty {
            self.integral
        }
    };
    (fields, items, init, reset, setter)
}

/// The field of the integral gains of order `j`: `ki`, `ki2`, `ki3`.
pub(super) fn integral_field(j: usize) -> Ident {
    if j == 1 {
        Ident::new("ki", Span::call_site())
    } else {
        format_ident!("ki{}", j)
    }
}

/// The name of `step`'s third argument: the next references, or their rates in continuous time.
pub(super) fn second_reference(rates: bool) -> Ident {
    Ident::new(
        if rates {
            "reference_rate"
        } else {
            "reference_next"
        },
        Span::call_site(),
    )
}

/// The runtime's name of an inverted function.
pub(super) fn inverse_tokens(rt: &TokenStream, f: ScalarFunc) -> TokenStream {
    match f {
        ScalarFunc::Tan => quote!(#rt::Inverse::Tan),
        ScalarFunc::Atan => quote!(#rt::Inverse::Atan),
        ScalarFunc::Sin => quote!(#rt::Inverse::Sin),
        ScalarFunc::Asin => quote!(#rt::Inverse::Asin),
        ScalarFunc::Exp => quote!(#rt::Inverse::Exp),
        ScalarFunc::Ln => quote!(#rt::Inverse::Ln),
        ScalarFunc::Sinh => quote!(#rt::Inverse::Sinh),
        ScalarFunc::Tanh => quote!(#rt::Inverse::Tanh),
        ScalarFunc::OddPower(n) => quote!(#rt::Inverse::OddPower(#n)),
    }
}
