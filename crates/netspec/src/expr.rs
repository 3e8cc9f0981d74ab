//! CEL expressions compiled into closures over the bound tokens.
//!
//! Guards and output expressions are written in CEL and parsed with the `cel` crate's parser.
//! We do not use its interpreter: each expression is type-checked once against the variables
//! of its transition (and the schemas of their places) and compiled into a tree of closures
//! that read token fields directly, so evaluating a guard allocates nothing and costs a few
//! nanoseconds instead of the interpreter's microsecond. The subset is documented in
//! `docs/net-format.md`; anything outside it (comprehension macros, structs, bytes) is a
//! compile error with its position, never a surprise at run time.
//!
//! Evaluation is total: a run-time problem (a payload field missing from an unschema'd place,
//! an overflow, a non-finite result) is an [`EvalError`], which the engine records.

use cel::common::ast::{operators as op, CallExpr, EntryExpr, Expr, IdedExpr, LiteralValue};
use std::collections::BTreeMap;
use std::sync::Arc;
use tbcspn::{
    same_text, Binding, EvalError, EvalErrorKind, FieldName, Payload, Position, Token, Value,
    ValueKind,
};

/// Static types. `Dyn` defers the check to run time (payloads of places without a schema).
#[derive(Clone, Debug, PartialEq)]
pub enum Ty {
    Null,
    Bool,
    Int,
    Double,
    Str,
    Pos,
    List,
    Map,
    Token(Option<Arc<Schema>>),
    Tokens(Option<Arc<Schema>>),
    Payload(Option<Arc<Schema>>),
    Dyn,
}

pub type Schema = Vec<(Arc<str>, ValueKind)>;

impl Ty {
    fn name(&self) -> &'static str {
        match self {
            Ty::Null => "null",
            Ty::Bool => "bool",
            Ty::Int => "int",
            Ty::Double => "double",
            Ty::Str => "string",
            Ty::Pos => "position",
            Ty::List => "list",
            Ty::Map => "map",
            Ty::Token(_) => "token",
            Ty::Tokens(_) => "list of tokens",
            Ty::Payload(_) => "payload",
            Ty::Dyn => "dyn",
        }
    }
    fn of_kind(k: ValueKind) -> Ty {
        match k {
            ValueKind::Null => Ty::Null,
            ValueKind::Bool => Ty::Bool,
            ValueKind::Int => Ty::Int,
            ValueKind::Float => Ty::Double,
            ValueKind::Str | ValueKind::Id => Ty::Str,
            ValueKind::Pos => Ty::Pos,
            ValueKind::List => Ty::List,
            ValueKind::Map => Ty::Map,
        }
    }
    fn numeric(&self) -> bool {
        matches!(self, Ty::Int | Ty::Double | Ty::Dyn)
    }
    /// The kind of payload value an expression of this type becomes (a token becomes its
    /// id); `None` for `Dyn`, which only the tokens bound decide.
    pub fn kind(&self) -> Option<ValueKind> {
        Some(match self {
            Ty::Null => ValueKind::Null,
            Ty::Bool => ValueKind::Bool,
            Ty::Int | Ty::Token(_) => ValueKind::Int,
            Ty::Double => ValueKind::Float,
            Ty::Str => ValueKind::Str,
            Ty::Pos => ValueKind::Pos,
            Ty::List | Ty::Tokens(_) => ValueKind::List,
            Ty::Map | Ty::Payload(_) => ValueKind::Map,
            Ty::Dyn => return None,
        })
    }
    fn is(&self, other: &Ty) -> bool {
        self == other || *self == Ty::Dyn
    }
}

/// A run-time value, borrowing from the bound tokens wherever it can.
#[derive(Clone, Debug)]
pub enum V<'a> {
    Null,
    Bool(bool),
    Int(i64),
    Double(f64),
    Str(&'a str),
    /// A string shared with a token's payload: copying it into a produced token is free.
    ArcStr(&'a Arc<str>),
    String(Arc<str>),
    Pos(Position),
    Value(&'a Value),
    Owned(Value),
    Token(&'a Token),
    Tokens(&'a [&'a Token]),
    Payload(&'a Payload),
}

impl<'a> V<'a> {
    fn of_value(v: &'a Value) -> V<'a> {
        match v {
            Value::Null => V::Null,
            Value::Bool(b) => V::Bool(*b),
            Value::Int(i) => V::Int(*i),
            Value::Float(f) => V::Double(*f),
            Value::Str(s) => V::ArcStr(s),
            Value::Pos(p) => V::Pos(*p),
            _ => V::Value(v),
        }
    }
    fn of_owned(v: Value) -> V<'a> {
        match v {
            Value::Null => V::Null,
            Value::Bool(b) => V::Bool(b),
            Value::Int(i) => V::Int(i),
            Value::Float(f) => V::Double(f),
            Value::Str(s) => V::String(s),
            Value::Pos(p) => V::Pos(p),
            other => V::Owned(other),
        }
    }
    fn type_name(&self) -> &'static str {
        match self {
            V::Null => "null",
            V::Bool(_) => "bool",
            V::Int(_) => "int",
            V::Double(_) => "double",
            V::Str(_) | V::ArcStr(_) | V::String(_) => "string",
            V::Pos(_) => "position",
            V::Value(v) => v_kind(v),
            V::Owned(v) => v_kind(v),
            V::Token(_) => "token",
            V::Tokens(_) => "list of tokens",
            V::Payload(_) => "payload",
        }
    }
    fn as_str(&self) -> Option<&str> {
        match self {
            V::Str(s) => Some(s),
            V::ArcStr(s) => Some(s),
            V::String(s) => Some(s),
            _ => None,
        }
    }
    fn as_f64(&self) -> Option<f64> {
        match self {
            V::Int(i) => Some(*i as f64),
            V::Double(d) => Some(*d),
            _ => None,
        }
    }
    fn composite(&self) -> Option<&Value> {
        match self {
            V::Value(v) => Some(v),
            V::Owned(v) => Some(v),
            _ => None,
        }
    }
    /// Converts to an owned payload value.
    pub fn to_value(&self) -> Result<Value, EvalError> {
        Ok(match self {
            V::Null => Value::Null,
            V::Bool(b) => Value::Bool(*b),
            V::Int(i) => Value::Int(*i),
            V::Double(d) => Value::Float(*d),
            V::Str(s) => Value::Str(Arc::from(*s)),
            V::ArcStr(s) => Value::Str((*s).clone()),
            V::String(s) => Value::Str(s.clone()),
            V::Pos(p) => Value::Pos(*p),
            V::Value(v) => (*v).clone(),
            V::Owned(v) => v.clone(),
            V::Token(t) => Value::Int(t.id().0 as i64),
            V::Tokens(ts) => Value::List(
                ts.iter()
                    .map(|t| Value::Int(t.id().0 as i64))
                    .collect::<Vec<_>>()
                    .into(),
            ),
            V::Payload(p) => Value::Map(Arc::new(
                p.iter().map(|(k, v)| (Arc::from(k), v.clone())).collect(),
            )),
        })
    }
}

fn v_kind(v: &Value) -> &'static str {
    v.kind().name()
}

type Eval = dyn for<'a> Fn(&Binding<'a>) -> Result<V<'a>, EvalError> + Send + Sync;
type NumFn = dyn Fn(&Binding<'_>) -> Result<f64, EvalError> + Send + Sync;
type BoolFn = dyn Fn(&Binding<'_>) -> Result<bool, EvalError> + Send + Sync;

/// What an expression reads, when it is a plain access path: lets the compiler fuse
/// `x.payload.f` into one closure instead of three.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Path {
    Other,
    /// A single-token variable.
    Var(usize),
    /// `var.payload`.
    Payload(usize),
}

/// A compiled expression with its static type.
///
/// Besides the general evaluator (`f`, yielding a [`V`]), numeric and boolean expressions
/// carry specialised evaluators that never build a `V`: a five-term guard over payload
/// fields then runs as a handful of direct closure calls on `f64` and `bool`.
#[derive(Clone)]
pub struct Compiled {
    pub ty: Ty,
    f: Arc<Eval>,
    num: Option<Arc<NumFn>>,
    boolf: Option<Arc<BoolFn>>,
    path: Path,
    /// What a comparison may read directly instead of calling this expression (`Other` when
    /// it cannot).
    operand: Operand,
    /// The terms of a chain of `&&` (true) or `||` (false), flattened: evaluated in one loop.
    chain: Option<(bool, Arc<[Arc<BoolFn>]>)>,
    /// Whether the whole expression reads no variable, so that every firing gives it the
    /// same value (set by [`compile`] on what it returns).
    reads_nothing: bool,
}

/// An operand a comparison can read in place, without calling the expression's closures:
/// a number or a string, constant or read from a bound token (see `Compiler::order` and
/// the `==` / `!=` case of `Compiler::call`).
#[derive(Clone)]
enum Operand {
    Other,
    Const(f64),
    /// A number in the payload of the token bound to a variable.
    Field(usize, FieldName),
    /// A number of the token itself (confidence, t, ttl, expiry).
    Token(usize, fn(&Token) -> f64),
    /// A string constant.
    Text(Arc<str>),
    /// A string in the payload of the token bound to a variable.
    TextField(usize, FieldName),
}

impl Operand {
    #[inline]
    fn read(&self, b: &Binding<'_>) -> Result<f64, EvalError> {
        match self {
            Operand::Const(k) => Ok(*k),
            Operand::Field(idx, name) => number_field(b, *idx, name),
            Operand::Token(idx, get) => token_number(b, *idx, *get),
            _ => Err(unbound()),
        }
    }
    fn numeric(&self) -> bool {
        matches!(
            self,
            Operand::Const(_) | Operand::Field(..) | Operand::Token(..)
        )
    }
    fn textual(&self) -> bool {
        matches!(self, Operand::Text(_) | Operand::TextField(..))
    }
    /// The string this operand reads (only for `textual` operands).
    #[inline]
    fn text<'a>(&'a self, b: &Binding<'a>) -> Result<&'a str, EvalError> {
        match self {
            Operand::Text(s) => Ok(s),
            Operand::TextField(idx, name) => {
                let t = b.one(*idx).ok_or_else(unbound)?;
                match name.get(t.payload()) {
                    Some(Value::Str(s)) => Ok(s),
                    Some(other) => Err(EvalError::new(
                        EvalErrorKind::TypeMismatch,
                        format!("expected string, found {}", other.kind().name()),
                    )),
                    None => Err(missing_field(name.name())),
                }
            }
            _ => Err(unbound()),
        }
    }
}

/// The number in payload field `name` of the token bound to variable `idx`.
#[inline]
fn number_field(b: &Binding<'_>, idx: usize, name: &FieldName) -> Result<f64, EvalError> {
    let t = b.one(idx).ok_or_else(unbound)?;
    value_f64(
        name.get(t.payload())
            .ok_or_else(|| missing_field(name.name()))?,
    )
}

/// A number of the token bound to variable `idx` (its confidence, t, ttl or expiry).
#[inline]
fn token_number(b: &Binding<'_>, idx: usize, get: fn(&Token) -> f64) -> Result<f64, EvalError> {
    b.one(idx).map(get).ok_or_else(unbound)
}

fn missing_field(name: &str) -> EvalError {
    EvalError::new(
        EvalErrorKind::MissingField,
        format!("payload has no field `{name}`"),
    )
}

impl std::fmt::Debug for Compiled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Compiled({:?})", self.ty)
    }
}

