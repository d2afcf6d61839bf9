//! Parsing of the `labc_model!` body into a syntax tree that keeps the user's spans.
//!
//! The grammar is documented on the `labc_model!` macro. Sections may come in any order after the
//! struct declaration; every problem found is collected and reported together.

use proc_macro2::{Delimiter, Span, TokenStream, TokenTree};
use syn::ext::IdentExt;
use syn::parse::{ParseStream, Parser};
use syn::{Attribute, Ident, Token, Visibility};

/// A span range (first and last token) so that errors underline a whole sub-expression on stable.
#[derive(Clone, Copy, Debug)]
pub struct SpanRange {
    /// First token.
    pub start: Span,
    /// Last token.
    pub end: Span,
}

impl SpanRange {
    /// A range of one token.
    pub fn single(span: Span) -> Self {
        SpanRange {
            start: span,
            end: span,
        }
    }

    /// A range from `self`'s start to `other`'s end.
    pub fn to(self, other: SpanRange) -> Self {
        SpanRange {
            start: self.start,
            end: other.end,
        }
    }

    /// A `syn::Error` covering the range.
    pub fn error(self, msg: impl std::fmt::Display) -> syn::Error {
        let a = TokenTree::Ident(Ident::new("a", self.start));
        let b = TokenTree::Ident(Ident::new("b", self.end));
        let ts: TokenStream = [a, b].into_iter().collect();
        syn::Error::new_spanned(ts, msg)
    }
}

/// A binary operator of the expression language.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[allow(missing_docs)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
}

/// An expression as written by the user.
#[derive(Clone, Debug)]
pub enum Ast {
    /// A floating-point or integer literal.
    Num(f64, SpanRange),
    /// A name (state, input or parameter).
    Name(Ident),
    /// Unary minus.
    Neg(Box<Ast>, SpanRange),
    /// `a op b`.
    Binary(BinOp, Box<Ast>, Box<Ast>, SpanRange),
    /// `a ^ n` with an integer exponent.
    Pow(Box<Ast>, i32, SpanRange),
    /// `f(args…)`.
    Call(Ident, Vec<Ast>, SpanRange),
}

impl Ast {
    /// The source range of the expression.
    pub fn span(&self) -> SpanRange {
        match self {
            Ast::Name(id) => SpanRange::single(id.span()),
            Ast::Num(_, s)
            | Ast::Neg(_, s)
            | Ast::Binary(_, _, _, s)
            | Ast::Pow(_, _, s)
            | Ast::Call(_, _, s) => *s,
        }
    }
}

/// `der(name) = expr;`
#[derive(Clone, Debug)]
pub struct Equation {
    /// The state whose derivative is given.
    pub state: Ident,
    /// The right-hand side.
    pub rhs: Ast,
    /// The whole equation, for errors about it.
    pub span: SpanRange,
}

/// A `key = value;` setting.
#[derive(Clone, Debug)]
pub struct Setting {
    /// The key.
    pub key: Ident,
    /// The value: an identifier or an integer literal, as written.
    pub value: String,
    /// Where the value is.
    pub value_span: Span,
}

/// One `input = value` of a `limits { … }` section: the input's name, the value and where the
/// value is.
pub type Limit = (Ident, f64, Span);

