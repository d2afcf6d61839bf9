//! The interpreter's step: the program's statements executed in order, and the solves of its
//! blocks (least squares, bounded, numeric), differentiated for a dual number.

use super::*;

impl<S: Scalar> Interpreter<S> {
    pub(super) fn set(&mut self, code: &Code, l: Local, v: S) {
        for &var in &code.aliases[l.0 as usize] {
            self.vals[var as usize] = v;
        }
    }

    pub(super) fn value(&self, code: &Code, l: Local) -> S {
        self.vals[code.local_var[l.0 as usize] as usize]
    }

    pub(super) fn run(
        &mut self,
        code: &Code,
        state: &[S],
        (now, next, accel, ahead): (&[S], &[S], &[S], &[S]),
        measured_inputs: &[Option<S>],
    ) -> Result<(), StepError> {
        let p = &code.program;
        let tape = &code.tape;
        self.clamping = false;
        for (s, seg) in p.stmts.iter().zip(&code.segs) {
            match &s.kind {
                StmtKind::ReadState(ls) => self.read_state(code, ls, state)?,
                StmtKind::ReadReferences {
                    now: ln,
                    next: lx,
                    accel: la,
                    rates,
                } => self.read_references(code, (ln, lx, la), (now, next, accel), *rates)?,
                StmtKind::ReadAhead(samples) => self.read_ahead(code, samples, ahead)?,
                StmtKind::Recall { .. }
                | StmtKind::PreviousReference { .. }
                | StmtKind::ReferenceRate { .. }
                | StmtKind::Extrapolate { .. } => self.remembered(code, &s.kind),
                StmtKind::Period(l) => self.set(code, *l, self.period),
                StmtKind::Param { local, param } => self.set(code, *local, self.params[*param]),
                StmtKind::PresentInputs { locals, measured } => {
                    self.present_inputs(code, locals, *measured, measured_inputs)?
                }
                StmtKind::BoundBlock {
                    unknowns, slots, ..
                } => self.bound_block(code, seg, unknowns, slots)?,
                StmtKind::Bound { local, slot } => {
                    let v = self.value(code, *local).clamp(
                        S::from_f64(self.reference_bounds.0[*slot]),
                        S::from_f64(self.reference_bounds.1[*slot]),
                    );
                    self.set(code, *local, v);
                }
                StmtKind::IntegralGain { .. } | StmtKind::Integrate { .. } => {
                    self.integral(code, seg, &s.kind)
                }
                StmtKind::Gain { local, state } => {
                    let k = p
                        .gain_states
                        .iter()
                        .position(|g| g == state)
                        .map(|i| self.gains[i])
                        .expect("a gain of the program");
                    self.set(code, *local, k);
                }
                StmtKind::Let { local, .. } => {
                    tape.eval(seg, &self.vals, &mut self.regs);
                    let v = tape.root(seg, 0, &self.regs);
                    self.set(code, *local, v);
                }
                StmtKind::Divide {
                    local,
                    den,
                    fallback,
                    row,
                    ..
                } => self.divide(code, seg, *local, *den, *fallback, *row)?,
                StmtKind::PolarAngle { .. }
                | StmtKind::ChordAngle { .. }
                | StmtKind::ChordSpeed { .. }
                | StmtKind::RotationOffset { .. }
                | StmtKind::Invert { .. } => self.geometry(code, &s.kind)?,
                StmtKind::Newton {
                    unknowns,
                    start,
                    offset,
                    row,
                    ..
                } => self.newton(code, seg, unknowns, start, *offset, *row)?,
                StmtKind::SingularBlock {
                    det, unknowns, row, ..
                } => self.singular_block(code, seg, *det, unknowns, *row)?,
                StmtKind::LeastSquares { unknowns, row, .. } => {
                    self.least_squares(code, seg, unknowns, *row)?;
                }
                StmtKind::Command(us) => self.command(code, us)?,
                StmtKind::Remember => self.remember(code, state),
            }
        }
        Ok(())
    }

