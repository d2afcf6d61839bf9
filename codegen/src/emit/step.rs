//! The controller's `step`: the program's statements rendered one after the other, and the
//! integral action's parts.

use super::*;

/// The body of `step`: one group of tokens per statement of the program.
pub(super) fn step_body(model: &Model, p: &Program, opts: RenderOptions) -> Vec<TokenStream> {
    let design = model.design.as_ref().expect("a program implies a design");
    let step = Step {
        model,
        p,
        rt: runtime(model, opts),
        nt: design.tracked.len(),
        float: opts.float,
        fl: float_ident(opts.float),
    };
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
        out.push(step.statement(&s.kind));
    }
    out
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

/// What each statement is rendered against.
struct Step<'a> {
    model: &'a Model,
    p: &'a Program,
    rt: TokenStream,
    nt: usize,
    float: Float,
    fl: Ident,
}

impl Step<'_> {
    /// One statement's tokens.
    fn statement(&self, kind: &StmtKind) -> TokenStream {
        match kind {
            StmtKind::ReadState(ls) => self.read_state(ls),
            StmtKind::ReadReferences {
                now,
                next,
                rates,
                accel,
            } => self.read_references(now, next, *rates, accel),
            StmtKind::ReadAhead(samples) => self.read_ahead(samples),
            StmtKind::Recall {
                local,
                measured,
                entry,
                angle,
            } => self.recall(*local, *measured, *entry, *angle),
            StmtKind::Period(t) => self.period(*t),
            StmtKind::Param { local, param } => self.param(*local, *param),
            StmtKind::PresentInputs { locals, measured } => self.present_inputs(locals, *measured),
            StmtKind::ReferenceRate { local, now, slot } => {
                self.reference_rate(*local, *now, *slot)
            }
            StmtKind::PreviousReference {
                local,
                measured,
                slot,
                angle,
            } => self.previous_reference(*local, *measured, *slot, *angle),
            StmtKind::Bound { local, slot } => self.bound(*local, *slot),
            StmtKind::BoundBlock {
                unknowns,
                slots,
                matrix,
                rhs,
            } => self.bound_block(unknowns, slots, matrix, rhs),
            StmtKind::IntegralGain { local, pos, order } => {
                self.integral_gain(*local, *pos, *order)
            }
            StmtKind::Integrate {
                local,
                error,
                slot,
                lower,
            } => self.integrate(*local, *error, *slot, *lower),
            StmtKind::Gain { local, state } => self.gain(*local, *state),
            StmtKind::Let { local, expr } => self.let_(*local, *expr),
            StmtKind::Divide {
                local,
                num,
                den,
                fallback,
                row,
            } => self.divide(*local, *num, *den, *fallback, *row),
            StmtKind::PolarAngle {
                local,
                p1,
                p2,
                measured,
                slot,
            } => self.heading("polar_angle", *local, (*p1, *p2), *measured, *slot),
            StmtKind::ChordAngle {
                local,
                p1,
                p2,
                measured,
                slot,
            } => self.heading("chord_angle", *local, (*p1, *p2), *measured, *slot),
            StmtKind::ChordSpeed {
                local,
                p1,
                p2,
                measured,
                half_turn,
                row,
            } => self.chord_speed(*local, *p1, *p2, *measured, *half_turn, *row),
            StmtKind::RotationOffset {
                angle,
                magnitude,
                p1,
                p2,
                lateral,
                measured,
                slot,
            } => self.rotation_offset(*angle, *magnitude, *p1, *p2, *lateral, *measured, *slot),
            StmtKind::Invert {
                local,
                func,
                arg,
                measured,
                row,
            } => self.invert(*local, *func, *arg, *measured, *row),
            StmtKind::Newton {
                unknowns,
                residuals,
                jacobian,
                start,
                offset,
                row,
            } => self.newton(unknowns, residuals, jacobian, start, *offset, *row),
            StmtKind::LeastSquares {
                unknowns,
                matrix,
                rhs,
                row,
            } => self.least_squares(unknowns, matrix, rhs, *row),
            StmtKind::SingularBlock {
                det,
                unknowns,
                matrix,
                rhs,
                row,
            } => self.singular_block(*det, unknowns, matrix, rhs, *row),
            StmtKind::Extrapolate { local, now, slot } => self.extrapolate(*local, *now, *slot),
            StmtKind::Command(us) => self.command(us),
            StmtKind::Remember => self.remember(),
        }
    }

    /// [`StmtKind::ReadState`].
    fn read_state(&self, ls: &[Local]) -> TokenStream {
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let ls: Vec<Ident> = ls.iter().map(l).collect();
        quote! {
            for (i, v) in state.iter().enumerate() {
                if !v.is_finite() {
                    return #rt::Result::Err(#rt::StepError::NonFinite { what: "state", name: Self::STATE_NAMES[i], value: #rt::Real::to_f64(*v) });
                }
            }
            let [#(#ls),*] = *state;
        }
    }

    /// [`StmtKind::ReadReferences`].
    fn read_references(
        &self,
        now: &[Local],
        next: &[Local],
        rates: bool,
        accel: &[Local],
    ) -> TokenStream {
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let nt = self.nt;
        let second = second_reference(rates);
        let what = if rates {
            "reference rate"
        } else {
            "reference (next)"
        };
        let now: Vec<Ident> = now.iter().map(l).collect();
        let next: Vec<Ident> = next.iter().map(l).collect();
        let accel = (!accel.is_empty()).then(|| {
            let a: Vec<Ident> = accel.iter().map(l).collect();
            quote! {
                for i in 0..#nt {
                    if !reference_accel[i].is_finite() {
                        return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference acceleration", name: Self::TRACKED_NAMES[i], value: #rt::Real::to_f64(reference_accel[i]) });
                    }
                }
                let [#(#a),*] = *reference_accel;
            }
        });
        quote! {
            #accel
            for i in 0..#nt {
                if !reference_now[i].is_finite() {
                    return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference", name: Self::TRACKED_NAMES[i], value: #rt::Real::to_f64(reference_now[i]) });
                }
                if !#second[i].is_finite() {
                    return #rt::Result::Err(#rt::StepError::NonFinite { what: #what, name: Self::TRACKED_NAMES[i], value: #rt::Real::to_f64(#second[i]) });
                }
            }
            let [#(#now),*] = *reference_now;
            let [#(#next),*] = *#second;
        }
    }

    /// [`StmtKind::ReadAhead`].
    fn read_ahead(&self, samples: &[Vec<Local>]) -> TokenStream {
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let nt = self.nt;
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
                        return #rt::Result::Err(#rt::StepError::NonFinite { what: "reference (ahead)", name: Self::TRACKED_NAMES[i], value: #rt::Real::to_f64(reference_ahead[k][i]) });
                    }
                }
            }
            #(#rows)*
        }
    }

    /// [`StmtKind::Recall`].
    fn recall(&self, local: Local, measured: Local, entry: usize, angle: bool) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let (z, m) = (l(&local), l(&measured));
        let v = if angle {
            quote!(#rt::unwrap_near(self.fifo[#entry], #m))
        } else {
            quote!(self.fifo[#entry])
        };
        quote!(let #z: #fl = if self.fifo_valid { #v } else { #m };)
    }

    /// [`StmtKind::Period`].
    fn period(&self, t: Local) -> TokenStream {
        let fl = &self.fl;
        let l = |l: &Local| local_ident(self.p, *l);
        let t = l(&t);
        quote!(let #t: #fl = self.period;)
    }

    /// [`StmtKind::Param`].
    fn param(&self, local: Local, param: usize) -> TokenStream {
        let fl = &self.fl;
        let l = |l: &Local| local_ident(self.p, *l);
        let model = self.model;
        let m = l(&local);
        let f = &model.params[param];
        quote!(let #m: #fl = self.model.#f;)
    }

    /// [`StmtKind::PresentInputs`].
    fn present_inputs(&self, locals: &[Local], measured: bool) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let lets: Vec<TokenStream> = locals
            .iter()
            .enumerate()
            .map(|(j, u)| {
                let u = l(u);
                quote! {
                    let #u: #fl = match measured_inputs[#j] {
                        #rt::Option::Some(v) if #measured => {
                            if !v.is_finite() {
                                return #rt::Result::Err(#rt::StepError::NonFinite { what: "measured input", name: Self::INPUT_NAMES[#j], value: #rt::Real::to_f64(v) });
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

    /// [`StmtKind::ReferenceRate`].
    fn reference_rate(&self, local: Local, now: Local, slot: usize) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
        let (r, z) = (l(&local), l(&now));
        let angle = p.memory[slot].angle;
        quote!(let #r: #fl = #rt::backward_rate(#z, self.history[#slot].last(), self.period, #angle);)
    }

    /// [`StmtKind::PreviousReference`].
    fn previous_reference(
        &self,
        local: Local,
        measured: Local,
        slot: usize,
        angle: bool,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let (z, m) = (l(&local), l(&measured));
        let v = if angle {
            quote!(#rt::unwrap_near(v, #m))
        } else {
            quote!(v)
        };
        quote! {
            let #z: #fl = match self.history[#slot].last() {
                #rt::Option::Some(v) => #v,
                #rt::Option::None => #m,
            };
        }
    }

    /// [`StmtKind::Bound`].
    fn bound(&self, local: Local, slot: usize) -> TokenStream {
        let fl = &self.fl;
        let l = |l: &Local| local_ident(self.p, *l);
        let z = l(&local);
        quote! {
            let #z: #fl = if #z < self.reference_lower[#slot] {
                self.reference_lower[#slot]
            } else if #z > self.reference_upper[#slot] {
                self.reference_upper[#slot]
            } else {
                #z
            };
        }
    }

    /// [`StmtKind::BoundBlock`].
    fn bound_block(
        &self,
        unknowns: &[Local],
        slots: &[Option<usize>],
        matrix: &[Vec<NodeId>],
        rhs: &[NodeId],
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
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
        let lower = side("reference_lower", quote!(#fl::NEG_INFINITY));
        let upper = side("reference_upper", quote!(#fl::INFINITY));
        let (a, b) = system_tokens(p, matrix, rhs, self.float);
        quote! {
            let [#(#us),*]: [#fl; #nc] = {
                let z: [#fl; #nc] = [#(#us),*];
                let lower: [#fl; #nc] = [#(#lower),*];
                let upper: [#fl; #nc] = [#(#upper),*];
                if z.iter().zip(&lower).zip(&upper).all(|((v, lo), hi)| v >= lo && v <= hi) {
                    z
                } else {
                    #rt::bounded_block::<_, #nr, #nc>(&[#(#a),*], &[#(#b),*], z, &lower, &upper)
                }
            };
        }
    }

    /// [`StmtKind::IntegralGain`].
    fn integral_gain(&self, local: Local, pos: usize, order: usize) -> TokenStream {
        let fl = &self.fl;
        let l = |l: &Local| local_ident(self.p, *l);
        let k = l(&local);
        let field = integral_field(order);
        quote!(let #k: #fl = self.integral.#field[#pos];)
    }

    /// [`StmtKind::Integrate`].
    fn integrate(
        &self,
        local: Local,
        error: NodeId,
        slot: usize,
        lower: Option<usize>,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
        let u = l(&local);
        let e = program_expr(p, error, self.float);
        match lower {
            None => quote! {
                let #u: #fl = #rt::integrate(
                    self.integrator[#slot],
                    #e,
                    self.period,
                    self.integral.window,
                    self.integral.limit,
                );
            },
            Some(lower) => quote! {
                let #u: #fl = #rt::integrate_higher(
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

    /// [`StmtKind::Gain`].
    fn gain(&self, local: Local, state: usize) -> TokenStream {
        let fl = &self.fl;
        let l = |l: &Local| local_ident(self.p, *l);
        let model = self.model;
        let k = l(&local);
        let f = &model.states[state];
        quote!(let #k: #fl = self.gains.#f;)
    }

    /// [`StmtKind::Let`].
    fn let_(&self, local: Local, expr: NodeId) -> TokenStream {
        let fl = &self.fl;
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
        let v = l(&local);
        let e = program_expr(p, expr, self.float);
        quote!(let #v: #fl = #e;)
    }

    /// [`StmtKind::Divide`].
    fn divide(
        &self,
        local: Local,
        num: NodeId,
        den: Local,
        fallback: Option<Local>,
        row: usize,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
        let model = self.model;
        let (v, d) = (l(&local), l(&den));
        let n = program_expr(p, num, self.float);
        if p.no_solution == crate::model::NoSolution::Best {
            let f = match fallback {
                Some(f) => {
                    let f = l(&f);
                    quote!(#f)
                }
                None => quote!(0.0),
            };
            quote! {
                let #v: #fl = if #d.abs() > <#fl as #rt::Real>::PIVOT_TOLERANCE {
                    (#n) / #d
                } else {
                    clamped = true;
                    #f
                };
            }
        } else {
            let row = lit_str(&format!("der({})", model.states[row]));
            quote! {
                if !(#d.abs() > <#fl as #rt::Real>::PIVOT_TOLERANCE) {
                    return #rt::Result::Err(#rt::StepError::Singular { row: #row });
                }
                let #v: #fl = (#n) / #d;
            }
        }
    }

    /// [`StmtKind::PolarAngle`] and [`StmtKind::ChordAngle`]: the heading the runtime's `func`
    /// (`polar_angle` or `chord_angle`) takes from the pair, on the branch nearest the measured
    /// angle, held from the last step while the pair vanishes.
    fn heading(
        &self,
        func: &str,
        local: Local,
        (p1, p2): (Local, Local),
        measured: Local,
        slot: usize,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let func = Ident::new(func, Span::call_site());
        let l = |l: &Local| local_ident(self.p, *l);
        let (q, p1, p2, m) = (l(&local), l(&p1), l(&p2), l(&measured));
        quote!(let #q: #fl = #rt::#func(#p1, #p2, #m, self.history[#slot].last());)
    }

    /// [`StmtKind::ChordSpeed`].
    fn chord_speed(
        &self,
        local: Local,
        p1: Local,
        p2: Local,
        measured: Local,
        half_turn: Local,
        row: usize,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let model = self.model;
        let (v, p1, p2, m, h) = (l(&local), l(&p1), l(&p2), l(&measured), l(&half_turn));
        let row = lit_str(&format!("der({})", model.states[row]));
        quote! {
            let #v: #fl = match #rt::chord_speed(#p1, #p2, #m, #h) {
                #rt::Option::Some(v) => v,
                #rt::Option::None => return #rt::Result::Err(#rt::StepError::OutOfRange { row: #row }),
            };
        }
    }

    /// [`StmtKind::RotationOffset`].
    #[allow(clippy::too_many_arguments)] // one parameter per field of the statement
    fn rotation_offset(
        &self,
        angle: Local,
        magnitude: Local,
        p1: Local,
        p2: Local,
        lateral: Local,
        measured: Local,
        slot: usize,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let (q, m, p1, p2, w, x) = (
            l(&angle),
            l(&magnitude),
            l(&p1),
            l(&p2),
            l(&lateral),
            l(&measured),
        );
        quote!(let (#q, #m): (#fl, #fl) = #rt::rotation_offset(#p1, #p2, #w, #x, self.history[#slot].last());)
    }

    /// [`StmtKind::Invert`].
    fn invert(
        &self,
        local: Local,
        func: ScalarFunc,
        arg: Local,
        measured: Option<Local>,
        row: usize,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let model = self.model;
        let (v, a) = (l(&local), l(&arg));
        let h = inverse_tokens(rt, func);
        let m = match measured {
            Some(m) => {
                let m = l(&m);
                quote!(#rt::Option::Some(#m))
            }
            None => quote!(#rt::Option::None),
        };
        let row = lit_str(&format!("der({})", model.states[row]));
        quote! {
            let #v: #fl = match #rt::invert_saturating(#h, #a, #m) {
                #rt::Option::Some((v, moved)) => {
                    clamped |= moved;
                    v
                }
                #rt::Option::None => return #rt::Result::Err(#rt::StepError::OutOfRange { row: #row }),
            };
        }
    }

    /// [`StmtKind::Newton`].
    fn newton(
        &self,
        unknowns: &[Local],
        residuals: &[NodeId],
        jacobian: &[Vec<NodeId>],
        start: &[Option<Local>],
        offset: usize,
        row: usize,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
        let model = self.model;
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
        let r: Vec<TokenStream> = residuals
            .iter()
            .map(|&e| program_expr(p, e, self.float))
            .collect();
        let j: Vec<TokenStream> = jacobian
            .iter()
            .map(|row| {
                let row: Vec<TokenStream> = row
                    .iter()
                    .map(|&e| program_expr(p, e, self.float))
                    .collect();
                quote!([#(#row),*])
            })
            .collect();
        let row = lit_str(&format!("der({})", model.states[row]));
        let solve = if p.no_solution == crate::model::NoSolution::Best {
            // Where there is no exact solution, the least-squares best it reached,
            // flagged.
            quote! {
                match #rt::levenberg_marquardt_best::<_, #n>(
                    start,
                    |z: &[#fl; #n]| {
                        #( let #us: #fl = z[#idx]; )*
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
                    |z: &[#fl; #n]| {
                        #( let #us: #fl = z[#idx]; )*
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
            let start: [#fl; #n] = [#(#first),*];
            let solved: [#fl; #n] = #solve;
            #( let #us: #fl = solved[#idx]; )*
        }
    }

    /// [`StmtKind::LeastSquares`].
    fn least_squares(
        &self,
        unknowns: &[Local],
        matrix: &[Vec<NodeId>],
        rhs: &[NodeId],
        row: usize,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
        let model = self.model;
        let (nr, nc) = (rhs.len(), unknowns.len());
        let us: Vec<Ident> = unknowns.iter().map(l).collect();
        let idx: Vec<usize> = (0..nc).collect();
        let (a, b) = system_tokens(p, matrix, rhs, self.float);
        let row = lit_str(&format!("der({})", model.states[row]));
        quote! {
            let solved: [#fl; #nc] = match #rt::least_squares::<_, #nr, #nc>([#(#a),*], [#(#b),*]) {
                #rt::Option::Some(z) => z,
                #rt::Option::None => return #rt::Result::Err(#rt::StepError::Singular { row: #row }),
            };
            #( let #us: #fl = solved[#idx]; )*
        }
    }

    /// [`StmtKind::SingularBlock`].
    fn singular_block(
        &self,
        det: Local,
        unknowns: &[Local],
        matrix: &[Vec<NodeId>],
        rhs: &[NodeId],
        row: usize,
    ) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
        let model = self.model;
        let (nr, nc) = (rhs.len(), unknowns.len());
        let us: Vec<Ident> = unknowns.iter().map(l).collect();
        let d = l(&det);
        let (a, b) = system_tokens(p, matrix, rhs, self.float);
        let row = lit_str(&format!("der({})", model.states[row]));
        let singular = quote!(#rt::StepError::Singular { row: #row });
        if p.no_solution == crate::model::NoSolution::Best {
            quote! {
                let [#(#us),*]: [#fl; #nc] = if #d.abs() > <#fl as #rt::Real>::PIVOT_TOLERANCE {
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
                if !(#d.abs() > <#fl as #rt::Real>::PIVOT_TOLERANCE) {
                    return #rt::Result::Err(#singular);
                }
            }
        }
    }

    /// [`StmtKind::Extrapolate`].
    fn extrapolate(&self, local: Local, now: Local, slot: usize) -> TokenStream {
        let fl = &self.fl;
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
        let (n, z) = (l(&local), l(&now));
        let angle = p.memory[slot].angle;
        quote!(let #n: #fl = self.history[#slot].extrapolate(#z, self.extrapolation, #angle);)
    }

    /// [`StmtKind::Command`].
    fn command(&self, us: &[Local]) -> TokenStream {
        let fl = &self.fl;
        let rt = &self.rt;
        let l = |l: &Local| local_ident(self.p, *l);
        let us: Vec<Ident> = us.iter().map(l).collect();
        quote! {
            let command: [#fl; Self::NU] = [#(#us),*];
            for (j, v) in command.iter().enumerate() {
                if !v.is_finite() {
                    return #rt::Result::Err(#rt::StepError::NonFiniteCommand { input: Self::INPUT_NAMES[j] });
                }
            }
        }
    }

    /// [`StmtKind::Remember`].
    fn remember(&self) -> TokenStream {
        let l = |l: &Local| local_ident(self.p, *l);
        let p = self.p;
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
        let command = p
            .remembers_command()
            .then(|| quote!(self.prev_command = command;));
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
}