/// The parsed body of one `labc_model!` invocation.
#[derive(Clone, Debug)]
pub struct ModelSyntax {
    /// Attributes (doc comments) on the struct.
    pub attrs: Vec<Attribute>,
    /// Visibility of the generated types.
    pub vis: Visibility,
    /// The model's name.
    pub name: Ident,
    /// `params { … }`.
    pub params: Option<Vec<Ident>>,
    /// `states { … }`.
    pub states: Option<(Span, Vec<Ident>)>,
    /// `inputs { … }`.
    pub inputs: Option<(Span, Vec<Ident>)>,
    /// `dynamics { … }`.
    pub dynamics: Option<(Span, Vec<Equation>)>,
    /// `tracked { … }`.
    pub tracked: Option<(Span, Vec<Ident>)>,
    /// `sacrificed { … }`.
    pub sacrificed: Option<(Span, Vec<Ident>)>,
    /// `internal { … }`: sacrificed states forced to be internal dynamics.
    pub internal: Option<(Span, Vec<Ident>)>,
    /// `decided { … }`: sacrificed states forced to be decided (never made internal dynamics by
    /// the structure choice).
    pub decided: Option<(Span, Vec<Ident>)>,
    /// `discretization = …;`
    pub discretization: Option<Setting>,
    /// `integral = …;`
    pub integral: Option<Setting>,
    /// `extrapolation = …;`
    pub extrapolation: Option<Setting>,
    /// `least_squares = …;`
    pub least_squares: Option<Setting>,
    /// `solve = …;`
    pub solve: Option<Setting>,
    /// `no_solution = …;`
    pub no_solution: Option<Setting>,
    /// `present_input = …;`
    pub present_input: Option<Setting>,
    /// `reference_rates = …;`
    pub reference_rates: Option<Setting>,
    /// `cascade = …;`
    pub cascade: Option<Setting>,
    /// `passes = …;`
    pub passes: Option<Setting>,
    /// `limits { v = 0.75, w = 1.745 }`: symmetric actuator limits by input name.
    pub limits: Option<(Span, Vec<Limit>)>,
    /// `crate = path;`: where generated code finds the labc runtime (default `::labc`).
    pub krate: Option<syn::Path>,
}

/// Collects several errors into one `syn::Error` (they are all reported).
#[derive(Default)]
pub struct Errors(Option<syn::Error>);

impl Errors {
    /// Adds an error.
    pub fn push(&mut self, e: syn::Error) {
        match &mut self.0 {
            Some(all) => all.combine(e),
            None => self.0 = Some(e),
        }
    }

    /// Whether any error was pushed.
    pub fn is_empty(&self) -> bool {
        self.0.is_none()
    }

    /// `Err` with every error, or `Ok(value)`.
    pub fn finish<T>(self, value: T) -> syn::Result<T> {
        match self.0 {
            Some(e) => Err(e),
            None => Ok(value),
        }
    }
}

const SECTIONS: &str =
    "params, states, inputs, dynamics, tracked, sacrificed, internal, decided, limits, discretization, integral, extrapolation, least_squares, solve, no_solution, present_input, reference_rates, cascade";

/// Parses the macro input.
pub fn parse_model(tokens: TokenStream) -> syn::Result<ModelSyntax> {
    (|input: ParseStream| parse_body(input)).parse2(tokens)
}