    /// The geometric statements and the saturating inverses: one call of the runtime function each.
    fn geometry(&mut self, code: &Code, kind: &StmtKind) -> Result<(), StepError> {
        match kind {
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
                let heading = if matches!(kind, StmtKind::PolarAngle { .. }) {
                    rt::polar_angle::<S>
                } else {
                    rt::chord_angle::<S>
                };
                let get = |l: &Local| self.value(code, *l);
                let prev = self.history[*slot].last();
                let q = heading(get(p1), get(p2), get(measured), prev);
                self.set(code, *local, q);
            }
            StmtKind::ChordSpeed {
                local,
                p1,
                p2,
                measured,
                half_turn,
                row,
            } => {
                let get = |l: &Local| self.value(code, *l);
                let v = rt::chord_speed(get(p1), get(p2), get(measured), get(half_turn)).ok_or(
                    StepError::OutOfRange {
                        row: code.row_names[*row],
                    },
                )?;
                self.set(code, *local, v);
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
                let get = |l: &Local| self.value(code, *l);
                let (q, s) = rt::rotation_offset(
                    get(p1),
                    get(p2),
                    get(lateral),
                    get(measured),
                    self.history[*slot].last(),
                );
                self.set(code, *angle, q);
                self.set(code, *magnitude, s);
            }
            StmtKind::Invert {
                local,
                func,
                arg,
                measured,
                row,
            } => {
                let y = self.value(code, *arg);
                let at = measured.map(|l| self.value(code, l));
                let (v, moved) =
                    rt::invert_saturating(inverse(*func), y, at).ok_or(StepError::OutOfRange {
                        row: code.row_names[*row],
                    })?;
                self.clamping |= moved;
                self.set(code, *local, v);
            }
            _ => unreachable!("not a statement of this group"),
        }
        Ok(())
    }

    /// The statements that read what earlier steps remembered.
    fn remembered(&mut self, code: &Code, kind: &StmtKind) {
        let p = &code.program;
        match kind {
            StmtKind::Recall {
                local,
                measured,
                entry,
                angle,
            } => {
                let m = self.value(code, *measured);
                let v = if self.fifo_valid {
                    let v = self.fifo[*entry];
                    if *angle {
                        rt::unwrap_near(v, m)
                    } else {
                        v
                    }
                } else {
                    m
                };
                self.set(code, *local, v);
            }
            StmtKind::ReferenceRate { local, now, slot } => {
                let z = self.value(code, *now);
                let angle = p.memory[*slot].angle;
                let r = rt::backward_rate(z, self.history[*slot].last(), self.period, angle);
                self.set(code, *local, r);
            }
            StmtKind::PreviousReference {
                local,
                measured,
                slot,
                angle,
            } => {
                let m = self.value(code, *measured);
                let v = match self.history[*slot].last() {
                    Some(v) if *angle => rt::unwrap_near(v, m),
                    Some(v) => v,
                    None => m,
                };
                self.set(code, *local, v);
            }
            StmtKind::Extrapolate { local, now, slot } => {
                let z = self.value(code, *now);
                let angle = p.memory[*slot].angle;
                let v = self.history[*slot].extrapolate(z, self.extrapolation, angle);
                self.set(code, *local, v);
            }
            _ => unreachable!("not a statement of this group"),
        }
    }

    /// The integral action's gains and integrators.
    fn integral(&mut self, code: &Code, seg: &Seg, kind: &StmtKind) {
        let p = &code.program;
        let tape = &code.tape;
        match kind {
            StmtKind::IntegralGain { local, pos, order } => {
                let q = p.integral_order;
                self.set(code, *local, self.integral_gains[pos * q + order - 1]);
            }
            StmtKind::Integrate {
                local, slot, lower, ..
            } => {
                tape.eval(seg, &self.vals, &mut self.regs);
                let e = tape.root(seg, 0, &self.regs);
                let (window, limit) = (self.window, self.limit);
                let below = lower.map_or(e, |l| self.integrator[l]);
                let u = rt::integrate_higher(
                    self.integrator[*slot],
                    below,
                    e,
                    self.period,
                    S::from_f64(window),
                    S::from_f64(limit),
                );
                self.set(code, *local, u);
            }
            _ => unreachable!("not a statement of this group"),
        }
    }

    /// Reads the measured state ([`StmtKind::ReadState`]).
    fn read_state(&mut self, code: &Code, ls: &[Local], state: &[S]) -> Result<(), StepError> {
        assert_eq!(state.len(), ls.len(), "state slice has the wrong length");
        for ((&l, &v), &name) in ls.iter().zip(state).zip(&code.states) {
            if !v.is_finite() {
                return Err(StepError::NonFinite {
                    what: "state",
                    name,
                    value: v.re(),
                });
            }
            self.set(code, l, v);
        }
        Ok(())
    }

    /// Reads the references now, next (or their rate) and their accelerations ([`StmtKind::ReadReferences`]).
    fn read_references(
        &mut self,
        code: &Code,
        (ln, lx, la): (&[Local], &[Local], &[Local]),
        (now, next, accel): (&[S], &[S], &[S]),
        rates: bool,
    ) -> Result<(), StepError> {
        assert_eq!(now.len(), ln.len(), "reference slice has the wrong length");
        assert_eq!(next.len(), lx.len(), "reference slice has the wrong length");
        assert_eq!(
            accel.len(),
            la.len(),
            "this design reads {} reference accelerations (step_with_accel)",
            la.len()
        );
        let names = &code.tracked_names;
        for ((&l, &v), &name) in la.iter().zip(accel).zip(names) {
            if !v.is_finite() {
                return Err(StepError::NonFinite {
                    what: "reference acceleration",
                    name,
                    value: v.re(),
                });
            }
            self.set(code, l, v);
        }
        let second = if rates {
            "reference rate"
        } else {
            "reference (next)"
        };
        for (ls, vs, what) in [(ln, now, "reference"), (lx, next, second)] {
            for ((&l, &v), &name) in ls.iter().zip(vs).zip(names) {
                if !v.is_finite() {
                    return Err(StepError::NonFinite {
                        what,
                        name,
                        value: v.re(),
                    });
                }
                self.set(code, l, v);
            }
        }
        Ok(())
    }

    /// Reads the references further ahead ([`StmtKind::ReadAhead`]).
    fn read_ahead(
        &mut self,
        code: &Code,
        samples: &[Vec<Local>],
        ahead: &[S],
    ) -> Result<(), StepError> {
        let nt = code.tracked_names.len();
        assert_eq!(
            ahead.len(),
            samples.len() * nt,
            "this design reads {} reference samples ahead (step_ahead_into)",
            samples.len()
        );
        for (k, row) in samples.iter().enumerate() {
            for (i, &l) in row.iter().enumerate() {
                let v = ahead[k * nt + i];
                if !v.is_finite() {
                    return Err(StepError::NonFinite {
                        what: "reference (ahead)",
                        name: code.tracked_names[i],
                        value: v.re(),
                    });
                }
                self.set(code, l, v);
            }
        }
        Ok(())
    }

    /// The present inputs: measured where the plant measures them, else the previous command ([`StmtKind::PresentInputs`]).
    fn present_inputs(
        &mut self,
        code: &Code,
        locals: &[Local],
        measured: bool,
        measured_inputs: &[Option<S>],
    ) -> Result<(), StepError> {
        for (j, &l) in locals.iter().enumerate() {
            let v = match measured_inputs.get(j).copied().flatten() {
                Some(v) if measured => {
                    if !v.is_finite() {
                        return Err(StepError::NonFinite {
                            what: "measured input",
                            name: code.inputs[j],
                            value: v.re(),
                        });
                    }
                    v
                }
                _ => self.prev_command[j],
            };
            self.set(code, l, v);
        }
        Ok(())
    }

    /// A closed-form quotient, guarded by its pivot ([`StmtKind::Divide`]).
    fn divide(
        &mut self,
        code: &Code,
        seg: &Seg,
        local: Local,
        den: Local,
        fallback: Option<Local>,
        row: usize,
    ) -> Result<(), StepError> {
        let tape = &code.tape;
        let d = self.value(code, den);
        // NaN fails the test too.
        let v = if d
            .re()
            .abs()
            .partial_cmp(&<f64 as labc_core::Real>::PIVOT_TOLERANCE)
            == Some(std::cmp::Ordering::Greater)
        {
            tape.eval(seg, &self.vals, &mut self.regs);
            tape.root(seg, 0, &self.regs) / d
        } else if code.program.no_solution == crate::model::NoSolution::Error || self.strict_pivots
        {
            return Err(StepError::Singular {
                row: code.row_names[row],
            });
        } else {
            self.clamping = true;
            fallback.map_or(S::from_f64(0.0), |f| self.value(code, f))
        };
        self.set(code, local, v);
        Ok(())
    }

    /// A closed-form block's singular fallback ([`StmtKind::SingularBlock`]).
    fn singular_block(
        &mut self,
        code: &Code,
        seg: &Seg,
        det: Local,
        unknowns: &[Local],
        row: usize,
    ) -> Result<(), StepError> {
        let d = self.value(code, det).re();
        // NaN fails the test too.
        if d.abs()
            .partial_cmp(&<f64 as labc_core::Real>::PIVOT_TOLERANCE)
            != Some(std::cmp::Ordering::Greater)
        {
            if code.program.no_solution == crate::model::NoSolution::Error || self.strict_pivots {
                return Err(StepError::Singular {
                    row: code.row_names[row],
                });
            }
            self.clamping = true;
            self.least_squares(code, seg, unknowns, row)?;
        }
        Ok(())
    }

    /// The command, each finite ([`StmtKind::Command`]).
    fn command(&mut self, code: &Code, us: &[Local]) -> Result<(), StepError> {
        for (j, &l) in us.iter().enumerate() {
            let v = self.value(code, l);
            if !v.is_finite() {
                return Err(StepError::NonFiniteCommand {
                    input: code.inputs[j],
                });
            }
            self.command[j] = v;
        }
        Ok(())
    }

    /// What the next step needs ([`StmtKind::Remember`]).
    fn remember(&mut self, code: &Code, state: &[S]) {
        let p = &code.program;
        for (i, slot) in p.memory.iter().enumerate() {
            let (now, next) = (self.value(code, slot.now), self.value(code, slot.next));
            self.history[i].push(now);
            self.last_now[i] = now;
            self.last_next[i] = next;
        }
        for (pos, &u) in p.integrators.iter().enumerate() {
            self.integrator[pos] = self.value(code, u);
        }
        if !p.integrators.is_empty() {
            self.last_state.copy_from_slice(state);
            self.last_command.copy_from_slice(&self.command);
            self.applied_pending = true;
        }
        if p.remembers_command() {
            self.prev_command.copy_from_slice(&self.command);
        }
        for &(i, u) in &code.warm_slots {
            self.warm[i] = self.value(code, u).re();
        }
        for (k, e) in p.fifo.iter().enumerate() {
            self.fifo[k] = self.value(code, e.source);
        }
        self.fifo_valid |= !p.fifo.is_empty();
        self.warm_valid |= !code.warm_slots.is_empty();
        self.clamped = self.clamping;
    }

    /// The values of `A` (row-major) and `b` of a block segment, evaluated, as `f64`.
    pub(super) fn block_values(&mut self, code: &Code, seg: &Seg, rows: usize, cols: usize) {
        code.tape.eval(seg, &self.vals, &mut self.regs);
        for k in 0..rows * cols {
            self.scratch.a[k] = code.tape.root(seg, k, &self.regs).re();
        }
        for i in 0..rows {
            self.scratch.b[i] = code.tape.root(seg, rows * cols + i, &self.regs).re();
        }
    }

    pub(super) fn least_squares(
        &mut self,
        code: &Code,
        seg: &Seg,
        unknowns: &[Local],
        row: usize,
    ) -> Result<(), StepError> {
        let cols = unknowns.len();
        let rows = seg.roots.len() / (cols + 1);
        self.block_values(code, seg, rows, cols);
        let sc = &mut self.scratch;
        if !least_squares_slices(
            &sc.a[..rows * cols],
            rows,
            cols,
            &sc.b[..rows],
            &mut sc.z[..cols],
        ) {
            return Err(StepError::Singular {
                row: code.row_names[row],
            });
        }
        let all: Vec<usize> = if S::DIFFERENTIATES {
            (0..cols).collect()
        } else {
            Vec::new()
        };
        self.set_block_solution(code, seg, unknowns, rows, &all);
        Ok(())
    }

    /// Sets a block's unknowns to the solution in `scratch.z`; for a differentiating scalar,
    /// with the derivative of the least-squares solution over the columns `free` (the others
    /// held at their bounds).
    pub(super) fn set_block_solution(
        &mut self,
        code: &Code,
        seg: &Seg,
        unknowns: &[Local],
        rows: usize,
        free: &[usize],
    ) {
        let cols = unknowns.len();
        if S::DIFFERENTIATES {
            let z = self.scratch.z[..cols].to_vec();
            let d = self.differentiate_ls(code, seg, rows, cols, free, &z);
            for (k, &u) in unknowns.iter().enumerate() {
                self.set(code, u, d[k]);
            }
        } else {
            for (k, &u) in unknowns.iter().enumerate() {
                let v = S::from_f64(self.scratch.z[k]);
                self.set(code, u, v);
            }
        }
    }

    /// The least-squares solution of a block over its columns `free` (the others fixed at
    /// `z`), in `S` by the normal equations, with the value parts `z`: the derivative of the
    /// solution (a constant where the normal equations are singular).
    pub(super) fn differentiate_ls(
        &self,
        code: &Code,
        seg: &Seg,
        rows: usize,
        cols: usize,
        free: &[usize],
        z: &[f64],
    ) -> Vec<S> {
        let tape = &code.tape;
        let a = |i: usize, j: usize| tape.root(seg, i * cols + j, &self.regs);
        let zero = S::from_f64(0.0);
        // The right-hand side with the fixed columns moved over.
        let rhs: Vec<S> = (0..rows)
            .map(|i| {
                let mut r = tape.root(seg, rows * cols + i, &self.regs);
                for j in (0..cols).filter(|j| !free.contains(j)) {
                    r -= a(i, j) * S::from_f64(z[j]);
                }
                r
            })
            .collect();
        let n = free.len();
        let mut out: Vec<S> = z.iter().map(|&v| S::from_f64(v)).collect();
        if n == 0 {
            return out;
        }
        let solved: Option<Vec<S>> = if rows >= n {
            let mut m = vec![zero; n * n];
            let mut r = vec![zero; n];
            for (p, &jp) in free.iter().enumerate() {
                for (q, &jq) in free.iter().enumerate() {
                    m[p * n + q] = (0..rows).fold(zero, |s, i| s + a(i, jp) * a(i, jq));
                }
                r[p] = (0..rows).fold(zero, |s, i| s + a(i, jp) * rhs[i]);
            }
            crate::scalar::solve_square(&mut m, &mut r, n).then_some(r)
        } else {
            let mut m = vec![zero; rows * rows];
            let mut y = rhs.clone();
            for i in 0..rows {
                for k in 0..rows {
                    m[i * rows + k] = free.iter().fold(zero, |s, &j| s + a(i, j) * a(k, j));
                }
            }
            crate::scalar::solve_square(&mut m, &mut y, rows).then(|| {
                free.iter()
                    .map(|&j| (0..rows).fold(zero, |s, i| s + a(i, j) * y[i]))
                    .collect()
            })
        };
        if let Some(s) = solved {
            for (p, &j) in free.iter().enumerate() {
                out[j] = s[p].with_re(z[j]);
            }
        }
        out
    }

    pub(super) fn bound_block(
        &mut self,
        code: &Code,
        seg: &Seg,
        unknowns: &[Local],
        slots: &[Option<usize>],
    ) -> Result<(), StepError> {
        let cols = unknowns.len();
        let rows = seg.roots.len() / (cols + 1);
        self.block_values(code, seg, rows, cols);
        for (k, (&u, s)) in unknowns.iter().zip(slots).enumerate() {
            self.scratch.z[k] = self.value(code, u).re();
            self.scratch.lo[k] = s.map_or(f64::NEG_INFINITY, |s| self.reference_bounds.0[s]);
            self.scratch.hi[k] = s.map_or(f64::INFINITY, |s| self.reference_bounds.1[s]);
        }
        let sc = &mut self.scratch;
        let unbounded = S::DIFFERENTIATES.then(|| sc.z[..cols].to_vec());
        // The block sizes were checked at construction.
        let sized = labc_core::constrain::bounded_block_slices(
            &sc.a[..rows * cols],
            &sc.b[..rows],
            &mut sc.z[..cols],
            &sc.lo[..cols],
            &sc.hi[..cols],
        );
        debug_assert!(sized, "a bounded block of {cols} unknowns");
        let sc = &self.scratch;
        if unbounded.as_deref() == Some(&sc.z[..cols]) {
            // Within the box: the block's own solution (and derivative) stands.
            return Ok(());
        }
        let free: Vec<usize> = if S::DIFFERENTIATES {
            (0..cols)
                .filter(|&k| sc.z[k] > sc.lo[k] && sc.z[k] < sc.hi[k])
                .collect()
        } else {
            Vec::new()
        };
        self.set_block_solution(code, seg, unknowns, rows, &free);
        Ok(())
    }

    pub(super) fn newton(
        &mut self,
        code: &Code,
        seg: &Seg,
        unknowns: &[Local],
        start: &[Option<Local>],
        offset: usize,
        row: usize,
    ) -> Result<(), StepError> {
        let n = unknowns.len();
        for (k, s) in start.iter().enumerate() {
            self.scratch.z[k] = match s {
                Some(l) => self.value(code, *l).re(),
                None if self.warm_valid => self.warm[offset + k],
                None => 0.0,
            };
        }
        let cell = RefCell::new((
            std::mem::take(&mut self.vals),
            std::mem::take(&mut self.regs),
        ));
        let solved = {
            let eval = |z: &[f64], r: &mut [f64], j: &mut [f64]| {
                let mut guard = cell.borrow_mut();
                let (vals, regs) = &mut *guard;
                for (&u, &v) in unknowns.iter().zip(z) {
                    for &var in &code.aliases[u.0 as usize] {
                        vals[var as usize] = S::from_f64(v);
                    }
                }
                code.tape.eval(seg, vals, regs);
                for (i, r) in r.iter_mut().enumerate() {
                    *r = code.tape.root(seg, i, regs).re();
                }
                for (k, j) in j.iter_mut().enumerate() {
                    *j = code.tape.root(seg, n + k, regs).re();
                }
            };
            solve_dyn(&self.scratch.z[..n], &eval)
        };
        let (vals, regs) = cell.into_inner();
        self.vals = vals;
        self.regs = regs;
        let no_convergence = StepError::NoConvergence {
            row: code.row_names[row],
        };
        let (z, converged) = solved.ok_or(no_convergence.clone())?;
        if !converged {
            if code.program.no_solution == crate::model::NoSolution::Error {
                return Err(no_convergence);
            }
            // The least-squares best it reached, flagged.
            self.clamping = true;
        }
        let z = &z[..n];
        for (&u, &v) in unknowns.iter().zip(z) {
            let v = S::from_f64(v);
            self.set(code, u, v);
        }
        if S::DIFFERENTIATES {
            // The implicit-function theorem as one Newton step in dual arithmetic at the
            // solution: z' = −J⁻¹ ∂r/∂(everything else), the values kept.
            code.tape.eval(seg, &self.vals, &mut self.regs);
            let mut m: Vec<S> = (0..n * n)
                .map(|k| code.tape.root(seg, n + k, &self.regs))
                .collect();
            let mut r: Vec<S> = (0..n).map(|i| code.tape.root(seg, i, &self.regs)).collect();
            if crate::scalar::solve_square(&mut m, &mut r, n) {
                for (k, &u) in unknowns.iter().enumerate() {
                    let v = (S::from_f64(z[k]) - r[k]).with_re(z[k]);
                    self.set(code, u, v);
                }
            }
        }
        Ok(())
    }
}