impl Compiled {
    pub fn eval<'a>(&self, b: &Binding<'a>) -> Result<V<'a>, EvalError> {
        (self.f)(b)
    }
    /// The value every firing gives this expression, when it reads no variable (`"intercept"`,
    /// `0.0 / 0.0`, `1 > 2 ? "a" : "b"`): evaluated once, here, so that the net's loader can
    /// check it and the verifier knows it. `None` when it depends on the tokens bound.
    pub fn constant(&self) -> Option<Result<Value, EvalError>> {
        self.reads_nothing
            .then(|| self.eval(&Binding::empty()).and_then(|v| v.to_value()))
    }
    pub fn eval_bool(&self, b: &Binding<'_>) -> Result<bool, EvalError> {
        if let Some(f) = &self.boolf {
            return f(b);
        }
        match self.eval(b)? {
            V::Bool(x) => Ok(x),
            other => Err(mismatch("bool", &other)),
        }
    }
    pub fn eval_f64(&self, b: &Binding<'_>) -> Result<f64, EvalError> {
        if let Some(f) = &self.num {
            return f(b);
        }
        let v = self.eval(b)?;
        v.as_f64().ok_or_else(|| mismatch("number", &v))
    }
    fn with_num(
        mut self,
        f: impl Fn(&Binding<'_>) -> Result<f64, EvalError> + Send + Sync + 'static,
    ) -> Compiled {
        self.num = Some(Arc::new(f));
        self
    }
    fn with_bool(
        mut self,
        f: impl Fn(&Binding<'_>) -> Result<bool, EvalError> + Send + Sync + 'static,
    ) -> Compiled {
        self.boolf = Some(Arc::new(f));
        self
    }
    fn with_path(mut self, p: Path) -> Compiled {
        self.path = p;
        self
    }
    fn with_operand(mut self, o: Operand) -> Compiled {
        self.operand = o;
        self
    }
    /// The boolean evaluator, made from the general one if there is no fast one.
    fn bool_fn(&self) -> Arc<BoolFn> {
        match &self.boolf {
            Some(f) => f.clone(),
            None => {
                let c = self.clone();
                Arc::new(move |b| c.eval_bool(b))
            }
        }
    }
    /// A numeric evaluator if this expression has a fast one.
    fn fast_num(&self) -> Option<Arc<NumFn>> {
        self.num.clone()
    }
}

fn mismatch(want: &str, got: &V<'_>) -> EvalError {
    EvalError::new(
        EvalErrorKind::TypeMismatch,
        format!("expected {want}, found {}", got.type_name()),
    )
}

/// A compile error at an offset (in bytes) inside the expression text.
#[derive(Clone, Debug, PartialEq)]
pub struct CompileError {
    pub offset: usize,
    pub message: String,
}

/// A variable a transition binds, as expressions see it.
#[derive(Clone, Debug)]
pub struct VarDecl {
    pub name: String,
    pub index: usize,
    pub many: bool,
    pub schema: Option<Arc<Schema>>,
}

/// Parses and compiles `src` with `vars` in scope.
/// The longest expression a net may hold: far beyond any real guard, short enough that
/// parsing it cannot exhaust memory (a `||` chain of 200,000 terms took 2 GB).
pub const MAX_SOURCE: usize = 16 * 1024;

/// How deeply an expression may nest (operators within operators): compiling and evaluating
/// recurse once a level, so a guard of 3,000 chained `+` overflowed the stack.
pub const MAX_DEPTH: usize = 128;

/// The largest string an expression may build (a self-doubling output otherwise grows until
/// memory is gone); beyond it the evaluation fails, which the engine records as
/// `eval_failed`.
pub const MAX_STRING: usize = 64 * 1024;

/// How many operators, calls, selections and indexings an expression may hold: each can be
/// one more level of the parse tree, which the parser builds recursively (2,000 chained `+`
/// overflowed its stack before the compiler saw the tree).
pub const MAX_OPERATORS: usize = 512;

/// Refuses, before it is parsed, an expression too long, with too many operators or nested
/// too deeply for the parser's recursion, with the offset where the bound is crossed.
fn too_long(src: &str) -> Option<CompileError> {
    if src.len() > MAX_SOURCE {
        return Some(CompileError {
            offset: MAX_SOURCE,
            message: format!(
                "an expression of {} bytes: at most {MAX_SOURCE} are allowed",
                src.len()
            ),
        });
    }
    let (mut operators, mut depth) = (0usize, 0usize);
    let mut quote: Option<u8> = None;
    let mut escaped = false;
    for (at, &c) in src.as_bytes().iter().enumerate() {
        if let Some(q) = quote {
            match c {
                _ if escaped => escaped = false,
                b'\\' => escaped = true,
                _ if c == q => quote = None,
                _ => {}
            }
            continue;
        }
        match c {
            b'"' | b'\'' => quote = Some(c),
            b'(' | b'[' | b'{' => {
                depth += 1;
                operators += 1;
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            b'+' | b'-' | b'*' | b'/' | b'%' | b'!' | b'<' | b'>' | b'=' | b'&' | b'|' | b'?'
            | b':' | b'.' | b',' => operators += 1,
            _ => {}
        }
        if depth > MAX_DEPTH / 2 {
            return Some(CompileError {
                offset: at,
                message: format!(
                    "nested more than {} deep: split the expression",
                    MAX_DEPTH / 2
                ),
            });
        }
        if operators > MAX_OPERATORS {
            return Some(CompileError {
                offset: at,
                message: format!("an expression of more than {MAX_OPERATORS} operators: split it"),
            });
        }
    }
    None
}

pub fn compile(src: &str, vars: &[VarDecl]) -> Result<Compiled, Vec<CompileError>> {
    if let Some(e) = too_long(src) {
        return Err(vec![e]);
    }
    let parsed = cel::parser::Parser::new()
        .max_recursion_depth(64)
        .parse_with_source_info(src);
    let (ast, info) = match parsed {
        Ok(x) => x,
        Err(errs) => {
            return Err(errs
                .errors
                .iter()
                .map(|e| CompileError {
                    offset: line_col_to_offset(src, e.pos.0, e.pos.1),
                    message: format!("syntax: {}", e.msg),
                })
                .collect())
        }
    };
    let mut c = Compiler {
        vars,
        info: &info,
        errors: Vec::new(),
        depth: 0,
        reads_var: false,
    };
    let mut out = c.expr(&ast);
    out.reads_nothing = !c.reads_var;
    if c.errors.is_empty() {
        Ok(out)
    } else {
        Err(c.errors)
    }
}

/// One side of an equality the net loader reads in a guard.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Term {
    /// `a.payload.subject` is `["a", "payload", "subject"]`.
    Path(Vec<String>),
    Str(String),
    Other,
}

impl Term {
    /// The path `p[0].p[1]...`.
    pub fn path(p: &[&str]) -> Term {
        Term::Path(p.iter().map(|s| s.to_string()).collect())
    }
}

/// The equalities `x == y` that are top-level conjuncts of a guard (every one must hold for
/// the guard to hold), asked as the loader's authority rules ask them: read once per guard.
pub struct Conjuncts(Vec<(Term, Term)>);

impl Conjuncts {
    /// Those of `src`; none if it does not parse (the compiler reports that).
    pub fn of(src: &str) -> Conjuncts {
        Conjuncts(conjunct_equalities(src))
    }

    /// Whether `a == b`, either way round, is one of them.
    pub fn equates(&self, a: &Term, b: &Term) -> bool {
        self.0
            .iter()
            .any(|(x, y)| (x == a && y == b) || (x == b && y == a))
    }

    /// The string `of` is equated with, if one is.
    pub fn literal(&self, of: &Term) -> Option<&str> {
        self.0.iter().find_map(|(x, y)| match (x, y) {
            (m, Term::Str(v)) | (Term::Str(v), m) if m == of => Some(v.as_str()),
            _ => None,
        })
    }
}

/// The equalities `x == y` that are top-level conjuncts of `src`; nothing under `||`, `!` or
/// a call counts. Empty if `src` does not parse.
fn conjunct_equalities(src: &str) -> Vec<(Term, Term)> {
    fn term(e: &IdedExpr) -> Term {
        match &e.expr {
            Expr::Ident(n) => Term::Path(vec![n.clone()]),
            Expr::Select(s) if !s.test => match term(&s.operand) {
                Term::Path(mut p) => {
                    p.push(s.field.clone());
                    Term::Path(p)
                }
                _ => Term::Other,
            },
            Expr::Literal(LiteralValue::String(s)) => Term::Str(s.to_string()),
            _ => Term::Other,
        }
    }
    fn walk(e: &IdedExpr, out: &mut Vec<(Term, Term)>, depth: usize) {
        // Deeper than the compiler allows is an error it reports; nothing to find here.
        if depth > MAX_DEPTH {
            return;
        }
        if let Expr::Call(c) = &e.expr {
            match (c.func_name.as_str(), c.args.as_slice(), &c.target) {
                (op::LOGICAL_AND, [a, b], None) => {
                    walk(a, out, depth + 1);
                    walk(b, out, depth + 1);
                }
                (op::EQUALS, [a, b], None) => out.push((term(a), term(b))),
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    if too_long(src).is_some() {
        return out;
    }
    if let Ok(ast) = cel::parser::Parser::new()
        .max_recursion_depth(64)
        .parse(src)
    {
        walk(&ast, &mut out, 0);
    }
    out
}

/// Whether `hit` finds anything in the parsed `src`: it is shown every node, and says
/// `Some(found)` to decide there (without looking inside) or `None` to look inside. An
/// expression that cannot be read, or nests deeper than the compiler allows, counts as found:
/// the callers refuse what is found, and refusing is the safe way to err.
fn finds(src: &str, hit: &dyn Fn(&IdedExpr) -> Option<bool>) -> bool {
    fn walk(e: &IdedExpr, depth: usize, hit: &dyn Fn(&IdedExpr) -> Option<bool>) -> bool {
        if depth > MAX_DEPTH {
            return true;
        }
        if let Some(found) = hit(e) {
            return found;
        }
        let d = depth + 1;
        match &e.expr {
            Expr::Select(s) => walk(&s.operand, d, hit),
            Expr::Call(c) => {
                c.target.as_deref().is_some_and(|t| walk(t, d, hit))
                    || c.args.iter().any(|a| walk(a, d, hit))
            }
            Expr::List(l) => l.elements.iter().any(|x| walk(x, d, hit)),
            Expr::Map(m) => m.entries.iter().any(|x| match &x.expr {
                EntryExpr::MapEntry(me) => walk(&me.key, d, hit) || walk(&me.value, d, hit),
                EntryExpr::StructField(f) => walk(&f.value, d, hit),
            }),
            Expr::Literal(_) | Expr::Ident(_) => false,
            Expr::Comprehension(_) | Expr::Struct(_) | Expr::Unspecified => true,
        }
    }
    if too_long(src).is_some() {
        return true;
    }
    match cel::parser::Parser::new()
        .max_recursion_depth(64)
        .parse(src)
    {
        Ok(ast) => walk(&ast, 0, hit),
        Err(_) => true,
    }
}

/// True when `e` is a path through a payload (`x.payload`, `x.payload.f`, `x.payload[k]`):
/// data, whatever its field names.
fn through_payload(e: &IdedExpr) -> bool {
    match &e.expr {
        Expr::Select(s) => s.field == "payload" || through_payload(&s.operand),
        Expr::Call(c) if c.func_name == op::INDEX => c.args.first().is_some_and(through_payload),
        _ => false,
    }
}

/// A token field named `field`, read from anything but a payload.
fn token_field_read(e: &IdedExpr, field: &dyn Fn(&str) -> bool) -> bool {
    matches!(&e.expr, Expr::Select(s) if field(&s.field) && !through_payload(&s.operand))
}

/// True when `src` reads a token's `id` other than to bind a decision to its subject (one side
/// of an `==` whose other side is a payload field, `a.payload.subject == th.id`), or cannot be
/// read at all. The verifier merges states that differ only in token ids, which is sound only
/// for expressions that compare ids with each other that way; `x.id == 3` is refused.
pub fn reads_id(src: &str) -> bool {
    let id = |f: &str| f == "id";
    finds(src, &|e| {
        if let Expr::Call(c) = &e.expr {
            if let (true, [a, b]) = (c.func_name == op::EQUALS, c.args.as_slice()) {
                let binds = (token_field_read(a, &id) && through_payload(b))
                    || (token_field_read(b, &id) && through_payload(a));
                if binds {
                    return Some(false);
                }
            }
        }
        token_field_read(e, &id).then_some(true)
    })
}

/// True when `src` may read a token's time: its `t`, `ttl` or `expiry` (a field of that name
/// selected from anything but a payload), or when it cannot be read at all. The verifier's
/// abstraction of time covers only the engine's own comparisons of instants, so it refuses a
/// net whose expressions do this; erring towards true keeps that refusal sound.
pub fn reads_time(src: &str) -> bool {
    let time = |f: &str| matches!(f, "t" | "ttl" | "expiry");
    finds(src, &|e| token_field_read(e, &time).then_some(true))
}

fn line_col_to_offset(src: &str, line: isize, col: isize) -> usize {
    let mut off = 0usize;
    for (i, l) in src.split_inclusive('\n').enumerate() {
        if i as isize + 1 == line {
            return off + (col.max(0) as usize).min(l.len());
        }
        off += l.len();
    }
    off.min(src.len())
}

struct Compiler<'v> {
    vars: &'v [VarDecl],
    info: &'v cel::common::ast::SourceInfo,
    errors: Vec<CompileError>,
    /// How deep in the expression the compiler is.
    depth: usize,
    /// Whether a variable has been named so far.
    reads_var: bool,
}

fn ok<'a>(v: V<'a>) -> Result<V<'a>, EvalError> {
    Ok(v)
}

fn make(
    ty: Ty,
    f: impl for<'a> Fn(&Binding<'a>) -> Result<V<'a>, EvalError> + Send + Sync + 'static,
) -> Compiled {
    Compiled {
        ty,
        f: Arc::new(f),
        num: None,
        boolf: None,
        path: Path::Other,
        operand: Operand::Other,
        chain: None,
        reads_nothing: false,
    }
}