fn parse_body(input: ParseStream) -> syn::Result<ModelSyntax> {
    let attrs = input.call(Attribute::parse_outer)?;
    let vis: Visibility = input.parse()?;
    input.parse::<Token![struct]>()?;
    let name: Ident = input.parse()?;
    input.parse::<Token![;]>()?;
    let mut m = ModelSyntax {
        attrs,
        vis,
        name,
        params: None,
        states: None,
        inputs: None,
        dynamics: None,
        tracked: None,
        sacrificed: None,
        internal: None,
        decided: None,
        discretization: None,
        integral: None,
        extrapolation: None,
        least_squares: None,
        solve: None,
        no_solution: None,
        present_input: None,
        reference_rates: None,
        cascade: None,
        passes: None,
        limits: None,
        krate: None,
    };
    let mut errors = Errors::default();
    while !input.is_empty() {
        let key: Ident = input.call(Ident::parse_any)?;
        let k = key.to_string();
        if k == "crate" && input.peek(Token![=]) {
            input.parse::<Token![=]>()?;
            let path = input.call(syn::Path::parse_mod_style)?;
            input.parse::<Token![;]>()?;
            if m.krate.replace(path).is_some() {
                errors.push(syn::Error::new(key.span(), "`crate` is given twice"));
            }
            continue;
        }
        if input.peek(Token![=]) {
            input.parse::<Token![=]>()?;
            let tt: TokenTree = input.parse()?;
            input.parse::<Token![;]>()?;
            let setting = Setting {
                key: key.clone(),
                value: tt.to_string(),
                value_span: tt.span(),
            };
            let slot = match k.as_str() {
                "discretization" => &mut m.discretization,
                "integral" => &mut m.integral,
                "extrapolation" => &mut m.extrapolation,
                "least_squares" => &mut m.least_squares,
                "solve" => &mut m.solve,
                "no_solution" => &mut m.no_solution,
                "present_input" => &mut m.present_input,
                "reference_rates" => &mut m.reference_rates,
                "cascade" => &mut m.cascade,
                "passes" => &mut m.passes,
                _ => {
                    errors.push(syn::Error::new(
                        key.span(),
                        format!("unknown setting `{k}`; expected one of: discretization, integral, extrapolation, least_squares, solve, no_solution, present_input, reference_rates, cascade, passes, crate"),
                    ));
                    continue;
                }
            };
            if slot.is_some() {
                errors.push(syn::Error::new(key.span(), format!("`{k}` is given twice")));
            }
            *slot = Some(setting);
            continue;
        }
        let content;
        syn::braced!(content in input);
        let span = key.span();
        match k.as_str() {
            "params" | "states" | "inputs" | "tracked" | "sacrificed" | "internal" | "decided" => {
                let list = content.parse_terminated(Ident::parse_any, Token![,])?;
                let list: Vec<Ident> = list.into_iter().collect();
                let dup = match k.as_str() {
                    "params" => m.params.replace(list).is_some(),
                    "states" => m.states.replace((span, list)).is_some(),
                    "inputs" => m.inputs.replace((span, list)).is_some(),
                    "tracked" => m.tracked.replace((span, list)).is_some(),
                    "internal" => m.internal.replace((span, list)).is_some(),
                    "decided" => m.decided.replace((span, list)).is_some(),
                    _ => m.sacrificed.replace((span, list)).is_some(),
                };
                if dup {
                    errors.push(syn::Error::new(
                        span,
                        format!("section `{k}` is given twice"),
                    ));
                }
            }
            "limits" => {
                let mut list = Vec::new();
                while !content.is_empty() {
                    let name: Ident = content.call(Ident::parse_any)?;
                    content.parse::<Token![=]>()?;
                    let lit: syn::Lit = content.parse()?;
                    let value = match &lit {
                        syn::Lit::Float(f) => f.base10_parse::<f64>().ok(),
                        syn::Lit::Int(i) => i.base10_parse::<f64>().ok(),
                        _ => None,
                    };
                    match value {
                        Some(v) => list.push((name, v, lit.span())),
                        None => errors.push(syn::Error::new(
                            lit.span(),
                            "a limit is a positive number, e.g. `v = 0.75`",
                        )),
                    }
                    if content.is_empty() {
                        break;
                    }
                    content.parse::<Token![,]>()?;
                }
                if m.limits.replace((span, list)).is_some() {
                    errors.push(syn::Error::new(span, "section `limits` is given twice"));
                }
            }
            "dynamics" => {
                let eqs = parse_equations(&content, &mut errors)?;
                if m.dynamics.replace((span, eqs)).is_some() {
                    errors.push(syn::Error::new(span, "section `dynamics` is given twice"));
                }
            }
            _ => {
                // Skip the unknown section's content so that the rest is still checked.
                let _: TokenStream = content.parse()?;
                errors.push(syn::Error::new(
                    span,
                    format!("unknown section `{k}`; expected one of: {SECTIONS}"),
                ));
            }
        }
    }
    errors.finish(m)
}

fn parse_equations(input: ParseStream, errors: &mut Errors) -> syn::Result<Vec<Equation>> {
    let mut eqs = Vec::new();
    while !input.is_empty() {
        let der: Ident = input.call(Ident::parse_any)?;
        if der != "der" {
            return Err(syn::Error::new(
                der.span(),
                "expected an equation `der(state) = expression;`",
            ));
        }
        let inner;
        syn::parenthesized!(inner in input);
        let state: Ident = inner.call(Ident::parse_any)?;
        if !inner.is_empty() {
            return Err(inner.error("expected one state name inside `der(…)`"));
        }
        input.parse::<Token![=]>()?;
        let mut tokens = Vec::new();
        while !input.is_empty() && !input.peek(Token![;]) {
            tokens.push(input.parse::<TokenTree>()?);
        }
        let semi = input.parse::<Token![;]>()?;
        let span = SpanRange {
            start: der.span(),
            end: semi.span,
        };
        if tokens.is_empty() {
            errors.push(span.error(format!(
                "the equation for `der({state})` has no right-hand side"
            )));
            continue;
        }
        match parse_expr(&tokens) {
            Ok(rhs) => eqs.push(Equation { state, rhs, span }),
            Err(e) => errors.push(e),
        }
    }
    Ok(eqs)
}

