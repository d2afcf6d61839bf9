//! The controller type: its gains, constructor, settings, step functions and the `Controller`
//! implementation.

use super::*;

/// What the controller's pieces are rendered against: the names, sizes and reference
/// arguments every method of the controller shares.
struct Ctl<'a> {
    model: &'a Model,
    p: &'a Program,
    rt: TokenStream,
    name: &'a Ident,
    ctrl: Ident,
    gains_ty: Ident,
    nx: usize,
    nu: usize,
    nt: usize,
    nd: usize,
    /// The second reference argument: `reference_next`, or `reference_rate` in continuous time.
    second: Ident,
    /// The extra reference parameter of `step` (accelerations or samples ahead), its argument
    /// and its reading from a `StepInput`.
    accel_param: TokenStream,
    accel_arg: TokenStream,
    accel_input: TokenStream,
    /// `x̃`: the state with the decided sacrificed states at their last references, where the
    /// design matrix `g(x̃)` is taken (paper (26) for the unicycle; `x` for a predictive design).
    decided_into_x: TokenStream,
    /// Whether `x` must be mutable for [`Self::decided_into_x`].
    x_mut: bool,
    /// The number type.
    fl: Ident,
}

impl<'a> Ctl<'a> {
    fn new(model: &'a Model, p: &'a Program, opts: RenderOptions) -> Self {
        let rt = runtime(model, opts);
        let fl = float_ident(opts.float);
        let design = model.design.as_ref().expect("a program implies a design");
        let nt = design.tracked.len();
        let na = p.ahead();
        let (accel_param, accel_arg, accel_input) = if p.reads_accelerations() {
            (
                quote!(reference_accel: &[#fl; #nt],),
                quote!(reference_accel,),
                quote! {
                    let reference_accel = #rt::as_array::<#nt>(input.reference.accel, "reference acceleration");
                },
            )
        } else if na > 0 {
            (
                quote!(reference_ahead: &[[#fl; #nt]; #na],),
                quote!(reference_ahead,),
                quote! {
                    let reference_ahead: [[#fl; #nt]; #na] = #rt::reference_ahead::<#nt, #na>(&input.reference, self.period);
                    let reference_ahead = &reference_ahead;
                },
            )
        } else {
            Default::default()
        };
        let at_references = p.design_matrix_slots();
        let decided_idx: Vec<usize> = at_references.iter().map(|m| m.state).collect();
        let decided_slot = 0..at_references.len();
        Ctl {
            model,
            p,
            name: &model.name,
            ctrl: format_ident!("{}Controller", model.name),
            gains_ty: format_ident!("{}Gains", model.name),
            nx: model.states.len(),
            nu: model.inputs.len(),
            nt,
            nd: p.memory.len(),
            second: second_reference(p.continuous()),
            accel_param,
            accel_arg,
            accel_input,
            decided_into_x: quote!(#( x[#decided_idx] = self.last_now[#decided_slot]; )*),
            x_mut: !at_references.is_empty(),
            fl,
            rt,
        }
    }
}

/// Emits the gains struct and the controller type rendered from the program.
pub(super) fn emit_controller(
    model: &Model,
    plan: &Plan,
    p: &Program,
    opts: RenderOptions,
) -> TokenStream {
    let c = Ctl::new(model, p, opts);
    let Ctl {
        rt,
        name,
        ctrl,
        gains_ty,
        nx,
        nu,
        nt,
        nd,
        fl,
        ..
    } = &c;
    let design = model.design.as_ref().expect("a program implies a design");
    let preview = p.preview();
    let tracked_strs = name_lits(design.tracked.iter().map(|&i| &model.states[i]));
    let decided_strs = name_lits(p.memory.iter().map(|m| &model.states[m.state]));
    let integral = integral_parts(model, p, ctrl, opts);
    let default_extrapolation = match p.extrapolation {
        ExtrapolationOrder::Zero => quote!(#rt::Extrapolation::Zero),
        ExtrapolationOrder::First => quote!(#rt::Extrapolation::First),
        ExtrapolationOrder::Second => quote!(#rt::Extrapolation::Second),
        ExtrapolationOrder::Quadratic => quote!(#rt::Extrapolation::Quadratic),
    };
    let gains = gains_type(&c);
    let strukt = controller_struct(&c, plan, integral.fields);
    let constructor = constructor(&c, integral.init);
    let limits_methods = limits_methods(&c, opts);
    let settings = settings_methods(&c, integral.reset);
    let (trait_applied, inherent_applied) = applied_methods(&c);
    let steps = step_methods(&c, step_body(model, p, opts));
    let (integral_items, integral_setter) = (integral.items, integral.setter);
    let controller_trait = if opts.standalone {
        TokenStream::new()
    } else {
        controller_trait(&c, trait_applied)
    };
    quote! {
        #gains

        #strukt

        #integral_items

        #[allow(unused_variables, unused_parens, non_snake_case, clippy::all)]
        impl #ctrl {
            /// Number of states of the design model.
            pub const NX: usize = #nx;
            /// Number of inputs (the command's length).
            pub const NU: usize = #nu;
            /// State names, in state-vector order.
            pub const STATE_NAMES: [&'static str; #nx] = #name::STATE_NAMES;
            /// Input names, in command order.
            pub const INPUT_NAMES: [&'static str; #nu] = #name::INPUT_NAMES;
            /// Tracked state names, in the order of the references.
            pub const TRACKED_NAMES: [&'static str; #nt] = [#(#tracked_strs),*];
            /// Sacrificed states whose references the controller decides, in decision order.
            pub const SACRIFICED_NAMES: [&'static str; #nd] = [#(#decided_strs),*];
            /// The extrapolation order declared in the model.
            pub const DEFAULT_EXTRAPOLATION: #rt::Extrapolation = #default_extrapolation;
            /// How many samples ahead of `z_ref,n` the step reads the tracked references: 1
            /// (`z_ref,n+1`) for the per-step design, `λ₁ + 1` for a predictive one.
            pub const PREVIEW: usize = #preview;

            #constructor

            /// The design model.
            pub fn model(&self) -> &#name {
                &self.model
            }

            /// The gains.
            pub fn gains(&self) -> &#gains_ty {
                &self.gains
            }

            /// The sampling period `T`.
            pub fn period(&self) -> #fl {
                self.period
            }

            /// `z̄_ez,n` of the last successful step, in [`Self::SACRIFICED_NAMES`] order.
            pub fn sacrificed_reference(&self) -> [#fl; #nd] {
                self.last_now
            }

            /// The extrapolated `z̄_ez,n+1` of the last successful step (paper eq. (30)).
            pub fn sacrificed_reference_next(&self) -> [#fl; #nd] {
                self.last_next
            }

            #limits_methods

            #settings

            #integral_setter

            #inherent_applied

            #steps
        }

        #controller_trait
    }
}

/// The gains struct: one gain per tracked and decided sacrificed state (paper eq. (21)).
fn gains_type(c: &Ctl) -> TokenStream {
    let Ctl {
        model,
        p,
        ctrl,
        gains_ty,
        fl,
        ..
    } = c;
    let vis = &model.vis;
    let design = model.design.as_ref().expect("a program implies a design");
    let gain_fields: Vec<&Ident> = p.gain_states.iter().map(|&i| &model.states[i]).collect();
    let gain_strs = name_lits(gain_fields.iter().copied());
    let ng = gain_fields.len();
    let gain_idx = 0..ng;
    let gain_docs: Vec<String> = p
        .gain_states
        .iter()
        .map(|&i| {
            let role = if design.tracked.contains(&i) {
                "tracked"
            } else {
                "sacrificed"
            };
            format!("Gain `k` of {role} state `{}`, in [0, 1).", model.states[i])
        })
        .collect();
    let gains_doc = if p.continuous() {
        format!("Gains of [`{ctrl}`]: one per tracked and decided sacrificed state, each a rate `k > 0` in 1/s (paper eq. (9)).")
    } else {
        format!("Gains of [`{ctrl}`]: one per tracked and decided sacrificed state, each in [0, 1) (paper eq. (21)).")
    };
    quote! {
        #[doc = #gains_doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #[allow(non_snake_case)]
        #vis struct #gains_ty {
            #( #[doc = #gain_docs] pub #gain_fields: #fl, )*
        }

        impl #gains_ty {
            /// The gains' names (their states), in field order.
            pub const NAMES: [&'static str; #ng] = [#(#gain_strs),*];

            /// The same gain `k` for every state.
            pub const fn uniform(k: #fl) -> Self {
                Self { #(#gain_fields: k),* }
            }

            /// The gains in [`Self::NAMES`] order.
            pub const fn from_array(k: [#fl; #ng]) -> Self {
                Self { #(#gain_fields: k[#gain_idx]),* }
            }

            /// The gains in [`Self::NAMES`] order.
            pub const fn to_array(&self) -> [#fl; #ng] {
                [#(self.#gain_fields),*]
            }
        }
    }
}

/// The controller's struct, documented with its derivation.
fn controller_struct(c: &Ctl, plan: &Plan, integral_fields: TokenStream) -> TokenStream {
    let Ctl {
        model,
        p,
        rt,
        name,
        ctrl,
        gains_ty,
        nu,
        nd,
        fl,
        ..
    } = c;
    let vis = &model.vis;
    let (nw, nf) = (p.warm, p.fifo.len());
    let internal_doc = if p.internal.is_empty() {
        String::new()
    } else {
        let n: Vec<String> = p
            .internal
            .iter()
            .map(|&i| format!("`{}`", model.states[i]))
            .collect();
        format!(
            "Internal dynamics (measured values used): {}.",
            n.join(", ")
        )
    };
    let explain = crate::explain::explain(model, plan, p);
    let explain_lines: Vec<&str> = explain.lines().collect();
    let ctrl_doc = if p.continuous() {
        format!("Continuous-time LABC tracking controller for [`{name}`] (paper eq. (9)), evaluated at each sample, derived by `labc_model!`.")
    } else {
        format!(
            "Discrete-time ({}) LABC tracking controller for [`{name}`], derived by `labc_model!`.",
            p.discretization()
        )
    };
    quote! {
        #[doc = #ctrl_doc]
        #[doc = ""]
        #[doc = #internal_doc]
        #[doc = ""]
        #[doc = "Derivation:"]
        #[doc = "```text"]
        #(#[doc = #explain_lines])*
        #[doc = "```"]
        #[derive(Clone, Debug)]
        #vis struct #ctrl {
            model: #name,
            gains: #gains_ty,
            period: #fl,
            extrapolation: #rt::Extrapolation,
            history: [#rt::History<#fl>; #nd],
            last_now: [#fl; #nd],
            last_next: [#fl; #nd],
            warm: [#fl; #nw],
            warm_valid: bool,
            fifo: [#fl; #nf],
            fifo_valid: bool,
            prev_command: [#fl; #nu],
            clamped: bool,
            reference_lower: [#fl; #nd],
            reference_upper: [#fl; #nd],
            #integral_fields
        }
    }
}

/// `new`: the gains, parameters and period checked, the memory empty.
fn constructor(c: &Ctl, integral_init: TokenStream) -> TokenStream {
    let Ctl {
        model,
        p,
        rt,
        name,
        gains_ty,
        nu,
        nd,
        fl,
        ..
    } = c;
    let (nw, nf) = (p.warm, p.fifo.len());
    let gain_fields: Vec<&Ident> = p.gain_states.iter().map(|&i| &model.states[i]).collect();
    let gain_strs = name_lits(gain_fields.iter().copied());
    let param_strs = name_lits(&model.params);
    let params = &model.params;
    let check_gain = if p.continuous() {
        quote!(#rt::check_continuous_gain)
    } else {
        quote!(#rt::check_gain)
    };
    quote! {
            /// Builds the controller.
            ///
            /// # Errors
            /// `DesignError` when a gain is outside `[0, 1)` (or NaN), a model parameter is not
            /// finite, or the period is not finite and positive.
            pub fn new(
                model: #name,
                gains: #gains_ty,
                period: #fl,
                extrapolation: #rt::Extrapolation,
            ) -> #rt::Result<Self, #rt::DesignError> {
                #( #check_gain(#gain_strs, gains.#gain_fields)?; )*
                #( #rt::check_parameter(#param_strs, model.#params)?; )*
                #rt::check_period(period)?;
                #rt::Result::Ok(Self {
                    model,
                    gains,
                    period,
                    extrapolation,
                    history: [#rt::History::new(); #nd],
                    last_now: [0.0; #nd],
                    last_next: [0.0; #nd],
                    warm: [0.0; #nw],
                    warm_valid: false,
                    fifo: [0.0; #nf],
                    fifo_valid: false,
                    prev_command: [0.0; #nu],
                    clamped: false,
                    reference_lower: [#fl::NEG_INFINITY; #nd],
                    reference_upper: [#fl::INFINITY; #nd],
                    #integral_init
                })
            }
    }
}

/// The methods that keep the command within the actuator limits (and, in standalone source,
/// the design matrix they use).
fn limits_methods(c: &Ctl, opts: RenderOptions) -> TokenStream {
    let Ctl {
        model,
        p,
        rt,
        name,
        nx,
        nu,
        nt,
        second,
        accel_param,
        accel_arg,
        decided_into_x,
        x_mut,
        fl,
        ..
    } = c;
    let x_binding_array = if *x_mut {
        quote!(let mut x = *state;)
    } else {
        quote!(let x = *state;)
    };
    let has_limits = model.input_limits.iter().any(|l| l.is_finite());
    let within = has_limits.then(|| {
        quote! {
            /// [`Self::step`] with the command kept within the model's declared actuator
            /// limits (`|u_j| ≤ INPUT_LIMITS[j]`): where the step's command `u*` is outside
            /// them, the exact solution of `min ‖A (u − u*)‖²` over the limits, `A` the
            /// design matrix of the step (the least-squares problem the design solved, with
            /// the limits), by the exact bounded active-set search (`bounded_block`), with no
            /// allocation. For orthogonal columns of `A` this is the clipped command.
            ///
            /// # Errors
            /// As [`Self::step`].
            pub fn step_within_limits(
                &mut self,
                state: &[#fl; #nx],
                reference_now: &[#fl; #nt],
                #second: &[#fl; #nt],
                #accel_param
            ) -> #rt::Result<[#fl; #nu], #rt::StepError> {
                let u = self.step(state, reference_now, #second, #accel_arg)?;
                let upper = #name::INPUT_LIMITS;
                if u.iter().zip(&upper).all(|(v, hi)| v.abs() <= *hi) {
                    return #rt::Result::Ok(u);
                }
                let lower = upper.map(|l| -l);
                #x_binding_array
                #decided_into_x
                let a = self.model.input_matrix(&x);
                let b = a.map(|row| row.iter().zip(&u).map(|(g, v)| g * v).sum::<#fl>());
                #rt::Result::Ok(#rt::bounded_block::<_, #nx, #nu>(&a, &b, u, &lower, &upper))
            }
        }
    });
    if !opts.standalone {
        quote! {
            #within

                /// This controller with its command kept within the model's declared actuator limits
                /// (`limits { … }`, the model's `INPUT_LIMITS`) by the constrained least-squares step:
                /// `labc::core::constrain::Constrained` with the exact small-box solver. Add rate
                /// limits or linear rows with `Constrained::new` directly.
                ///
                /// # Errors
                /// `ConstraintError` when the limits are inconsistent (they are checked at compile
                /// time, so only for inputs beyond the exact solver's reach).
                pub fn constrained(self, fallback: #rt::Fallback) -> #rt::Result<#rt::Constrained<Self>, #rt::ConstraintError> {
                    #rt::Constrained::new(self, #rt::InputConstraints::symmetric(&#name::INPUT_LIMITS), fallback)
                }
        }
    } else {
        let doc = if p.lead.is_some() {
            "The design matrix `A = g(x)` of the step's problem `A u = b` at `state`: the input matrix at the measured state, where the predictive design solves its command."
        } else {
            "The design matrix `A = g(x̃)` of the step's problem `A u = b` at `state`: the input matrix with the decided sacrificed states at their last references (for the unicycle, paper eq. (26))."
        };
        quote! {
            #[doc = #doc]
            pub fn design_matrix(&self, state: &[#fl; #nx]) -> [[#fl; #nu]; #nx] {
                #x_binding_array
                #decided_into_x
                self.model.input_matrix(&x)
            }

            #within
        }
    }
}

/// The reference bounds' setter, `reset` and `clamped`.
fn settings_methods(c: &Ctl, integral_reset: TokenStream) -> TokenStream {
    let Ctl { rt, nu, nd, fl, .. } = c;
    quote! {
            /// Bounds on the decided sacrificed references, in [`Self::SACRIFICED_NAMES`] order
            /// (`±∞` for none; all unbounded until set): each decided reference is kept within
            /// its bounds before any later level uses it (the dynamic robot's `V_ez` within the
            /// speed the robot can reach). A reference that is the only unknown of its block
            /// (or a polar pair's magnitude) is clamped, which is the bounded optimum there; a
            /// block of several unknowns linear in them takes the exact bounded least-squares
            /// solution of the whole block (`labc::core::constrain::bounded_block`), a numeric
            /// block that of its problem linearised at the unbounded solution.
            ///
            /// # Errors
            /// `DesignError::InvalidReferenceBounds` for NaN or `lower > upper`.
            pub fn set_reference_bounds(&mut self, lower: [#fl; #nd], upper: [#fl; #nd]) -> #rt::Result<(), #rt::DesignError> {
                for i in 0..#nd {
                    if lower[i].is_nan() || upper[i].is_nan() || lower[i] > upper[i] {
                        return #rt::Result::Err(#rt::DesignError::InvalidReferenceBounds {
                            state: Self::SACRIFICED_NAMES[i],
                            lower: #rt::Real::to_f64(lower[i]),
                            upper: #rt::Real::to_f64(upper[i]),
                        });
                    }
                }
                self.reference_lower = lower;
                self.reference_upper = upper;
                #rt::Result::Ok(())
            }

            /// Forgets the sacrificed-reference history (and the numeric blocks' last solutions).
            pub fn reset(&mut self) {
                for h in &mut self.history {
                    h.clear();
                }
                self.warm_valid = false;
                self.fifo_valid = false;
                self.prev_command = [0.0; #nu];
                self.clamped = false;
                #integral_reset
            }

            /// Whether the last successful step took a closed form's least-squares best: a
            /// range-limited inverse (`asin`, `atanh`, `ln`, …) whose argument was outside its
            /// function's range was moved to the nearest value inside it.
            pub fn clamped(&self) -> bool {
                self.clamped
            }
    }
}

/// `applied`: the command the actuators really applied, for back-calculation and, where the
/// rule uses the previous command as u_n, as that command; the trait's method and the
/// inherent one (none when the design uses neither).
fn applied_methods(c: &Ctl) -> (Option<TokenStream>, Option<TokenStream>) {
    let Ctl {
        p,
        rt,
        ctrl,
        nu,
        fl,
        ..
    } = c;
    let remembers = p.remembers_command();
    let has_integral = !p.integrators.is_empty();
    if remembers || has_integral {
        let prev = remembers.then(|| {
            quote! {
                if applied.iter().all(|v| v.is_finite()) {
                    self.prev_command = *applied;
                }
            }
        });
        let back = has_integral.then(|| quote!(self.back_calculate(applied);));
        let mut doc = String::from(
            "Tells the controller the command the actuators really applied at its last \
             successful step (after their limits; the harness calls it through \
             `labc::Controller::applied`).",
        );
        if remembers {
            doc.push_str(
                " The trapezoidal rule then takes it as the present input `u_n` of the next \
                 step where the plant does not measure the input (instead of the command it \
                 computed).",
            );
        }
        if has_integral {
            doc.push_str(
                " Back-calculation anti-windup: the tracked displacement the difference cost on \
                 the design model, `Δz = T g_z(x_n) (u_applied − u_n)`, unwinds each first-order \
                 integral by `β Δz / K_I`, toward zero and never past it (the integral gives back \
                 its own share of the push the actuators could not deliver; it does not absorb \
                 the proportional part's). Tracked rows the inputs do not reach directly \
                 (cascades) are left alone; ignored before a step, twice for one step, or for a \
                 non-finite value.",
            );
        }
        (
            Some(quote! {
                fn applied(&mut self, applied: &[#fl]) {
                    #ctrl::applied(self, #rt::as_array::<#nu>(applied, "applied command"))
                }
            }),
            Some(quote! {
                #[doc = #doc]
                pub fn applied(&mut self, applied: &[#fl; #nu]) {
                    #prev
                    #back
                }
            }),
        )
    } else {
        (None, None)
    }
}

/// `step` and `step_measured`, whose body is the program's statements.
fn step_methods(c: &Ctl, body: Vec<TokenStream>) -> TokenStream {
    let Ctl {
        p,
        rt,
        nx,
        nu,
        nt,
        second,
        accel_param,
        accel_arg,
        fl,
        ..
    } = c;
    let na = p.ahead();
    let preview = p.preview();
    let step_doc = if na > 0 {
        format!("One control step of the predictive (lead-shifted) design: the command `u_n` from the measured state `x_n` and the tracked references `z_ref,n`, `z_ref,n+1` and `reference_ahead` = `z_ref,n+2 … z_ref,n+{preview}` (the preview the design reads, [`Self::PREVIEW`] samples ahead). Allocation-free.")
    } else if p.reads_accelerations() {
        "One control step: the command `u_n` from the measured state `x_n`, the tracked references `z_ref,n`, their rates and their accelerations (the decided references' rates come from these by the chain rule). Allocation-free.".to_string()
    } else {
        "One control step: the command `u_n` from the measured state `x_n` and the tracked references `z_ref,n`, `z_ref,n+1` (their rates in continuous time). Allocation-free.".to_string()
    };
    quote! {
            #[doc = #step_doc]
            ///
            /// # Errors
            /// `StepError` when an input is not finite or a pivot vanishes; the
            /// controller's memory is then unchanged.
            pub fn step(
                &mut self,
                state: &[#fl; #nx],
                reference_now: &[#fl; #nt],
                #second: &[#fl; #nt],
                #accel_param
            ) -> #rt::Result<[#fl; #nu], #rt::StepError> {
                self.step_measured(state, reference_now, #second, #accel_arg &[#rt::Option::None; #nu])
            }

            /// [`Self::step`] with the inputs the plant measures (the dynamic robot's actual
            /// velocities), `None` where it does not: a rule that needs the present inputs
            /// (trapezoidal) uses them instead of the previous command.
            ///
            /// # Errors
            /// As [`Self::step`], and for a non-finite measured input.
            pub fn step_measured(
                &mut self,
                state: &[#fl; #nx],
                reference_now: &[#fl; #nt],
                #second: &[#fl; #nt],
                #accel_param
                measured_inputs: &[#rt::Option<#fl>; #nu],
            ) -> #rt::Result<[#fl; #nu], #rt::StepError> {
                #(#body)*
                #rt::Result::Ok(command)
            }
    }
}

/// The `labc::Controller` implementation, through which the harness drives the controller.
fn controller_trait(c: &Ctl, trait_applied: Option<TokenStream>) -> TokenStream {
    let Ctl {
        p,
        rt,
        name,
        ctrl,
        nx,
        nu,
        nt,
        nd,
        accel_arg,
        accel_input,
        decided_into_x,
        x_mut,
        ..
    } = c;
    let second_input = if p.continuous() {
        quote!(input.reference.rate)
    } else {
        quote!(input.reference.next)
    };
    let x_binding = if *x_mut {
        quote!(let mut x = *#rt::as_array::<#nx>(state, "state");)
    } else {
        quote!(let x = *#rt::as_array::<#nx>(state, "state");)
    };
    quote! {
        impl #rt::Controller for #ctrl {
            fn state_names(&self) -> &'static [&'static str] {
                &#name::STATE_NAMES
            }
            fn input_names(&self) -> &'static [&'static str] {
                &#name::INPUT_NAMES
            }
            fn tracked_names(&self) -> &'static [&'static str] {
                &Self::TRACKED_NAMES
            }
            fn period(&self) -> f64 {
                self.period
            }
            fn reset(&mut self) {
                #ctrl::reset(self)
            }
            #trait_applied
            fn decided_names(&self) -> &'static [&'static str] {
                &Self::SACRIFICED_NAMES
            }
            fn preview(&self) -> usize {
                Self::PREVIEW
            }
            fn clamped(&self) -> bool {
                #ctrl::clamped(self)
            }
            fn set_reference_bounds(&mut self, lower: &[f64], upper: &[f64]) -> #rt::Result<(), #rt::DesignError> {
                #ctrl::set_reference_bounds(
                    self,
                    *#rt::as_array::<#nd>(lower, "lower bounds"),
                    *#rt::as_array::<#nd>(upper, "upper bounds"),
                )
            }
            fn design_matrix(&self, state: &[f64], a: &mut [f64]) -> bool {
                #x_binding
                #decided_into_x
                ::core::assert_eq!(a.len(), #nx * #nu, "design-matrix slice has the wrong length");
                for (row, out) in #name::input_matrix(&self.model, &x).iter().zip(a.chunks_mut(#nu)) {
                    out.copy_from_slice(row);
                }
                true
            }
            fn step(&mut self, input: &#rt::StepInput<'_>, command: &mut [f64]) -> #rt::Result<(), #rt::ControlError> {
                let state = #rt::as_array::<#nx>(input.state, "state");
                let now = #rt::as_array::<#nt>(input.reference.now, "reference");
                let next = #rt::as_array::<#nt>(#second_input, "reference (next or rate)");
                #accel_input
                let measured: [#rt::Option<f64>; #nu] = ::core::array::from_fn(|j| input.measured_inputs.get(j).copied().flatten());
                let u = #ctrl::step_measured(self, state, now, next, #accel_arg &measured)?;
                command.copy_from_slice(&u);
                #rt::Result::Ok(())
            }
        }
    }
}