/// A boolean expression given only its fast evaluator.
fn make_bool(
    f: impl Fn(&Binding<'_>) -> Result<bool, EvalError> + Send + Sync + 'static,
) -> Compiled {
    let f = Arc::new(f);
    let g = f.clone();
    let mut c = make(Ty::Bool, move |b| Ok(V::Bool(g(b)?)));
    c.boolf = Some(f);
    c
}

/// A double expression given only its fast evaluator.
fn make_num(
    f: impl Fn(&Binding<'_>) -> Result<f64, EvalError> + Send + Sync + 'static,
) -> Compiled {
    let f = Arc::new(f);
    let g = f.clone();
    let mut c = make(Ty::Double, move |b| Ok(V::Double(g(b)?)));
    c.num = Some(f);
    c
}

fn unbound() -> EvalError {
    EvalError::new(EvalErrorKind::MissingField, "unbound variable")
}

fn value_f64(v: &Value) -> Result<f64, EvalError> {
    match v {
        Value::Float(f) => Ok(*f),
        Value::Int(i) => Ok(*i as f64),
        other => Err(EvalError::new(
            EvalErrorKind::TypeMismatch,
            format!("expected number, found {}", other.kind().name()),
        )),
    }
}

impl Compiler<'_> {
    fn err(&mut self, e: &IdedExpr, msg: impl Into<String>) -> Compiled {
        let offset = self
            .info
            .offset_for(e.id)
            .map(|o| o.0 as usize)
            .unwrap_or(0);
        self.errors.push(CompileError {
            offset,
            message: msg.into(),
        });
        Compiled::null()
    }

    fn expr(&mut self, e: &IdedExpr) -> Compiled {
        if self.depth >= MAX_DEPTH {
            return self.err(
                e,
                format!("nested more than {MAX_DEPTH} deep: split the expression"),
            );
        }
        self.depth += 1;
        let out = self.expr_at(e);
        self.depth -= 1;
        out
    }

    fn expr_at(&mut self, e: &IdedExpr) -> Compiled {
        match &e.expr {
            // A firing's output is not read again for text (the engine checks what comes from
            // outside, and the net's text here): a literal that holds such a character would
            // reach the record, `explain`, the node's output and TAK unchecked (an outside
            // review's `"M-" + target + "\u202e\x1b[2J"`). No token from outside can hold one
            // either, so no guard needs one.
            Expr::Literal(LiteralValue::String(s)) if tbcspn::has_unprintable(s.inner()) => {
                self.err(e, format!(
                    "the string {:?} holds a control or invisible character: no token may carry one",
                    s.inner()
                ))
            }
            Expr::Literal(LiteralValue::UInt(u)) if i64::try_from(*u.inner()).is_err() => self.err(
                e,
                format!(
                    "{}u is beyond the largest integer a payload holds (2^63 - 1)",
                    u.inner()
                ),
            ),
            Expr::Literal(l) => literal(l),
            Expr::Ident(name) => self.ident(e, name),
            Expr::Select(s) => {
                let operand = self.expr(&s.operand);
                if s.test {
                    self.has(e, operand, &s.field)
                } else {
                    self.select(e, operand, &s.field)
                }
            }
            Expr::Call(call) => self.call(e, call),
            Expr::List(l) => {
                let items: Vec<Compiled> = l.elements.iter().map(|x| self.expr(x)).collect();
                make(Ty::List, move |b| {
                    let mut out = Vec::with_capacity(items.len());
                    for i in &items {
                        out.push(i.eval(b)?.to_value()?);
                    }
                    ok(V::Owned(Value::List(out.into())))
                })
            }
            Expr::Map(m) => self.map_literal(e, &m.entries),
            Expr::Comprehension(_) => {
                self.err(e, "comprehension macros (all, exists, map, filter) are not supported in net expressions")
            }
            Expr::Struct(_) => self.err(e, "message construction is not supported in net expressions"),
            Expr::Unspecified => self.err(e, "empty expression"),
        }
    }

    fn map_literal(
        &mut self,
        e: &IdedExpr,
        entries: &[cel::common::ast::IdedEntryExpr],
    ) -> Compiled {
        let mut fields: Vec<(Arc<str>, Compiled)> = Vec::new();
        for en in entries {
            match &en.expr {
                EntryExpr::MapEntry(me) => match &me.key.expr {
                    Expr::Literal(LiteralValue::String(s))
                        if s.inner().is_empty() || tbcspn::has_unprintable(s.inner()) =>
                    {
                        self.err(
                            &me.key,
                            format!(
                                "the map key {:?} must be a name: not empty, and no control or \
                                 invisible character",
                                s.inner()
                            ),
                        );
                    }
                    Expr::Literal(LiteralValue::String(s)) => {
                        let v = self.expr(&me.value);
                        fields.push((Arc::from(s.inner()), v));
                    }
                    _ => {
                        self.err(&me.key, "map keys must be string literals");
                    }
                },
                EntryExpr::StructField(_) => {
                    self.err(e, "struct fields are not supported");
                }
            }
        }
        make(Ty::Map, move |b| {
            let mut m = BTreeMap::new();
            for (k, v) in &fields {
                m.insert(k.clone(), v.eval(b)?.to_value()?);
            }
            ok(V::Owned(Value::Map(Arc::new(m))))
        })
    }

    fn ident(&mut self, e: &IdedExpr, name: &str) -> Compiled {
        // Every read of a bound token starts at a variable: an expression that names none
        // is a constant.
        self.reads_var = true;
        let Some(var) = self.vars.iter().find(|v| v.name == name).cloned() else {
            let known: Vec<&str> = self.vars.iter().map(|v| v.name.as_str()).collect();
            return self.err(
                e,
                format!(
                    "unknown variable `{name}` (this transition binds: {})",
                    known.join(", ")
                ),
            );
        };
        let idx = var.index;
        if var.many {
            make(Ty::Tokens(var.schema), move |b| ok(V::Tokens(b.var(idx))))
        } else {
            make(Ty::Token(var.schema), move |b| match b.one(idx) {
                Some(t) => ok(V::Token(t)),
                None => Err(unbound()),
            })
            .with_path(Path::Var(idx))
        }
    }

    fn select(&mut self, e: &IdedExpr, operand: Compiled, field: &str) -> Compiled {
        match operand.ty.clone() {
            Ty::Token(schema) => self.token_field(e, operand, field, schema),
            Ty::Payload(schema) => {
                // The schema's own name, shared with the net's outputs (see `Cx::names`).
                let mut name: Arc<str> = Arc::from(field);
                let ty = match &schema {
                    Some(s) => match s.iter().find(|(k, _)| &**k == field) {
                        Some((k, kind)) => {
                            name = k.clone();
                            Ty::of_kind(*kind)
                        }
                        None => {
                            let names: Vec<&str> = s.iter().map(|(k, _)| &**k).collect();
                            return self.err(
                                e,
                                format!(
                                    "unknown payload field `{field}` (the place's schema has: {})",
                                    names.join(", ")
                                ),
                            );
                        }
                    },
                    None => Ty::Dyn,
                };
                if let Path::Payload(idx) = operand.path {
                    return payload_field(ty, idx, name);
                }
                make(ty, move |b| match operand.eval(b)? {
                    V::Payload(p) => match p.get(&name) {
                        Some(v) => ok(V::of_value(v)),
                        None => Err(EvalError::new(
                            EvalErrorKind::MissingField,
                            format!("payload has no field `{name}`"),
                        )),
                    },
                    other => Err(mismatch("payload", &other)),
                })
            }
            Ty::Pos => {
                let axis = match field {
                    "e_m" => 0,
                    "n_m" => 1,
                    "u_m" => 2,
                    _ => {
                        return self
                            .err(e, format!("a position has e_m, n_m and u_m, not `{field}`"))
                    }
                };
                make(Ty::Double, move |b| match operand.eval(b)? {
                    V::Pos(p) => ok(V::Double([p.e_m, p.n_m, p.u_m][axis])),
                    other => Err(mismatch("position", &other)),
                })
            }
            Ty::Map | Ty::Dyn => {
                let name: Arc<str> = Arc::from(field);
                make(Ty::Dyn, move |b| {
                    let v = operand.eval(b)?;
                    dyn_select(v, &name)
                })
            }
            other => self.err(
                e,
                format!("cannot select `{field}` from a {}", other.name()),
            ),
        }
    }

    fn token_field(
        &mut self,
        e: &IdedExpr,
        operand: Compiled,
        field: &str,
        schema: Option<Arc<Schema>>,
    ) -> Compiled {
        fn tok<'a>(v: V<'a>) -> Result<&'a Token, EvalError> {
            match v {
                V::Token(t) => Ok(t),
                other => Err(mismatch("token", &other)),
            }
        }
        macro_rules! field {
            ($ty:expr, |$t:ident| $body:expr) => {
                make($ty, move |b| {
                    let $t = tok(operand.eval(b)?)?;
                    ok($body)
                })
            };
        }
        if let Path::Var(idx) = operand.path {
            let fast: Option<fn(&Token) -> f64> = match field {
                "confidence" => Some(|t| t.confidence()),
                "t" => Some(|t| t.t().as_secs_f64()),
                "ttl" => Some(|t| t.ttl().as_secs_f64()),
                "expiry" => Some(|t| t.expiry().as_secs_f64()),
                _ => None,
            };
            if let Some(get) = fast {
                return make_num(move |b| token_number(b, idx, get))
                    .with_operand(Operand::Token(idx, get));
            }
            if field == "payload" {
                return make(Ty::Payload(schema), move |b| {
                    b.one(idx)
                        .map(|t| V::Payload(t.payload()))
                        .ok_or_else(unbound)
                })
                .with_path(Path::Payload(idx));
            }
        }
        match field {
            "id" => field!(Ty::Int, |t| V::Int(t.id().0 as i64)),
            "label" => field!(Ty::Str, |t| V::Str(t.label())),
            "source" => field!(Ty::Str, |t| V::Str(t.source())),
            "confidence" => field!(Ty::Double, |t| V::Double(t.confidence())),
            "t" => field!(Ty::Double, |t| V::Double(t.t().as_secs_f64())),
            "ttl" => field!(Ty::Double, |t| V::Double(t.ttl().as_secs_f64())),
            "expiry" => field!(Ty::Double, |t| V::Double(t.expiry().as_secs_f64())),
            "payload" => field!(Ty::Payload(schema.clone()), |t| V::Payload(t.payload())),
            _ => self.err(
                e,
                format!("a token has id, label, source, confidence, t, ttl, expiry and payload, not `{field}`"),
            ),
        }
    }

    fn has(&mut self, e: &IdedExpr, operand: Compiled, field: &str) -> Compiled {
        if !matches!(operand.ty, Ty::Payload(_) | Ty::Map | Ty::Dyn) {
            return self.err(
                e,
                "has() takes a payload or map field, e.g. has(r.payload.track_id)",
            );
        }
        let name: Arc<str> = Arc::from(field);
        make(Ty::Bool, move |b| {
            Ok(V::Bool(match operand.eval(b)? {
                V::Payload(p) => p.get(&name).is_some(),
                v => matches!(v.composite(), Some(Value::Map(m)) if m.contains_key(&*name)),
            }))
        })
    }

    fn call(&mut self, e: &IdedExpr, call: &CallExpr) -> Compiled {
        let name = call.func_name.as_str();
        if let Some(target) = &call.target {
            let recv = self.expr(target);
            let args: Vec<Compiled> = call.args.iter().map(|a| self.expr(a)).collect();
            return self.method(e, name, recv, args);
        }
        let args: Vec<Compiled> = call.args.iter().map(|a| self.expr(a)).collect();
        match (name, args.len()) {
            (op::LOGICAL_AND, 2) | (op::LOGICAL_OR, 2) => {
                self.logic(e, name == op::LOGICAL_AND, args)
            }
            (op::LOGICAL_NOT, 1) => {
                let a = self.want(e, &args[0], &Ty::Bool, "`!`");
                make_bool(move |b| Ok(!a.eval_bool(b)?))
            }
            (op::NEGATE, 1) => {
                let a = args[0].clone();
                if !a.ty.numeric() {
                    return self.err(e, format!("cannot negate a {}", a.ty.name()));
                }
                make(a.ty.clone(), move |b| match a.eval(b)? {
                    V::Int(i) => i.checked_neg().map(V::Int).ok_or_else(overflow),
                    V::Double(d) => Ok(V::Double(-d)),
                    other => Err(mismatch("number", &other)),
                })
            }
            (op::CONDITIONAL, 3) => {
                let c = self.want(e, &args[0], &Ty::Bool, "a condition");
                let (x, y) = (args[1].clone(), args[2].clone());
                let ty = if x.ty == y.ty { x.ty.clone() } else { Ty::Dyn };
                make(ty, move |b| {
                    if c.eval_bool(b)? {
                        x.eval(b)
                    } else {
                        y.eval(b)
                    }
                })
            }
            (op::ADD | op::SUBSTRACT | op::MULTIPLY | op::DIVIDE | op::MODULO, 2) => {
                self.arith(e, name, args)
            }
            (op::EQUALS | op::NOT_EQUALS, 2) => {
                let (x, y) = (args[0].clone(), args[1].clone());
                if !comparable(&x.ty, &y.ty) {
                    return self.err(
                        e,
                        format!("cannot compare {} with {}", x.ty.name(), y.ty.name()),
                    );
                }
                let neg = name == op::NOT_EQUALS;
                // A string field against a string constant (or two fields) read in place.
                if x.operand.textual() && y.operand.textual() {
                    let (ox, oy) = (x.operand.clone(), y.operand.clone());
                    return make_bool(move |b| Ok(same_text(ox.text(b)?, oy.text(b)?) != neg));
                }
                if let (Some(nx), Some(ny)) = (x.fast_num(), y.fast_num()) {
                    return make_bool(move |b| Ok((nx(b)? == ny(b)?) != neg));
                }
                make_bool(move |b| {
                    let eq = equal(&x.eval(b)?, &y.eval(b)?)?;
                    Ok(eq != neg)
                })
            }
            (op::LESS | op::LESS_EQUALS | op::GREATER | op::GREATER_EQUALS, 2) => {
                self.order(e, name, args)
            }
            (op::IN, 2) => {
                let (x, y) = (args[0].clone(), args[1].clone());
                if !matches!(y.ty, Ty::List | Ty::Map | Ty::Dyn) {
                    return self.err(
                        e,
                        format!(
                            "`in` needs a list or map on the right, found a {}",
                            y.ty.name()
                        ),
                    );
                }
                make(Ty::Bool, move |b| {
                    let needle = x.eval(b)?;
                    let hay = y.eval(b)?;
                    contains(&hay, &needle).map(V::Bool)
                })
            }
            (op::INDEX, 2) => self.index(e, args),
            _ => numeric(self.function(e, name, args)),
        }
    }

    fn want(&mut self, e: &IdedExpr, c: &Compiled, ty: &Ty, what: &str) -> Compiled {
        if c.ty.is(ty) {
            c.clone()
        } else {
            self.err(
                e,
                format!("{what} needs a {}, found a {}", ty.name(), c.ty.name()),
            )
        }
    }

    fn logic(&mut self, e: &IdedExpr, and: bool, args: Vec<Compiled>) -> Compiled {
        let x = self.want(e, &args[0], &Ty::Bool, if and { "`&&`" } else { "`||`" });
        let y = self.want(e, &args[1], &Ty::Bool, if and { "`&&`" } else { "`||`" });
        // `a && b && c` parses as a tree; its terms are evaluated in one loop, left to right,
        // stopping at the first that decides (as the tree would).
        let mut terms: Vec<Arc<BoolFn>> = Vec::new();
        for c in [&x, &y] {
            match &c.chain {
                Some((kind, ts)) if *kind == and => terms.extend(ts.iter().cloned()),
                _ => terms.push(c.bool_fn()),
            }
        }
        let terms: Arc<[Arc<BoolFn>]> = terms.into();
        let each = terms.clone();
        let mut c = make_bool(move |b| {
            for t in each.iter() {
                let v = t(b)?;
                if v != and {
                    return Ok(v);
                }
            }
            Ok(and)
        });
        c.chain = Some((and, terms));
        c
    }

    fn arith(&mut self, e: &IdedExpr, name: &str, args: Vec<Compiled>) -> Compiled {
        let (x, y) = (args[0].clone(), args[1].clone());
        if name == op::ADD && (x.ty == Ty::Str || y.ty == Ty::Str) {
            if !(x.ty.is(&Ty::Str) || matches!(x.ty, Ty::Int | Ty::Double))
                || !(y.ty.is(&Ty::Str) || matches!(y.ty, Ty::Int | Ty::Double))
            {
                return self.err(e, format!("cannot add {} and {}", x.ty.name(), y.ty.name()));
            }
            return make(Ty::Str, move |b| {
                let (l, r) = (x.eval(b)?, y.eval(b)?);
                let joined = format!("{}{}", display(&l), display(&r));
                if joined.len() > MAX_STRING {
                    return Err(EvalError::new(
                        EvalErrorKind::OutOfRange,
                        format!(
                            "a string of {} bytes: at most {MAX_STRING} are allowed",
                            joined.len()
                        ),
                    ));
                }
                Ok(V::String(Arc::from(joined)))
            });
        }
        if !x.ty.numeric() || !y.ty.numeric() {
            return self.err(
                e,
                format!(
                    "arithmetic needs numbers, found {} and {}",
                    x.ty.name(),
                    y.ty.name()
                ),
            );
        }
        let ty = match (&x.ty, &y.ty) {
            (Ty::Int, Ty::Int) => Ty::Int,
            (Ty::Dyn, _) | (_, Ty::Dyn) => Ty::Dyn,
            _ => Ty::Double,
        };
        if ty == Ty::Double {
            if let (Some(nx), Some(ny)) = (x.fast_num(), y.fast_num()) {
                let f: fn(f64, f64) -> f64 = match name {
                    op::ADD => |a, b| a + b,
                    op::SUBSTRACT => |a, b| a - b,
                    op::MULTIPLY => |a, b| a * b,
                    op::DIVIDE => |a, b| a / b,
                    _ => |a, b| a % b,
                };
                return make_num(move |b| {
                    let r = f(nx(b)?, ny(b)?);
                    if r.is_finite() {
                        Ok(r)
                    } else {
                        Err(EvalError::new(
                            EvalErrorKind::NotFinite,
                            "result is not a finite number",
                        ))
                    }
                });
            }
        }
        let which = name.to_string();
        make(ty, move |b| arith(&which, x.eval(b)?, y.eval(b)?))
    }

    fn order(&mut self, e: &IdedExpr, name: &str, args: Vec<Compiled>) -> Compiled {
        let (x, y) = (args[0].clone(), args[1].clone());
        let ok_types = (x.ty.numeric() && y.ty.numeric())
            || (matches!(x.ty, Ty::Str | Ty::Dyn) && matches!(y.ty, Ty::Str | Ty::Dyn));
        if !ok_types {
            return self.err(
                e,
                format!("cannot order {} and {}", x.ty.name(), y.ty.name()),
            );
        }
        let which = name.to_string();
        if let (Some(nx), Some(ny)) = (x.fast_num(), y.fast_num()) {
            let cmp: fn(f64, f64) -> bool = match name {
                op::LESS => |a, b| a < b,
                op::LESS_EQUALS => |a, b| a <= b,
                op::GREATER => |a, b| a > b,
                _ => |a, b| a >= b,
            };
            // A field against a constant (the usual guard term) reads both in place.
            if x.operand.numeric() && y.operand.numeric() {
                let (ox, oy) = (x.operand.clone(), y.operand.clone());
                return make_bool(move |b| Ok(cmp(ox.read(b)?, oy.read(b)?)));
            }
            return make_bool(move |b| Ok(cmp(nx(b)?, ny(b)?)));
        }
        make(Ty::Bool, move |b| {
            let (l, r) = (x.eval(b)?, y.eval(b)?);
            let ord = match (l.as_f64(), r.as_f64(), l.as_str(), r.as_str()) {
                (Some(a), Some(b), _, _) => a.partial_cmp(&b),
                (_, _, Some(a), Some(b)) => Some(a.cmp(b)),
                _ => None,
            };
            let Some(ord) = ord else {
                return Err(EvalError::new(
                    EvalErrorKind::TypeMismatch,
                    format!("cannot order {} and {}", l.type_name(), r.type_name()),
                ));
            };
            use std::cmp::Ordering::*;
            Ok(V::Bool(match which.as_str() {
                op::LESS => ord == Less,
                op::LESS_EQUALS => ord != Greater,
                op::GREATER => ord == Greater,
                _ => ord != Less,
            }))
        })
    }

    fn index(&mut self, e: &IdedExpr, args: Vec<Compiled>) -> Compiled {
        let (x, i) = (args[0].clone(), args[1].clone());
        let ty = match &x.ty {
            Ty::Tokens(s) => Ty::Token(s.clone()),
            Ty::List | Ty::Map | Ty::Dyn | Ty::Payload(_) => Ty::Dyn,
            other => return self.err(e, format!("cannot index a {}", other.name())),
        };
        make(ty, move |b| {
            let (c, k) = (x.eval(b)?, i.eval(b)?);
            match (&c, &k) {
                (V::Tokens(ts), V::Int(n)) => usize::try_from(*n)
                    .ok()
                    .and_then(|n| ts.get(n))
                    .map(|t| V::Token(t))
                    .ok_or_else(|| out_of_range(*n)),
                (V::Payload(p), _) => match k.as_str().and_then(|s| p.get(s)) {
                    Some(v) => Ok(V::of_value(v)),
                    None => Err(EvalError::new(
                        EvalErrorKind::MissingField,
                        "no such payload field",
                    )),
                },
                _ => match (c, k) {
                    (V::Value(v), k) => index_value(v, &k).map(V::of_value),
                    (V::Owned(v), k) => index_value(&v, &k).map(|x| V::of_owned(x.clone())),
                    (c, _) => Err(mismatch("list or map", &c)),
                },
            }
        })
    }

    fn function(&mut self, e: &IdedExpr, name: &str, args: Vec<Compiled>) -> Compiled {
        if let Some(c) = geometry(name, &args) {
            return c;
        }
        let n = args.len();
        let num = |c: &Compiled| c.ty.numeric();
        match (name, n) {
            ("abs" | "sqrt", 1) if num(&args[0]) => {
                let a = args[0].clone();
                let sqrt = name == "sqrt";
                make_num(move |b| {
                    let x = a.eval_f64(b)?;
                    finite_f64(if sqrt { x.sqrt() } else { x.abs() })
                })
            }
            ("min" | "max", 2) if num(&args[0]) && num(&args[1]) => {
                let (x, y) = (args[0].clone(), args[1].clone());
                let is_min = name == "min";
                make_num(move |b| {
                    let (l, r) = (x.eval_f64(b)?, y.eval_f64(b)?);
                    Ok(if is_min { l.min(r) } else { l.max(r) })
                })
            }
            ("noisy_or", 2) if num(&args[0]) && num(&args[1]) => {
                let (x, y) = (args[0].clone(), args[1].clone());
                make_num(move |b| {
                    let (l, r) = (x.eval_f64(b)?, y.eval_f64(b)?);
                    finite_f64(1.0 - (1.0 - l) * (1.0 - r))
                })
            }
            ("angle_diff", 2) if num(&args[0]) && num(&args[1]) => {
                let (x, y) = (args[0].clone(), args[1].clone());
                make_num(move |b| {
                    let d = (x.eval_f64(b)? - y.eval_f64(b)?).rem_euclid(360.0);
                    finite_f64(d.min(360.0 - d))
                })
            }
            ("size", 1)
                if matches!(
                    args[0].ty,
                    Ty::List | Ty::Map | Ty::Str | Ty::Tokens(_) | Ty::Dyn
                ) =>
            {
                let x = args[0].clone();
                make(Ty::Int, move |b| {
                    let v = x.eval(b)?;
                    let n = match &v {
                        V::Tokens(t) => t.len(),
                        V::Str(s) => s.chars().count(),
                        V::ArcStr(s) => s.chars().count(),
                        V::String(s) => s.chars().count(),
                        _ => match v.composite() {
                            Some(Value::List(l)) => l.len(),
                            Some(Value::Map(m)) => m.len(),
                            _ => return Err(mismatch("list, map or string", &v)),
                        },
                    };
                    Ok(V::Int(n as i64))
                })
            }
            ("double", 1) if num(&args[0]) => {
                let x = args[0].clone();
                make_num(move |b| x.eval_f64(b))
            }
            ("int", 1) if num(&args[0]) => {
                let x = args[0].clone();
                make(Ty::Int, move |b| {
                    let f = x.eval_f64(b)?.trunc();
                    if f.abs() < 9.2e18 {
                        Ok(V::Int(f as i64))
                    } else {
                        Err(overflow())
                    }
                })
            }
            ("string", 1) => {
                let x = args[0].clone();
                make(Ty::Str, move |b| {
                    Ok(V::String(Arc::from(display(&x.eval(b)?))))
                })
            }
            _ => {
                let tys: Vec<&str> = args.iter().map(|a| a.ty.name()).collect();
                self.err(e, format!("no function `{name}` taking ({}); see docs/net-format.md for the functions", tys.join(", ")))
            }
        }
    }

    fn method(
        &mut self,
        e: &IdedExpr,
        name: &str,
        recv: Compiled,
        args: Vec<Compiled>,
    ) -> Compiled {
        match (name, args.len()) {
            ("startsWith" | "endsWith" | "contains", 1)
                if recv.ty.is(&Ty::Str) && args[0].ty.is(&Ty::Str) =>
            {
                let a = args[0].clone();
                let which = name.to_string();
                make(Ty::Bool, move |b| {
                    let (s, x) = (recv.eval(b)?, a.eval(b)?);
                    let (Some(s), Some(x)) = (s.as_str(), x.as_str()) else {
                        return Err(mismatch("string", &s));
                    };
                    Ok(V::Bool(match which.as_str() {
                        "startsWith" => s.starts_with(x),
                        "endsWith" => s.ends_with(x),
                        _ => s.contains(x),
                    }))
                })
            }
            _ => self.err(e, format!("no method `{name}` on a {}", recv.ty.name())),
        }
    }
}