/// Parses an expression from a token list (Pratt parser: `+ −` < `* /` < unary `−` < `^`).
///
/// # Errors
/// A syntax error, or an expression whose tree is more than [`MAX_DEPTH`] deep (nested
/// parentheses, calls or signs, or a long chain of one operator), at the token that crosses the
/// limit.
pub fn parse_expr(tokens: &[TokenTree]) -> syn::Result<Ast> {
    parse_expr_at(tokens, 0).map(|(e, _)| e)
}

/// [`parse_expr`] of a group nested `depth` deep; the expression and the height of its tree.
fn parse_expr_at(tokens: &[TokenTree], depth: usize) -> syn::Result<(Ast, usize)> {
    let mut p = ExprParser {
        tokens,
        pos: 0,
        depth,
    };
    let e = p.expr(0)?;
    if let Some(t) = p.peek() {
        return Err(syn::Error::new(
            t.span(),
            format!("unexpected `{t}` in expression"),
        ));
    }
    Ok(e)
}

/// Largest exponent magnitude accepted after `^`.
pub const MAX_EXPONENT: u32 = 64;

/// The deepest expression tree accepted: parentheses, calls and signs nested this deep, or a
/// chain of this many products or quotients (`a * b * …`, a tree of that height; a long sum is
/// built balanced, see [`BALANCE_FROM`]). Every
/// pass over an expression (differentiation, simplification, lowering, emission) recurses
/// along its tree, and this bound keeps them well inside a thread's stack: also unoptimised, as
/// a project's debug build compiles the macro, where rustc's 8 MiB overflowed at about 1,000
/// levels.
pub const MAX_DEPTH: usize = 256;

struct ExprParser<'a> {
    tokens: &'a [TokenTree],
    pos: usize,
    /// How deep the group being parsed is nested.
    depth: usize,
}

