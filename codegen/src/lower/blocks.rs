//! Lowering one block by its pattern: one function per [`Solution`] variant.

use super::*;

impl Lowering<'_> {
    /// The statements of one block, by its pattern.
    pub(super) fn block(
        &mut self,
        lv: usize,
        bi: usize,
        block: &Block,
        b_node: &HashMap<usize, NodeId>,
    ) {
        let pattern = if self.rule.exact_map && matches!(block.solution, Solution::PolarPair { .. })
        {
            CHORD
        } else {
            block.solution.pattern_name()
        };
        let prov = |eq| at(lv, Some(bi + 1), pattern, eq);
        match &block.solution {
            Solution::PolarPair {
                rows,
                magnitude,
                angle,
                coef,
                offsets,
                rotation,
            } => self.polar_pair(
                (*angle, *rows, *offsets, *rotation, *coef),
                *magnitude,
                b_node,
                &prov,
            ),
            Solution::RotationOffset {
                rows,
                magnitude,
                angle,
                coef,
                offsets,
                rotation,
                shift,
                lateral,
            } => self.rotation_offset(
                (*angle, *rows, *offsets, *rotation, *coef),
                (*magnitude, *shift, *lateral),
                b_node,
                &prov,
            ),
            Solution::Linear {
                row,
                unknown,
                coef,
                offset,
            } => self.linear(*row, *unknown, (*coef, *offset), b_node, &prov),
            Solution::LinearSystem {
                rows,
                unknowns,
                matrix,
                offsets,
            } if rows.len() > 3 => {
                self.least_squares(rows, unknowns, matrix, offsets, b_node, prov(None));
            }
            Solution::LinearSystem {
                rows,
                unknowns,
                matrix,
                offsets,
            } => self.linear_system(rows, unknowns, matrix, offsets, b_node, &prov),
            Solution::LeastSquares {
                rows,
                unknowns,
                matrix,
                offsets,
            } => {
                self.least_squares(rows, unknowns, matrix, offsets, b_node, prov(None));
            }
            Solution::Numeric {
                rows,
                unknowns,
                exprs,
                jacobian,
            } => self.numeric(rows, unknowns, (exprs, jacobian), b_node, &prov),
            Solution::Scalar {
                row,
                unknown,
                func,
                coef,
                offset,
            } => self.scalar(*row, *unknown, *func, (*coef, *offset), b_node, &prov),
        }
    }

    /// The polar pair `c·s·M·[cos q; sin q] + d = b` (paper (27)–(28)), or on the exact map the
    /// chord of an arc (41)–(43), whose speed waits for the turn rate.
    fn polar_pair(
        &mut self,
        pair: PairParts,
        magnitude: Unknown,
        b_node: &HashMap<usize, NodeId>,
        prov: &dyn Fn(Option<&'static str>) -> Provenance,
    ) {
        let (angle, ..) = pair;
        let angle = &angle;
        let magnitude = &magnitude;
        let [p1, p2] = self.rotated_targets(pair, b_node, prov);
        self.is_angle[*angle] = true;
        let q = self.now_local(*angle);
        let measured = self.get(Role::State(*angle));
        let slot = self.slot(*angle);
        if self.rule.exact_map {
            // The chord of an arc (41)–(44): the turn now, the speed once the angle's row
            // has decided the turn rate.
            self.push(
                StmtKind::ChordAngle {
                    local: q,
                    p1,
                    p2,
                    measured,
                    slot,
                },
                prov(Some("(43)")),
            );
            self.pending_chords.push(PendingChord {
                angle: *angle,
                speed: *magnitude,
                p: [p1, p2],
            });
            return;
        }
        self.push(
            StmtKind::PolarAngle {
                local: q,
                p1,
                p2,
                measured,
                slot,
            },
            prov(Some("(27)")),
        );
        // s = p1 cos q + p2 sin q, in this order of operations, with q the reference (28)
        // or the measured angle (13).
        let design = self.model.design.as_ref().expect("lowering needs a design");
        let (at, eq) = match design.least_squares {
            LeastSquaresAt::Reference => (q, "(28)"),
            LeastSquaresAt::Measured => (measured, "(13)"),
        };
        let qn = self.node(at);
        let cos_q = self.arena.call(Func::Cos, qn);
        let sin_q = self.arena.call(Func::Sin, qn);
        let (p1n, p2n) = (self.node(p1), self.node(p2));
        let a = self.arena.raw(Node::Mul(p1n, cos_q));
        let b = self.arena.raw(Node::Mul(p2n, sin_q));
        let expr = self.arena.raw(Node::Add(a, b));
        let local = self.unknown_local(*magnitude);
        self.push(StmtKind::Let { local, expr }, prov(Some(eq)));
    }

    /// The rotation with a known offset `c·M·R(q)·[s + a; w] + d = b`: the angle and the
    /// magnitude by [`StmtKind::RotationOffset`], then the shift `a` taken off.
    fn rotation_offset(
        &mut self,
        pair: PairParts,
        (magnitude, shift, lateral): (Unknown, NodeId, NodeId),
        b_node: &HashMap<usize, NodeId>,
        prov: &dyn Fn(Option<&'static str>) -> Provenance,
    ) {
        let (angle, ..) = pair;
        let (angle, magnitude, shift, lateral) = (&angle, &magnitude, &shift, &lateral);
        let [p1, p2] = self.rotated_targets(pair, b_node, prov);
        let w = self.local(
            Role::Lateral(*angle),
            format!("w_{}", self.state_name(*angle)),
        );
        self.push(
            StmtKind::Let {
                local: w,
                expr: *lateral,
            },
            prov(None),
        );
        self.is_angle[*angle] = true;
        let q = self.now_local(*angle);
        let measured = self.get(Role::State(*angle));
        let slot = self.slot(*angle);
        let unshifted = self.arena.as_const(*shift) == Some(0.0);
        let raw = if unshifted {
            self.unknown_local(*magnitude)
        } else {
            self.local(
                Role::Shifted(*angle),
                format!("s_{}", self.state_name(*angle)),
            )
        };
        self.push(
            StmtKind::RotationOffset {
                angle: q,
                magnitude: raw,
                p1,
                p2,
                lateral: w,
                measured,
                slot,
            },
            prov(None),
        );
        if !unshifted {
            let rn = self.node(raw);
            let expr = self.arena.sub(rn, *shift);
            let local = self.unknown_local(*magnitude);
            self.push(StmtKind::Let { local, expr }, prov(None));
        }
    }

    /// Linear in one unknown: `a·s + d = b`, the pivot `a` guarded.
    fn linear(
        &mut self,
        row: usize,
        unknown: Unknown,
        (coef, offset): (NodeId, NodeId),
        b_node: &HashMap<usize, NodeId>,
        prov: &dyn Fn(Option<&'static str>) -> Provenance,
    ) {
        let (row, unknown, coef, offset) = (&row, &unknown, &coef, &offset);
        let pivot = self.pivot(*coef, *row, prov(None));
        let n = self.arena.sub(b_node[row], *offset);
        let local = self.unknown_local(*unknown);
        let fallback = self.fallback(*unknown);
        self.quotient(local, n, pivot, fallback, prov(None));
    }

    /// A square linear system (2×2, 3×3) by Cramer's rule, the determinant guarded.
    fn linear_system(
        &mut self,
        rows: &[usize],
        unknowns: &[Unknown],
        matrix: &[Vec<NodeId>],
        offsets: &[NodeId],
        b_node: &HashMap<usize, NodeId>,
        prov: &dyn Fn(Option<&'static str>) -> Provenance,
    ) {
        let det = crate::patterns::determinant(&mut self.arena, matrix);
        let det_local = self.local(
            Role::Det(rows[0]),
            format!("det_{}", self.state_name(rows[0])),
        );
        self.push(
            StmtKind::Let {
                local: det_local,
                expr: det,
            },
            prov(None),
        );
        let det_node = self.node(det_local);
        let rhs: Vec<NodeId> = rows
            .iter()
            .zip(offsets)
            .map(|(r, &d)| self.arena.sub(b_node[r], d))
            .collect();
        // Cramer's rule: column j replaced by the right-hand side.
        for (j, &u) in unknowns.iter().enumerate() {
            let replaced: Vec<Vec<NodeId>> = matrix
                .iter()
                .zip(&rhs)
                .map(|(row, &r)| {
                    let mut row = row.clone();
                    row[j] = r;
                    row
                })
                .collect();
            let num = crate::patterns::determinant(&mut self.arena, &replaced);
            let expr = self.arena.div(num, det_node);
            let local = self.unknown_local(u);
            self.push(StmtKind::Let { local, expr }, prov(None));
        }
        if self.arena.as_const(det).is_none() {
            let unknowns = unknowns.iter().map(|&u| self.unknown_local(u)).collect();
            self.push(
                StmtKind::SingularBlock {
                    det: det_local,
                    unknowns,
                    matrix: matrix.to_vec(),
                    rhs,
                    row: rows[0],
                },
                prov(None),
            );
        }
    }

    /// The numeric fallback: Levenberg–Marquardt on the block's residuals and symbolic Jacobian.
    fn numeric(
        &mut self,
        rows: &[usize],
        unknowns: &[Unknown],
        (exprs, jacobian): (&[NodeId], &[Vec<NodeId>]),
        b_node: &HashMap<usize, NodeId>,
        prov: &dyn Fn(Option<&'static str>) -> Provenance,
    ) {
        // The unknowns' locals; a sacrificed unknown's state variable in the block's
        // expressions stands for its reference.
        let locals: Vec<Local> = unknowns.iter().map(|&u| self.unknown_local(u)).collect();
        let subst: Vec<(VarId, NodeId)> = unknowns
            .iter()
            .zip(&locals)
            .filter_map(|(u, &l)| match u {
                Unknown::Sacrificed(i) => Some((self.model.state_vars[*i], l)),
                Unknown::Input(_) => None,
            })
            .map(|(v, l)| (v, self.node(l)))
            .collect();
        let sub = |lw: &mut Self, e: NodeId| {
            lw.arena
                .substitute(e, &|v| subst.iter().find(|s| s.0 == v).map(|s| s.1))
        };
        let residuals: Vec<NodeId> = exprs
            .iter()
            .zip(rows)
            .map(|(&e, r)| {
                let e = sub(self, e);
                self.arena.sub(e, b_node[r])
            })
            .collect();
        let jacobian: Vec<Vec<NodeId>> = jacobian
            .iter()
            .map(|row| row.iter().map(|&e| sub(self, e)).collect())
            .collect();
        let start: Vec<Option<Local>> = unknowns
            .iter()
            .map(|u| match u {
                Unknown::Sacrificed(i) => Some(self.get(Role::State(*i))),
                Unknown::Input(_) => None,
            })
            .collect();
        let offset = self.warm;
        self.warm += locals.len();
        self.push(
            StmtKind::Newton {
                unknowns: locals,
                residuals,
                jacobian,
                start,
                offset,
                row: rows[0],
            },
            prov(None),
        );
    }

    /// An invertible scalar function `a·h(s) + d = b`: the argument by the guarded quotient, then
    /// the (saturating) inverse.
    fn scalar(
        &mut self,
        row: usize,
        unknown: Unknown,
        func: ScalarFunc,
        (coef, offset): (NodeId, NodeId),
        b_node: &HashMap<usize, NodeId>,
        prov: &dyn Fn(Option<&'static str>) -> Provenance,
    ) {
        let (row, unknown, func, coef, offset) = (&row, &unknown, &func, &coef, &offset);
        let pivot = self.pivot(*coef, *row, prov(None));
        let n = self.arena.sub(b_node[row], *offset);
        let measured = match unknown {
            Unknown::Sacrificed(i) => Some(self.get(Role::State(*i))),
            Unknown::Input(_) => None,
        };
        // Where the pivot vanishes the argument is h of the unknown's fallback, so that
        // the inverse returns it: a sacrificed state's measured value; for an input, 0
        // (h(0) = 0 but exp(0) = 1), or 1 under ln (whose argument is then 0).
        let fallback = match (pivot, measured) {
            (Pivot::Const(_), _) => None,
            (Pivot::Guarded(..), m) => {
                let expr = match (m, func) {
                    (Some(m), _) => {
                        let m = self.node(m);
                        Some(forward(&mut self.arena, *func, m))
                    }
                    (None, ScalarFunc::Exp) => Some(self.arena.constant(1.0)),
                    (None, _) => None,
                };
                expr.map(|expr| {
                    let l =
                        self.local(Role::HeldArg(*row), format!("hm_{}", self.state_name(*row)));
                    self.push(StmtKind::Let { local: l, expr }, prov(None));
                    l
                })
            }
        };
        let arg = self.local(
            Role::ScalarArg(*row),
            format!("h_{}", self.state_name(*row)),
        );
        self.quotient(arg, n, pivot, fallback, prov(None));
        let local = self.unknown_local(*unknown);
        self.push(
            StmtKind::Invert {
                local,
                func: *func,
                arg,
                measured,
                row: *row,
            },
            prov(None),
        );
    }
}
