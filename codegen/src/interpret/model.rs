//! A plant model evaluated from its declaration: the dynamics over any scalar.

use super::*;

/// `ẋ = f(x) + g(x) u`.
pub(super) fn dynamics<S: Scalar>(
    d: &Dynamics,
    params: &[S],
    x: &[S],
    u: &[S],
    dx: &mut [S],
    vals: &mut [S],
    regs: &mut [S],
) {
    assert!(
        x.len() == d.nx && u.len() == d.nu && dx.len() == d.nx,
        "state, input or derivative slice has the wrong length"
    );
    d.bind(x, params, vals);
    for (&v, &u) in d.input_vars.iter().zip(u) {
        vals[v as usize] = u;
    }
    d.eval_into(&d.rhs, vals, regs, dx);
}

/// A declared model's dynamics `ẋ = f(x) + g(x) u`, interpreted (the true plant of a
/// simulation, or the design model of a closed-loop analysis).
#[derive(Clone, Debug)]
pub struct InterpretedModel<S: Scalar = f64> {
    dynamics: Arc<Dynamics>,
    states: Vec<&'static str>,
    inputs: Vec<&'static str>,
    params: Vec<&'static str>,
    values: Vec<S>,
    vals: RefCell<(Vec<S>, Vec<S>)>,
}

impl<S: Scalar> InterpretedModel<S> {
    /// The dynamics of `model` with its parameters `params` (in declaration order).
    ///
    /// # Errors
    /// [`SetupError::Count`] for the wrong number of parameters, [`SetupError::Design`] for a
    /// non-finite one.
    pub fn new(model: &Model, params: &[f64]) -> Result<Self, SetupError> {
        let names = |v: &[syn::Ident]| -> Vec<&'static str> {
            v.iter().map(|i| intern(&i.to_string())).collect()
        };
        let param_names = names(&model.params);
        count("parameters", param_names.len(), params.len())?;
        check_params(&param_names, params)?;
        let d = Dynamics::new(model);
        let zero = S::from_f64(0.0);
        let vals = RefCell::new((vec![zero; d.vars], vec![zero; d.tape.ins.len()]));
        Ok(InterpretedModel {
            dynamics: Arc::new(d),
            states: names(&model.states),
            inputs: names(&model.inputs),
            params: param_names,
            values: params.iter().map(|&p| S::from_f64(p)).collect(),
            vals,
        })
    }

    /// The state names.
    pub fn state_names(&self) -> &[&'static str] {
        &self.states
    }

    /// The input names.
    pub fn input_names(&self) -> &[&'static str] {
        &self.inputs
    }

    /// The parameter names.
    pub fn param_names(&self) -> &[&'static str] {
        &self.params
    }

    /// `ẋ = f(x) + g(x) u`.
    ///
    /// # Panics
    /// When a slice's length does not match the model.
    pub fn derivative(&self, x: &[S], u: &[S], dx: &mut [S]) {
        let mut guard = self.vals.borrow_mut();
        let (vals, regs) = &mut *guard;
        dynamics(&self.dynamics, &self.values, x, u, dx, vals, regs);
    }

    /// `f(x)`.
    ///
    /// # Panics
    /// When a slice's length does not match the model.
    pub fn drift(&self, x: &[S], f: &mut [S]) {
        let d = &self.dynamics;
        let mut guard = self.vals.borrow_mut();
        let (vals, regs) = &mut *guard;
        d.bind(x, &self.values, vals);
        d.eval_into(&d.f, vals, regs, f);
    }

    /// `g(x)`, row-major (`n × m`).
    pub fn input_matrix(&self, x: &[S], g: &mut [S]) {
        let d = &self.dynamics;
        let mut guard = self.vals.borrow_mut();
        let (vals, regs) = &mut *guard;
        d.bind(x, &self.values, vals);
        d.eval_into(&d.g, vals, regs, g);
    }
}

/// Residuals and Jacobian (row-major) of a numeric block at a point, into the slices.
pub(super) type Residuals<'f> = &'f dyn Fn(&[f64], &mut [f64], &mut [f64]);