fn literal(l: &LiteralValue) -> Compiled {
    match l {
        LiteralValue::Boolean(b) => {
            let b = *b.inner();
            make(Ty::Bool, move |_| ok(V::Bool(b))).with_bool(move |_| Ok(b))
        }
        LiteralValue::Int(i) => {
            let i = *i.inner();
            make(Ty::Int, move |_| ok(V::Int(i)))
                .with_num(move |_| Ok(i as f64))
                .with_operand(Operand::Const(i as f64))
        }
        LiteralValue::UInt(u) => match i64::try_from(*u.inner()) {
            Ok(i) => make(Ty::Int, move |_| ok(V::Int(i))),
            // Not silently made i64::MAX (an outsider's 18446744073709551615u): payload
            // integers are i64, and a larger one fails its evaluation, which a constant
            // does when the net loads.
            Err(_) => make(Ty::Int, |_| {
                Err(EvalError::new(
                    EvalErrorKind::Overflow,
                    "an unsigned literal beyond the largest integer a payload holds (2^63 - 1)",
                ))
            }),
        },
        LiteralValue::Double(d) => {
            let d = *d.inner();
            make(Ty::Double, move |_| ok(V::Double(d)))
                .with_num(move |_| Ok(d))
                .with_operand(Operand::Const(d))
        }
        LiteralValue::String(s) => {
            let s: Arc<str> = Arc::from(s.inner());
            let text = Operand::Text(s.clone());
            make(Ty::Str, move |_| ok(V::String(s.clone()))).with_operand(text)
        }
        LiteralValue::Null => make(Ty::Null, |_| ok(V::Null)),
        LiteralValue::Bytes(_) => make(Ty::Dyn, |_| {
            Err(EvalError::new(
                EvalErrorKind::TypeMismatch,
                "bytes are not supported",
            ))
        }),
    }
}