impl ExprParser<'_> {
    /// An error at the token before `pos` when `height` passes [`MAX_DEPTH`].
    fn check_height(&self, height: usize) -> syn::Result<()> {
        if height > MAX_DEPTH {
            return Err(syn::Error::new(
                self.last_span(),
                format!(
                    "this expression's tree is more than {MAX_DEPTH} levels deep (nested \
                     parentheses, calls or signs, or a chain of about {MAX_DEPTH} products or \
                     quotients); split it into shorter rows"
                ),
            ));
        }
        Ok(())
    }

    fn peek(&self) -> Option<&TokenTree> {
        self.tokens.get(self.pos)
    }

    fn last_span(&self) -> Span {
        self.tokens
            .get(self.pos.saturating_sub(1))
            .map_or_else(Span::call_site, TokenTree::span)
    }

    fn peek_op(&self) -> Option<char> {
        match self.peek() {
            Some(TokenTree::Punct(p)) => Some(p.as_char()),
            _ => None,
        }
    }

    fn expr(&mut self, min_prec: u8) -> syn::Result<(Ast, usize)> {
        let (mut lhs, mut height) = self.unary()?;
        // The terms of a sum after the first, with their signs: a long sum is built balanced.
        let mut terms: Vec<(BinOp, Ast, usize)> = Vec::new();
        loop {
            let (op, prec) = match self.peek_op() {
                Some('+') => (BinOp::Add, 1),
                Some('-') => (BinOp::Sub, 1),
                Some('*') => (BinOp::Mul, 2),
                Some('/') => (BinOp::Div, 2),
                Some(c) if c != '^' => {
                    let t = self.peek().expect("peeked");
                    return Err(syn::Error::new(
                        t.span(),
                        format!("unsupported operator `{c}`; expressions use + - * / ^ and function calls"),
                    ));
                }
                _ => break,
            };
            if prec < min_prec {
                break;
            }
            self.pos += 1;
            let (rhs, h) = self.expr(prec + 1)?;
            if prec == 1 {
                // After a `+` or `−` every `*` and `/` belongs to a term (`expr(2)` takes them).
                terms.push((op, rhs, h));
                continue;
            }
            let span = lhs.span().to(rhs.span());
            lhs = Ast::Binary(op, Box::new(lhs), Box::new(rhs), span);
            height = height.max(h) + 1;
            self.check_height(self.depth + height)?;
        }
        if terms.len() + 1 < BALANCE_FROM {
            for (op, rhs, h) in terms {
                let span = lhs.span().to(rhs.span());
                lhs = Ast::Binary(op, Box::new(lhs), Box::new(rhs), span);
                height = height.max(h) + 1;
                self.check_height(self.depth + height)?;
            }
            return Ok((lhs, height));
        }
        let mut all = vec![(BinOp::Add, lhs, height)];
        all.extend(terms);
        let (sum, height) = balanced_sum(all);
        self.check_height(self.depth + height)?;
        Ok((sum, height))
    }

    fn unary(&mut self) -> syn::Result<(Ast, usize)> {
        if self.peek_op() == Some('-') {
            let start = self.peek().expect("peeked").span();
            self.pos += 1;
            self.depth += 1;
            self.check_height(self.depth)?;
            let inner = self.unary();
            self.depth -= 1;
            let (inner, h) = inner?;
            let span = SpanRange::single(start).to(inner.span());
            return Ok((Ast::Neg(Box::new(inner), span), h + 1));
        }
        let (base, h) = self.primary()?;
        if self.peek_op() == Some('^') {
            self.pos += 1;
            let (n, end) = self.integer_exponent()?;
            if self.peek_op() == Some('^') {
                let t = self.peek().expect("peeked");
                return Err(syn::Error::new(
                    t.span(),
                    "chained `^` is ambiguous; write `(a^m)^n`",
                ));
            }
            let span = base.span().to(SpanRange::single(end));
            self.check_height(self.depth + h + 1)?;
            return Ok((Ast::Pow(Box::new(base), n, span), h + 1));
        }
        Ok((base, h))
    }

    /// The exponent after `^`, at most [`MAX_EXPONENT`] in magnitude.
    fn integer_exponent(&mut self) -> syn::Result<(i32, Span)> {
        let (n, span) = self.integer_exponent_unbounded()?;
        if n.unsigned_abs() > MAX_EXPONENT {
            return Err(syn::Error::new(
                span,
                format!("the exponent {n} is too large; at most ±{MAX_EXPONENT}"),
            ));
        }
        Ok((n, span))
    }

    fn integer_exponent_unbounded(&mut self) -> syn::Result<(i32, Span)> {
        let mut sign = 1i64;
        let mut tokens: Vec<TokenTree> = Vec::new();
        match self.peek().cloned() {
            Some(TokenTree::Group(g)) if g.delimiter() == Delimiter::Parenthesis => {
                self.pos += 1;
                tokens.extend(g.stream());
                let span = g.span();
                let mut it = tokens.iter();
                let mut tok = it.next();
                if let Some(TokenTree::Punct(p)) = tok {
                    if p.as_char() == '-' {
                        sign = -1;
                        tok = it.next();
                    }
                }
                let lit = match (tok, it.next()) {
                    (Some(TokenTree::Literal(l)), None) => l.to_string(),
                    _ => {
                        return Err(syn::Error::new(
                            span,
                            "the exponent of `^` must be an integer",
                        ))
                    }
                };
                let n = parse_int(&lit).ok_or_else(|| {
                    syn::Error::new(span, "the exponent of `^` must be an integer")
                })?;
                Ok((
                    (sign * n).clamp(i32::MIN as i64, i32::MAX as i64) as i32,
                    span,
                ))
            }
            Some(TokenTree::Punct(p)) if p.as_char() == '-' => {
                self.pos += 1;
                let (n, span) = self.integer_exponent_unbounded()?;
                Ok((n.saturating_neg(), span))
            }
            Some(TokenTree::Literal(l)) => {
                self.pos += 1;
                let n = parse_int(&l.to_string()).ok_or_else(|| {
                    syn::Error::new(l.span(), "the exponent of `^` must be an integer")
                })?;
                Ok((n.clamp(i32::MIN as i64, i32::MAX as i64) as i32, l.span()))
            }
            Some(t) => Err(syn::Error::new(
                t.span(),
                "the exponent of `^` must be an integer",
            )),
            None => Err(syn::Error::new(
                self.last_span(),
                "missing exponent after `^`",
            )),
        }
    }

    fn primary(&mut self) -> syn::Result<(Ast, usize)> {
        let Some(tok) = self.peek().cloned() else {
            return Err(syn::Error::new(self.last_span(), "expected an expression"));
        };
        self.pos += 1;
        match tok {
            TokenTree::Literal(l) => {
                let text = l.to_string();
                let value = parse_float(&text).ok_or_else(|| {
                    syn::Error::new(l.span(), format!("`{text}` is not a number"))
                })?;
                Ok((Ast::Num(value, SpanRange::single(l.span())), 1))
            }
            TokenTree::Ident(id) => {
                if let Some(TokenTree::Group(g)) = self.peek().cloned() {
                    if g.delimiter() == Delimiter::Parenthesis {
                        self.pos += 1;
                        self.check_height(self.depth + 1)?;
                        let (args, h) = split_args(g.stream(), self.depth + 1)?;
                        let span = SpanRange::single(id.span()).to(SpanRange::single(g.span()));
                        if args.is_empty() {
                            return Err(syn::Error::new(
                                g.span(),
                                format!("`{id}` needs an argument"),
                            ));
                        }
                        return Ok((Ast::Call(id, args, span), h + 1));
                    }
                }
                Ok((Ast::Name(id), 1))
            }
            TokenTree::Group(g) if g.delimiter() == Delimiter::Parenthesis => {
                let inner: Vec<TokenTree> = g.stream().into_iter().collect();
                if inner.is_empty() {
                    return Err(syn::Error::new(g.span(), "empty parentheses"));
                }
                if self.depth + 1 > MAX_DEPTH {
                    return Err(syn::Error::new(
                        g.span(),
                        format!(
                            "parentheses nested more than {MAX_DEPTH} deep; split the expression \
                             into shorter rows"
                        ),
                    ));
                }
                parse_expr_at(&inner, self.depth + 1)
            }
            other => Err(syn::Error::new(
                other.span(),
                format!("unexpected `{other}` in expression"),
            )),
        }
    }
}

