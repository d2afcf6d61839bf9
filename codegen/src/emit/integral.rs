//! The integral action's parts of a controller (paper eq. (37)): its gains type, the fields,
//! their initial values, the reset and the setter that validates the poles.

use super::*;

/// The integral-action pieces of a controller, each spliced where the controller type needs it
/// (all empty without integral action).
#[derive(Default)]
pub(super) struct IntegralParts {
    /// The controller's fields.
    pub fields: TokenStream,
    /// The gains type.
    pub items: TokenStream,
    /// The fields' initial values.
    pub init: TokenStream,
    /// What `reset` clears.
    pub reset: TokenStream,
    /// `set_integral`, the back-calculation, and the getters.
    pub setter: TokenStream,
}

/// The integral-action pieces of a controller (empty without integral action).
pub(super) fn integral_parts(
    model: &Model,
    p: &Program,
    ctrl: &Ident,
    opts: RenderOptions,
) -> IntegralParts {
    if p.integrators.is_empty() {
        return IntegralParts::default();
    }
    let design = model.design.as_ref().expect("a program implies a design");
    let nt = design.tracked.len();
    let ty = format_ident!("{}IntegralGains", model.name);
    let fl = float_ident(opts.float);
    let q = p.integral_order;
    let ni = nt * q;
    let orders: Vec<Ident> = (1..=q).map(integral_field).collect();
    let nx = model.states.len();
    let nu = model.inputs.len();
    let fields = quote! {
        integral: #ty,
        integrator: [#fl; #ni],
        last_state: [#fl; #nx],
        last_command: [#fl; #nu],
        applied_pending: bool,
    };
    let init = quote! {
        integral: #ty { #( #orders: [0.0; #nt], )* window: #fl::INFINITY, limit: #fl::INFINITY, back_calculation: 0.0 },
        integrator: [0.0; #ni],
        last_state: [0.0; #nx],
        last_command: [0.0; #nu],
        applied_pending: false,
    };
    let reset = quote! {
        self.integrator = [0.0; #ni];
        self.applied_pending = false;
    };
    IntegralParts {
        fields,
        items: integral_gains_type(model, p, ctrl, (&ty, &fl)),
        init,
        reset,
        setter: integral_methods(model, p, &ty, opts),
    }
}

/// The integral gains type: `K_1 … K_q` per tracked state and the anti-windup settings.
fn integral_gains_type(
    model: &Model,
    p: &Program,
    ctrl: &Ident,
    (ty, fl): (&Ident, &Ident),
) -> TokenStream {
    let design = model.design.as_ref().expect("a program implies a design");
    let nt = design.tracked.len();
    let vis = &model.vis;
    let q = p.integral_order;
    let orders: Vec<Ident> = (1..=q).map(integral_field).collect();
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
    let higher: Vec<&Ident> = orders[1..].iter().collect();
    let order_docs: Vec<String> = (1..=q)
        .map(|j| format!("`K_{j}` (order {j}) per tracked state."))
        .collect();
    quote! {
        #[doc = #doc]
        #[derive(Clone, Copy, Debug, PartialEq)]
        #vis struct #ty {
            #( #[doc = #order_docs] pub #orders: [#fl; #nt], )*
            /// The integrals only accumulate while `|e| ≤ window`.
            pub window: #fl,
            /// `|U| ≤ limit`.
            pub limit: #fl,
            /// Back-calculation gain `β ∈ [0, 1]` (0: off): when the controller is told the
            /// command the actuators really applied, the first-order integral moves by `β` times
            /// the tracked displacement the difference cost, over `K_I`.
            pub back_calculation: #fl,
        }

        impl #ty {
            /// The same first-order `K_I` for every tracked state (higher orders 0), integrating
            /// while `|e| ≤ window`, no clamp, full back-calculation (`β = 1`).
            pub const fn uniform(ki: #fl, window: #fl) -> Self {
                Self { ki: [ki; #nt], #( #higher: [0.0; #nt], )* window, limit: #fl::INFINITY, back_calculation: 1.0 }
            }
        }
    }
}

/// `set_integral` (which validates the error poles), the back-calculation anti-windup and the
/// getters.
fn integral_methods(model: &Model, p: &Program, ty: &Ident, opts: RenderOptions) -> TokenStream {
    let rt = runtime(model, opts);
    let fl = float_ident(opts.float);
    let design = model.design.as_ref().expect("a program implies a design");
    let nt = design.tracked.len();
    let nu = model.inputs.len();
    let q = p.integral_order;
    let ni = nt * q;
    let orders: Vec<Ident> = (1..=q).map(integral_field).collect();
    let tracked_fields: Vec<&Ident> = design.tracked.iter().map(|&i| &model.states[i]).collect();
    let idx = 0..nt;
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
    quote! {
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
        fn back_calculate(&mut self, applied: &[#fl; #nu]) {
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
        pub fn integrator(&self) -> [#fl; #ni] {
            self.integrator
        }

        /// The integral action in use (every gain 0 until [`Self::set_integral`]).
        pub fn integral_gains(&self) -> #ty {
            self.integral
        }
    }
}