/// `var.payload.name`, fused: one closure per evaluator, no intermediate values.
fn payload_field(ty: Ty, idx: usize, name: Arc<str>) -> Compiled {
    let name = FieldName::new(name);
    let (n1, n3) = (name.clone(), name.clone());
    let mut c = make(ty.clone(), move |b| {
        let t = b.one(idx).ok_or_else(unbound)?;
        n1.get(t.payload())
            .map(V::of_value)
            .ok_or_else(|| missing_field(n1.name()))
    });
    if ty == Ty::Str {
        c = c.with_operand(Operand::TextField(idx, name.clone()));
    }
    if matches!(ty, Ty::Double | Ty::Int | Ty::Dyn) {
        let n2 = name.clone();
        c = c
            .with_num(move |b| number_field(b, idx, &n2))
            .with_operand(Operand::Field(idx, name));
    }
    if matches!(ty, Ty::Bool | Ty::Dyn) {
        c = c.with_bool(move |b| {
            let t = b.one(idx).ok_or_else(unbound)?;
            match n3.get(t.payload()) {
                Some(&Value::Bool(x)) => Ok(x),
                Some(other) => Err(EvalError::new(
                    EvalErrorKind::TypeMismatch,
                    format!("expected bool, found {}", other.kind().name()),
                )),
                None => Err(missing_field(n3.name())),
            }
        });
    }
    c
}