/// Sums of this many terms or more are built as a balanced tree (`(a + b) + (c + d)`), shorter
/// ones left to right as written: a row of 10,000 terms is then a tree about 14 levels deep,
/// not 10,000, for every pass that recurses along it.
pub const BALANCE_FROM: usize = 64;

/// The signed terms `(±, term, height)` (the first `+`) as a balanced tree, and its height. A
/// half that starts with `−` is subtracted with its signs flipped: `L + (−c + d)` is
/// `L − (c − d)`, the same sum.
fn balanced_sum(mut terms: Vec<(BinOp, Ast, usize)>) -> (Ast, usize) {
    if terms.len() == 1 {
        let (op, t, h) = terms.pop().expect("one term");
        return match op {
            BinOp::Sub => {
                let span = t.span();
                (Ast::Neg(Box::new(t), span), h + 1)
            }
            _ => (t, h),
        };
    }
    let right = terms.split_off(terms.len() / 2);
    let (l, hl) = balanced_sum(terms);
    let (op, right) = match right[0].0 {
        BinOp::Sub => (
            BinOp::Sub,
            right
                .into_iter()
                .map(|(o, t, h)| {
                    let flipped = if o == BinOp::Sub {
                        BinOp::Add
                    } else {
                        BinOp::Sub
                    };
                    (flipped, t, h)
                })
                .collect(),
        ),
        _ => (BinOp::Add, right),
    };
    let (r, hr) = balanced_sum(right);
    let span = l.span().to(r.span());
    (
        Ast::Binary(op, Box::new(l), Box::new(r), span),
        1 + hl.max(hr),
    )
}

/// A call's arguments, nested `depth` deep, and the height of the tallest.
fn split_args(stream: TokenStream, depth: usize) -> syn::Result<(Vec<Ast>, usize)> {
    let mut args = Vec::new();
    let mut cur: Vec<TokenTree> = Vec::new();
    let mut height = 0;
    for t in stream {
        if let TokenTree::Punct(p) = &t {
            if p.as_char() == ',' {
                let (a, h) = parse_expr_at(&cur, depth)?;
                args.push(a);
                height = height.max(h);
                cur.clear();
                continue;
            }
        }
        cur.push(t);
    }
    if !cur.is_empty() {
        let (a, h) = parse_expr_at(&cur, depth)?;
        args.push(a);
        height = height.max(h);
    }
    Ok((args, height))
}