/// Gives a double-typed expression a numeric evaluator, so that its parents can take the
/// fast path.
fn numeric(c: Compiled) -> Compiled {
    if c.num.is_some() || c.ty != Ty::Double {
        return c;
    }
    let g = c.clone();
    c.with_num(move |b| {
        let v = g.eval(b)?;
        v.as_f64().ok_or_else(|| mismatch("number", &v))
    })
}

fn comparable(a: &Ty, b: &Ty) -> bool {
    a == b
        || matches!(a, Ty::Dyn | Ty::Null)
        || matches!(b, Ty::Dyn | Ty::Null)
        || (a.numeric() && b.numeric())
        || (matches!(a, Ty::Token(_)) && matches!(b, Ty::Token(_)))
}

fn equal(a: &V<'_>, b: &V<'_>) -> Result<bool, EvalError> {
    if let (Some(x), Some(y)) = (a.as_f64(), b.as_f64()) {
        return Ok(x == y);
    }
    if let (Some(x), Some(y)) = (a.as_str(), b.as_str()) {
        return Ok(x == y);
    }
    Ok(match (a, b) {
        (V::Null, V::Null) => true,
        (V::Null, _) | (_, V::Null) => false,
        (V::Bool(x), V::Bool(y)) => x == y,
        (V::Pos(x), V::Pos(y)) => x == y,
        (V::Token(x), V::Token(y)) => x.id() == y.id(),
        _ => match (a.composite(), b.composite()) {
            (Some(x), Some(y)) => x == y,
            _ => {
                return Err(EvalError::new(
                    EvalErrorKind::TypeMismatch,
                    format!("cannot compare {} with {}", a.type_name(), b.type_name()),
                ))
            }
        },
    })
}

fn contains(hay: &V<'_>, needle: &V<'_>) -> Result<bool, EvalError> {
    match hay.composite() {
        Some(Value::List(l)) => {
            for item in l.iter() {
                if equal(&V::of_value(item), needle).unwrap_or(false) {
                    return Ok(true);
                }
            }
            Ok(false)
        }
        Some(Value::Map(m)) => Ok(needle.as_str().is_some_and(|k| m.contains_key(k))),
        _ => match hay {
            V::Payload(p) => Ok(needle.as_str().is_some_and(|k| p.get(k).is_some())),
            _ => Err(mismatch("list or map", hay)),
        },
    }
}

fn arith<'a>(which: &str, l: V<'a>, r: V<'a>) -> Result<V<'a>, EvalError> {
    if let (V::Int(a), V::Int(b)) = (&l, &r) {
        let (a, b) = (*a, *b);
        let out = match which {
            op::ADD => a.checked_add(b),
            op::SUBSTRACT => a.checked_sub(b),
            op::MULTIPLY => a.checked_mul(b),
            op::DIVIDE | op::MODULO if b == 0 => {
                return Err(EvalError::new(
                    EvalErrorKind::DivisionByZero,
                    "integer division by zero",
                ))
            }
            op::DIVIDE => a.checked_div(b),
            _ => a.checked_rem(b),
        };
        return out.map(V::Int).ok_or_else(overflow);
    }
    let (Some(a), Some(b)) = (l.as_f64(), r.as_f64()) else {
        return Err(EvalError::new(
            EvalErrorKind::TypeMismatch,
            format!(
                "arithmetic needs numbers, found {} and {}",
                l.type_name(),
                r.type_name()
            ),
        ));
    };
    finite(match which {
        op::ADD => a + b,
        op::SUBSTRACT => a - b,
        op::MULTIPLY => a * b,
        op::DIVIDE => a / b,
        _ => a % b,
    })
}