fn parse_int(text: &str) -> Option<i64> {
    let t = text.replace('_', "");
    let t = t
        .strip_suffix("i32")
        .or_else(|| t.strip_suffix("i64"))
        .unwrap_or(&t)
        .to_string();
    t.parse().ok()
}

fn parse_float(text: &str) -> Option<f64> {
    let t = text.replace('_', "");
    let t = t
        .strip_suffix("f64")
        .or_else(|| t.strip_suffix("f32"))
        .unwrap_or(&t);
    t.parse::<f64>().ok().filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use quote::quote;

    fn parse(ts: TokenStream) -> Ast {
        let v: Vec<TokenTree> = ts.into_iter().collect();
        parse_expr(&v).unwrap()
    }

    fn show(a: &Ast) -> String {
        match a {
            Ast::Num(v, _) => format!("{v}"),
            Ast::Name(n) => n.to_string(),
            Ast::Neg(e, _) => format!("(-{})", show(e)),
            Ast::Binary(op, l, r, _) => format!("({} {op:?} {})", show(l), show(r)),
            Ast::Pow(b, n, _) => format!("({}^{n})", show(b)),
            Ast::Call(f, args, _) => format!(
                "{f}({})",
                args.iter().map(show).collect::<Vec<_>>().join(",")
            ),
        }
    }

    #[test]
    fn precedence_is_mathematical() {
        assert_eq!(show(&parse(quote!(a * b ^ 2 + c))), "((a Mul (b^2)) Add c)");
        assert_eq!(show(&parse(quote!(-x ^ 2))), "(-(x^2))");
        assert_eq!(show(&parse(quote!(a - b - c))), "((a Sub b) Sub c)");
        assert_eq!(show(&parse(quote!(a / b * c))), "((a Div b) Mul c)");
        assert_eq!(show(&parse(quote!(x ^ -1))), "(x^-1)");
        assert_eq!(
            show(&parse(quote!(atan2(y, x + 1.5)))),
            "atan2(y,(x Add 1.5))"
        );
    }

    /// The value of a parsed expression of numbers, `+`, `−` and unary minus.
    fn value(a: &Ast) -> f64 {
        match a {
            Ast::Num(v, _) => *v,
            Ast::Neg(e, _) => -value(e),
            Ast::Binary(BinOp::Add, l, r, _) => value(l) + value(r),
            Ast::Binary(BinOp::Sub, l, r, _) => value(l) - value(r),
            other => panic!("not a sum: {}", show(other)),
        }
    }

    fn height(a: &Ast) -> usize {
        match a {
            Ast::Neg(e, _) => 1 + height(e),
            Ast::Binary(_, l, r, _) => 1 + height(l).max(height(r)),
            _ => 1,
        }
    }

    #[test]
    fn long_sums_are_balanced_with_their_signs_kept() {
        // Terms 1, 2, 4, … with every third subtracted: exact in binary, whatever the grouping.
        for n in [BALANCE_FROM - 1, BALANCE_FROM, 100, 1001, 5000] {
            let mut text = String::from("1.0");
            let mut want = 1.0;
            for k in 1..n {
                let t = (k % 40) as f64;
                let minus = k % 3 == 0;
                text.push_str(&format!(" {} {t:.1}", if minus { '-' } else { '+' }));
                want += if minus { -t } else { t };
            }
            let ts: TokenStream = text.parse().unwrap();
            let a = parse(ts);
            assert_eq!(value(&a), want, "{n} terms");
            let h = height(&a);
            if n < BALANCE_FROM {
                assert_eq!(h, n, "{n} terms are folded left to right");
            } else {
                assert!(
                    h <= 2 + (n as f64).log2().ceil() as usize,
                    "{n} terms: height {h}"
                );
            }
        }
    }

    #[test]
    fn rejects_bad_expressions() {
        for ts in [quote!(a ^ 1.5), quote!(a % b), quote!(a+), quote!(x ^ y)] {
            let v: Vec<TokenTree> = ts.into_iter().collect();
            assert!(parse_expr(&v).is_err());
        }
    }
}