fn index_value<'v>(v: &'v Value, k: &V<'_>) -> Result<&'v Value, EvalError> {
    match (v, k) {
        (Value::List(l), V::Int(n)) => usize::try_from(*n)
            .ok()
            .and_then(|i| l.get(i))
            .ok_or_else(|| out_of_range(*n)),
        (Value::Map(m), k) => match k.as_str().and_then(|s| m.get(s)) {
            Some(x) => Ok(x),
            None => Err(EvalError::new(EvalErrorKind::MissingField, "no such key")),
        },
        _ => Err(EvalError::new(
            EvalErrorKind::TypeMismatch,
            format!("cannot index a {}", v.kind().name()),
        )),
    }
}

fn dyn_select<'a>(v: V<'a>, name: &str) -> Result<V<'a>, EvalError> {
    match v {
        V::Value(Value::Map(m)) => m.get(name).map(V::of_value).ok_or_else(|| {
            EvalError::new(EvalErrorKind::MissingField, format!("no field `{name}`"))
        }),
        V::Owned(Value::Map(m)) => m.get(name).map(|x| V::of_owned(x.clone())).ok_or_else(|| {
            EvalError::new(EvalErrorKind::MissingField, format!("no field `{name}`"))
        }),
        V::Pos(p) => match name {
            "e_m" => Ok(V::Double(p.e_m)),
            "n_m" => Ok(V::Double(p.n_m)),
            "u_m" => Ok(V::Double(p.u_m)),
            _ => Err(EvalError::new(
                EvalErrorKind::MissingField,
                format!("no field `{name}`"),
            )),
        },
        other => Err(mismatch("map", &other)),
    }
}

fn display(v: &V<'_>) -> String {
    match v {
        V::Str(s) => s.to_string(),
        V::ArcStr(s) => s.to_string(),
        V::String(s) => s.to_string(),
        V::Int(i) => i.to_string(),
        V::Double(d) => d.to_string(),
        V::Bool(b) => b.to_string(),
        V::Null => "null".into(),
        other => other.to_value().map(|x| x.to_string()).unwrap_or_default(),
    }
}

fn finite<'a>(x: f64) -> Result<V<'a>, EvalError> {
    finite_f64(x).map(V::Double)
}

fn finite_f64(x: f64) -> Result<f64, EvalError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(EvalError::new(
            EvalErrorKind::NotFinite,
            "result is not a finite number",
        ))
    }
}

/// The position an expression of type position yields.
fn pos_of(c: &Compiled, b: &Binding<'_>) -> Result<Position, EvalError> {
    match c.eval(b)? {
        V::Pos(p) => Ok(p),
        other => Err(mismatch("position", &other)),
    }
}

fn overflow() -> EvalError {
    EvalError::new(EvalErrorKind::Overflow, "integer overflow")
}

fn out_of_range(n: i64) -> EvalError {
    EvalError::new(
        EvalErrorKind::IndexOutOfRange,
        format!("index {n} is out of range"),
    )
}

impl Compiled {
    /// A placeholder for an expression that failed to compile: it evaluates to `null`, so
    /// compilation can go on and report every problem (the net is not built then).
    pub(crate) fn null() -> Compiled {
        make(Ty::Dyn, |_| ok(V::Null))
    }
}

/// The geometric functions (`distance`, `bearing_deg`, `bearing_from`, `pos`), if `name` with
/// these arguments is one of them.
fn geometry(name: &str, args: &[Compiled]) -> Option<Compiled> {
    let num = |c: &Compiled| c.ty.numeric();
    Some(match (name, args.len()) {
        ("distance", 2) if args[0].ty.is(&Ty::Pos) && args[1].ty.is(&Ty::Pos) => {
            let (x, y) = (args[0].clone(), args[1].clone());
            make_num(move |b| finite_f64(pos_of(&x, b)?.distance_m(&pos_of(&y, b)?)))
        }
        ("bearing_deg", 1) if args[0].ty.is(&Ty::Pos) => {
            let x = args[0].clone();
            make_num(move |b| finite_f64(pos_of(&x, b)?.bearing_deg()))
        }
        ("bearing_from", 2) if args[0].ty.is(&Ty::Pos) && args[1].ty.is(&Ty::Pos) => {
            // The bearing of the second position seen from the first: what a sensor
            // standing somewhere other than the origin measures.
            let (x, y) = (args[0].clone(), args[1].clone());
            make_num(move |b| {
                let (o, p) = (pos_of(&x, b)?, pos_of(&y, b)?);
                let seen = Position {
                    e_m: p.e_m - o.e_m,
                    n_m: p.n_m - o.n_m,
                    u_m: 0.0,
                };
                finite_f64(seen.bearing_deg())
            })
        }
        ("pos", 3) if args.iter().all(num) => {
            let a = args.to_vec();
            make(Ty::Pos, move |b| {
                let p = Position {
                    e_m: a[0].eval_f64(b)?,
                    n_m: a[1].eval_f64(b)?,
                    u_m: a[2].eval_f64(b)?,
                };
                Ok(V::Pos(p))
            })
        }
        _ => return None,
    })
}
