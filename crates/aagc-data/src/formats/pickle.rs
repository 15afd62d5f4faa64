//! A safe reader of Python pickles: the opcodes of protocols 0–5 as Python 2 (`cPickle`) and
//! Python 3 write them, for the data pickles of the field (DIP-IMU, TotalCapture as DIP
//! distributes it, DIP's synthetic set, the SMPL model file, numpy object arrays in `.npz`).
//!
//! **Nothing is executed.** A pickle is a program for a stack machine whose `GLOBAL` /
//! `STACK_GLOBAL` opcodes import any Python callable and whose `REDUCE` calls it; this reader
//! interprets the opcodes itself and knows a fixed set of globals, each replaced by a pure data
//! constructor written here:
//!
//! | global | becomes |
//! |---|---|
//! | `numpy.core.multiarray._reconstruct` (numpy 1) / `numpy._core.multiarray._reconstruct` (numpy 2), with `numpy.ndarray` | an [`NdArray`], filled by the `BUILD` state `(version, shape, dtype, fortran_order, data)` |
//! | `numpy.dtype` | a [`Dtype`] (`'f8'`, `'i4'`, `'u1'`, `'b1'`, `'O8'`, `'U7'`, `'S4'`; byte order from the `BUILD` state) |
//! | `numpy.core.multiarray.scalar` | a 0-d [`NdArray`] (numpy scalars) |
//! | `numpy.core.numeric._frombuffer` | an [`NdArray`] (protocol-5 style, buffer in band) |
//! | `_codecs.encode(str, 'latin1')` | bytes (how Python 3 writes `bytes` at protocol ≤ 2) |
//! | `copy_reg._reconstructor` / `copyreg._reconstructor`, `__builtin__.object` / `builtins.object` | the protocol-0/1 form of an allowed class instance |
//! | `__builtin__.set` / `builtins.set` / `frozenset`, `collections.OrderedDict` | a set / a dict |
//! | a class the caller allows ([`load_with`], e.g. `scipy.sparse.csc.csc_matrix`, or every class of a module: `chumpy.*`) | an inert [`PyObject`]: class name, arguments and `BUILD` state, nothing called |
//!
//! Any other global is rejected with [`PickleError::ForbiddenGlobal`] naming it (e.g.
//! `os.system`, `builtins.eval`), before anything else happens. Persistent ids, the extension
//! registry and out-of-band buffers are rejected too.
//!
//! # Decisions
//! - **Python 2 strings** (`STRING`, `BINSTRING`, `SHORT_BINSTRING`) are decoded as latin1 into
//!   [`PyValue::Str`], as `pickle.load(f, encoding='latin1')` does, which is how the field reads
//!   these files; a numpy array whose data arrives as such a string gets its bytes back by the
//!   latin1 encoding, as numpy does.
//! - **Shared references** behave as in Python: memoised lists, dicts, arrays and objects are
//!   shared, so a `BUILD` (dtype byte order) or `SETITEMS` after a `PUT` is seen through every
//!   later `GET`. The result is then copied into an owned tree; that copy is bounded
//!   ([`MAX_DEPTH`] nesting, and at most [`EXPANSION_FACTOR`] × the input size plus 64 MiB), so a
//!   small file cannot expand into a huge tree or loop on a self-reference.
//! - Integers beyond `i64` are an error (no data pickle of the field needs them); floats are f64.
//! - Object arrays (`dtype('O')`) keep their elements as [`PyValue`]s ([`ArrayData::Objects`]).
//! - Structured dtypes (with fields) and sub-classes of `numpy.ndarray` are an error.

use std::cell::RefCell;
use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::rc::Rc;

/// Deepest nesting of the result (lists in dicts in …) that is copied out.
pub const MAX_DEPTH: usize = 200;
/// The owned result may hold at most this many times the input's size (plus 64 MiB).
pub const EXPANSION_FACTOR: usize = 16;

/// Why a pickle was not read. Offsets are byte positions in the pickle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PickleError {
    /// The data ended before `STOP`.
    #[error("truncated at byte {offset} ({what})")]
    Truncated {
        /// Where more input was needed.
        offset: usize,
        /// What was being read.
        what: String,
    },
    /// The pickle imports a callable this reader does not allow.
    #[error(
        "refused global `{module}.{name}` at byte {offset}: pickles are never executed, and only the numpy \
         array reconstruction globals{extra} are accepted"
    )]
    ForbiddenGlobal {
        /// Python module, e.g. `os`.
        module: String,
        /// Name in the module, e.g. `system`.
        name: String,
        /// Opcode position.
        offset: usize,
        /// The caller's extra classes, for the message.
        extra: String,
    },
    /// An opcode this reader refuses or does not know.
    #[error("unsupported opcode {opcode:#04x} ({what}) at byte {offset}")]
    Unsupported {
        /// The opcode byte.
        opcode: u8,
        /// Its pickle name, or why it is refused.
        what: String,
        /// Position.
        offset: usize,
    },
    /// The opcodes are inconsistent (stack underflow, wrong argument types, bad lengths).
    #[error("malformed pickle at byte {offset}: {msg}")]
    Malformed {
        /// Position of the opcode.
        offset: usize,
        /// What is wrong.
        msg: String,
    },
    /// The result would nest too deeply or expand too much (see the module doc).
    #[error("{0}")]
    TooLarge(String),
}

/// Byte order of a numpy dtype.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ByteOrder {
    /// `<`
    Little,
    /// `>`
    Big,
    /// `|`: not applicable (one-byte types, objects, byte strings).
    NotApplicable,
}

/// A numpy dtype: kind letter (`f` float, `i` signed, `u` unsigned, `b` bool, `O` object,
/// `U` unicode, `S` bytes), item size in bytes and byte order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Dtype {
    /// numpy kind letter.
    pub kind: char,
    /// Bytes per element (`U7`: 28).
    pub itemsize: usize,
    /// Byte order.
    pub order: ByteOrder,
}

impl Dtype {
    /// Parses a numpy type string: `<f8`, `f8`, `|b1`, `O8`, `<U7`, `|S4`, `float64`, … Returns
    /// `None` for anything else (structured, datetime, complex).
    pub fn parse(s: &str) -> Option<Dtype> {
        let (order, rest) = match s.chars().next()? {
            '<' => (Some(ByteOrder::Little), &s[1..]),
            '>' => (Some(ByteOrder::Big), &s[1..]),
            '|' => (Some(ByteOrder::NotApplicable), &s[1..]),
            '=' => (Some(ByteOrder::Little), &s[1..]),
            _ => (None, s),
        };
        let named = match rest {
            "float64" | "double" => Some(('f', 8)),
            "float32" | "single" => Some(('f', 4)),
            "float16" | "half" => Some(('f', 2)),
            "int64" => Some(('i', 8)),
            "int32" => Some(('i', 4)),
            "int16" => Some(('i', 2)),
            "int8" => Some(('i', 1)),
            "uint64" => Some(('u', 8)),
            "uint32" => Some(('u', 4)),
            "uint16" => Some(('u', 2)),
            "uint8" => Some(('u', 1)),
            "bool" => Some(('b', 1)),
            "object" | "O" => Some(('O', 8)),
            _ => None,
        };
        let (kind, size) = match named {
            Some(n) => n,
            None => {
                let kind = rest.chars().next()?;
                let n: usize = rest[kind.len_utf8()..].parse().ok()?;
                match kind {
                    'f' if [2, 4, 8].contains(&n) => ('f', n),
                    'i' | 'u' if [1, 2, 4, 8].contains(&n) => (kind, n),
                    'b' if n == 1 => ('b', 1),
                    '?' if n == 1 => ('b', 1),
                    'O' => ('O', 8),
                    'U' => ('U', n.checked_mul(4)?),
                    'S' | 'a' => ('S', n),
                    _ => return None,
                }
            }
        };
        let order = match (kind, size) {
            ('O' | 'S' | 'b', _) | (_, 1) => ByteOrder::NotApplicable,
            _ => order
                .filter(|o| *o != ByteOrder::NotApplicable)
                .unwrap_or(ByteOrder::Little),
        };
        Some(Dtype {
            kind,
            itemsize: size,
            order,
        })
    }

    /// numpy's type string, e.g. `<f8`, `|u1`, `|O`.
    pub fn descr(&self) -> String {
        let o = match self.order {
            ByteOrder::Little => '<',
            ByteOrder::Big => '>',
            ByteOrder::NotApplicable => '|',
        };
        match self.kind {
            'O' => "|O".into(),
            'U' => format!("{o}U{}", self.itemsize / 4),
            k => format!("{o}{k}{}", self.itemsize),
        }
    }

    /// Whether elements are numbers this crate converts to f64 (float, int, uint, bool).
    pub fn is_numeric(&self) -> bool {
        matches!(self.kind, 'f' | 'i' | 'u' | 'b')
    }
}

/// The elements of an [`NdArray`].
#[derive(Clone, Debug, PartialEq)]
pub enum ArrayData {
    /// Raw element bytes (numeric, `U` and `S` dtypes), in the array's memory order.
    Raw(Vec<u8>),
    /// Elements of an object array, in the array's memory order.
    Objects(Vec<PyValue>),
}

/// A numpy array as pickled or stored in `.npy`.
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray {
    /// Shape (empty for a 0-d array / numpy scalar).
    pub shape: Vec<usize>,
    /// Element type.
    pub dtype: Dtype,
    /// Whether `data` is in column-major (Fortran) order.
    pub fortran_order: bool,
    /// The elements.
    pub data: ArrayData,
}

impl NdArray {
    /// Number of elements (product of the shape; 1 for 0-d).
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// `true` when the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Position in `data` of the element at C-order (row-major) flat index `i`.
    fn memory_index(&self, i: usize) -> usize {
        if !self.fortran_order || self.shape.len() < 2 {
            return i;
        }
        // Decompose i in C order, recompose in Fortran order.
        let mut rem = i;
        let mut idx = vec![0usize; self.shape.len()];
        for (d, &n) in self.shape.iter().enumerate().rev() {
            idx[d] = rem % n.max(1);
            rem /= n.max(1);
        }
        let mut m = 0;
        let mut stride = 1;
        for (d, &n) in self.shape.iter().enumerate() {
            m += idx[d] * stride;
            stride *= n;
        }
        m
    }

    /// The elements as f64 in C (row-major) order. Floats, signed and unsigned integers and
    /// bools of either byte order; `Err` names the dtype otherwise.
    pub fn to_f64(&self) -> Result<Vec<f64>, String> {
        let ArrayData::Raw(raw) = &self.data else {
            return Err(format!("dtype {} is not numeric", self.dtype.descr()));
        };
        if !self.dtype.is_numeric() {
            return Err(format!("dtype {} is not numeric", self.dtype.descr()));
        }
        let n = self.len();
        let size = self.dtype.itemsize;
        if raw.len() != n * size {
            return Err(format!(
                "{} bytes of data for {n} elements of {}",
                raw.len(),
                self.dtype.descr()
            ));
        }
        let big = self.dtype.order == ByteOrder::Big;
        let word = |m: usize| -> [u8; 8] {
            let mut b = [0u8; 8];
            let src = &raw[m * size..(m + 1) * size];
            if big {
                for (k, &x) in src.iter().rev().enumerate() {
                    b[k] = x;
                }
            } else {
                b[..size].copy_from_slice(src);
            }
            b
        };
        let conv = |b: [u8; 8]| -> f64 {
            match (self.dtype.kind, size) {
                ('f', 8) => f64::from_le_bytes(b),
                ('f', 4) => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                ('f', 2) => half_to_f64(u16::from_le_bytes([b[0], b[1]])),
                ('i', 8) => i64::from_le_bytes(b) as f64,
                ('i', 4) => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                ('i', 2) => f64::from(i16::from_le_bytes([b[0], b[1]])),
                ('i', 1) => f64::from(b[0] as i8),
                ('u', 8) => u64::from_le_bytes(b) as f64,
                ('u', 4) => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                ('u', 2) => f64::from(u16::from_le_bytes([b[0], b[1]])),
                ('u', 1) => f64::from(b[0]),
                ('b', 1) => f64::from(u8::from(b[0] != 0)),
                _ => f64::NAN,
            }
        };
        Ok((0..n).map(|i| conv(word(self.memory_index(i)))).collect())
    }

    /// The elements of a `U` or `S` array as strings (C order, trailing NULs removed; `S` is
    /// decoded as latin1).
    pub fn to_strings(&self) -> Result<Vec<String>, String> {
        let ArrayData::Raw(raw) = &self.data else {
            return Err("object array, not a string array".into());
        };
        let size = self.dtype.itemsize;
        let n = self.len();
        if raw.len() != n * size {
            return Err("data length does not match the shape".into());
        }
        (0..n)
            .map(|i| {
                let m = self.memory_index(i);
                let b = &raw[m * size..(m + 1) * size];
                match self.dtype.kind {
                    'S' => Ok(b
                        .iter()
                        .take_while(|&&c| c != 0)
                        .map(|&c| c as char)
                        .collect()),
                    'U' => {
                        let mut s = String::new();
                        for c in b.chunks_exact(4) {
                            let arr = [c[0], c[1], c[2], c[3]];
                            let u = if self.dtype.order == ByteOrder::Big {
                                u32::from_be_bytes(arr)
                            } else {
                                u32::from_le_bytes(arr)
                            };
                            if u == 0 {
                                break;
                            }
                            s.push(char::from_u32(u).ok_or("invalid code point")?);
                        }
                        Ok(s)
                    }
                    _ => Err(format!("dtype {} is not a string type", self.dtype.descr())),
                }
            })
            .collect()
    }

    /// The elements of an object array in C order.
    pub fn objects(&self) -> Option<Vec<&PyValue>> {
        match &self.data {
            ArrayData::Objects(v) => {
                Some((0..self.len()).map(|i| &v[self.memory_index(i)]).collect())
            }
            ArrayData::Raw(_) => None,
        }
    }
}

fn half_to_f64(h: u16) -> f64 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((h >> 10) & 0x1f);
    let frac = f64::from(h & 0x3ff);
    sign * match exp {
        0 => frac * 2f64.powi(-24),
        31 if frac == 0.0 => f64::INFINITY,
        31 => f64::NAN,
        e => (1.0 + frac / 1024.0) * 2f64.powi(e - 15),
    }
}

/// An instance of a class the caller allowed: nothing was called, this records what the
/// pickle said.
#[derive(Clone, Debug, PartialEq)]
pub struct PyObject {
    /// Full class name, `module.name` (e.g. `scipy.sparse.csc.csc_matrix`).
    pub class: String,
    /// Constructor arguments (`NEWOBJ`, `REDUCE`, `INST`, `OBJ`).
    pub args: Vec<PyValue>,
    /// The `BUILD` state (usually the instance `__dict__`), if any.
    pub state: Option<Box<PyValue>>,
}

/// A value read from a pickle.
#[derive(Clone, Debug, PartialEq)]
pub enum PyValue {
    /// `None`
    None,
    /// `True` / `False`
    Bool(bool),
    /// An integer (within i64).
    Int(i64),
    /// A float.
    Float(f64),
    /// A text string (Python 2 `str` decoded as latin1, `unicode`, Python 3 `str`).
    Str(String),
    /// `bytes` / `bytearray`.
    Bytes(Vec<u8>),
    /// A list.
    List(Vec<PyValue>),
    /// A tuple.
    Tuple(Vec<PyValue>),
    /// A dict, in insertion order.
    Dict(Vec<(PyValue, PyValue)>),
    /// A set or frozenset.
    Set(Vec<PyValue>),
    /// A numpy array.
    Array(NdArray),
    /// A numpy dtype.
    Dtype(Dtype),
    /// An instance of an allowed class.
    Object(PyObject),
}

impl PyValue {
    /// A short type name for messages: `dict`, `ndarray[<f8; 3×4]`, `scipy.sparse.csc.csc_matrix`.
    pub fn type_name(&self) -> String {
        match self {
            PyValue::None => "None".into(),
            PyValue::Bool(_) => "bool".into(),
            PyValue::Int(_) => "int".into(),
            PyValue::Float(_) => "float".into(),
            PyValue::Str(_) => "str".into(),
            PyValue::Bytes(_) => "bytes".into(),
            PyValue::List(v) => format!("list[{}]", v.len()),
            PyValue::Tuple(v) => format!("tuple[{}]", v.len()),
            PyValue::Dict(_) => "dict".into(),
            PyValue::Set(_) => "set".into(),
            PyValue::Array(a) => format!("ndarray[{}; {:?}]", a.dtype.descr(), a.shape),
            PyValue::Dtype(_) => "dtype".into(),
            PyValue::Object(o) => o.class.clone(),
        }
    }

    /// The value under string key `key` of a dict (`str` or `bytes` keys).
    pub fn get(&self, key: &str) -> Option<&PyValue> {
        match self {
            PyValue::Dict(items) => items.iter().find_map(|(k, v)| match k {
                PyValue::Str(s) if s == key => Some(v),
                PyValue::Bytes(b) if b == key.as_bytes() => Some(v),
                _ => None,
            }),
            _ => None,
        }
    }

    /// The string keys of a dict, in order (other keys are left out).
    pub fn keys(&self) -> Vec<String> {
        match self {
            PyValue::Dict(items) => items
                .iter()
                .filter_map(|(k, _)| match k {
                    PyValue::Str(s) => Some(s.clone()),
                    PyValue::Bytes(b) => Some(b.iter().map(|&c| c as char).collect()),
                    _ => None,
                })
                .collect(),
            _ => vec![],
        }
    }

    /// The string of a `Str`, a latin1 `Bytes`, or a 0-d/1-element string array.
    pub fn as_string(&self) -> Option<String> {
        match self {
            PyValue::Str(s) => Some(s.clone()),
            PyValue::Bytes(b) => Some(b.iter().map(|&c| c as char).collect()),
            PyValue::Array(a) if a.len() == 1 => match a.objects() {
                Some(o) => o[0].as_string(),
                None => a.to_strings().ok()?.into_iter().next(),
            },
            _ => None,
        }
    }

    /// A number as f64 (`Int`, `Float`, `Bool`, or a one-element numeric array).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            PyValue::Int(i) => Some(*i as f64),
            PyValue::Float(f) => Some(*f),
            PyValue::Bool(b) => Some(f64::from(u8::from(*b))),
            PyValue::Array(a) if a.len() == 1 => a.to_f64().ok()?.first().copied(),
            _ => None,
        }
    }

    /// A numeric array or a nest of lists/tuples of numbers and arrays of one shape, as
    /// `(shape, values in C order)`: `[[1, 2], [3, 4]]` and a list of two `[2]` arrays both give
    /// `([2, 2], [1, 2, 3, 4])`. `Err` says where the nest is ragged or not numeric.
    pub fn to_f64_nested(&self) -> Result<(Vec<usize>, Vec<f64>), String> {
        match self {
            PyValue::Array(a) => match a.objects() {
                Some(objs) => nest(&objs, &a.shape),
                None => Ok((a.shape.clone(), a.to_f64()?)),
            },
            PyValue::List(v) | PyValue::Tuple(v) => {
                let refs: Vec<&PyValue> = v.iter().collect();
                nest(&refs, &[v.len()])
            }
            other => match other.as_f64() {
                Some(x) => Ok((vec![], vec![x])),
                None => Err(format!("{} is not a number", other.type_name())),
            },
        }
    }
}

/// Stacks elements of equal shape under an outer shape.
fn nest(items: &[&PyValue], outer: &[usize]) -> Result<(Vec<usize>, Vec<f64>), String> {
    let mut inner: Option<Vec<usize>> = None;
    let mut out = Vec::new();
    for (i, it) in items.iter().enumerate() {
        let (s, v) = it
            .to_f64_nested()
            .map_err(|e| format!("element {i}: {e}"))?;
        match &inner {
            None => inner = Some(s),
            Some(first) if *first != s => {
                return Err(format!(
                    "element {i} has shape {s:?}, element 0 has {first:?} (ragged)"
                ));
            }
            _ => {}
        }
        out.extend(v);
    }
    let mut shape = outer.to_vec();
    shape.extend(inner.unwrap_or_default());
    Ok((shape, out))
}

/// Reads a pickle from bytes with only the built-in (numpy) globals allowed.
pub fn load(bytes: &[u8]) -> Result<PyValue, PickleError> {
    load_with(bytes, &[])
}

/// Reads a pickle; `classes` are extra `module.name` globals that become inert [`PyObject`]s
/// (e.g. `"scipy.sparse.csc.csc_matrix"`; `"chumpy.*"` allows every class of module `chumpy`
/// and its sub-modules).
pub fn load_with(bytes: &[u8], classes: &[&str]) -> Result<PyValue, PickleError> {
    let mut m = Machine {
        data: bytes,
        pos: 0,
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        classes,
        made: Vec::new(),
        made_at: HashSet::new(),
    };
    let v = m.run()?;
    let mut budget = bytes
        .len()
        .saturating_mul(EXPANSION_FACTOR)
        .saturating_add(64 << 20);
    let out = to_owned(&v, 0, &mut budget);
    dismantle(v);
    out
}

/// Drops a value without recursion (a pickle can nest containers a million deep, which a
/// recursive drop would overflow the stack on). Called only on values that are garbage (after
/// [`to_owned`] copied the result, or when the machine is dropped), so a container still shared
/// is emptied in place: that breaks reference cycles (`]2a`, a list appended to itself), which
/// would otherwise leak.
fn dismantle(root: V) {
    let mut work = vec![root];
    // Shared tuples already expanded (by address; all stay alive while `work` holds them).
    let mut expanded = std::collections::HashSet::new();
    while let Some(v) = work.pop() {
        match v {
            V::Tuple(t) => match Rc::try_unwrap(t) {
                Ok(items) => work.extend(items),
                // A tuple cannot be emptied, but a cycle may run through it (a list holding a
                // tuple that holds the list, reachable only from the tuple): its items are
                // visited too, once per tuple, so the containers inside are emptied.
                Err(shared) => {
                    if expanded.insert(Rc::as_ptr(&shared) as usize) {
                        work.extend(shared.iter().cloned());
                    }
                }
            },
            V::List(l) | V::Set(l) => match Rc::try_unwrap(l) {
                Ok(cell) => work.extend(cell.into_inner()),
                Err(shared) => work.extend(shared.borrow_mut().drain(..)),
            },
            V::Dict(d) => {
                let pairs = match Rc::try_unwrap(d) {
                    Ok(cell) => cell.into_inner(),
                    Err(shared) => shared.borrow_mut().drain(..).collect(),
                };
                for (k, x) in pairs {
                    work.push(k);
                    work.push(x);
                }
            }
            V::Object(o) => {
                let (args, state) = match Rc::try_unwrap(o) {
                    Ok(cell) => {
                        let o = cell.into_inner();
                        (o.args, o.state)
                    }
                    Err(shared) => {
                        let mut o = shared.borrow_mut();
                        (std::mem::take(&mut o.args), o.state.take())
                    }
                };
                work.extend(args);
                work.extend(state);
            }
            V::Array(a) => match Rc::try_unwrap(a) {
                Ok(cell) => {
                    if let ArrayBuild::Objects { items, .. } = cell.into_inner() {
                        work.extend(items);
                    }
                }
                Err(shared) => {
                    if let ArrayBuild::Objects { items, .. } = &mut *shared.borrow_mut() {
                        work.append(items);
                    }
                }
            },
            _ => {}
        }
    }
}

impl Drop for Machine<'_> {
    fn drop(&mut self) {
        let mut all: Vec<V> = self.stack.drain(..).collect();
        all.extend(self.memo.drain().map(|(_, v)| v));
        all.append(&mut self.made);
        for v in all {
            dismantle(v);
        }
    }
}

/// Reads a pickle file (see [`load_with`]); errors name the file.
pub fn load_file(path: &Path, classes: &[&str]) -> crate::Result<PyValue> {
    let bytes = crate::limits::read_file(path, crate::limits::MAX_INPUT_FILE_BYTES)?;
    load_with(&bytes, classes)
        .map_err(|e| crate::DataError::invalid(path, format!("pickle not read: {e}")))
}

// ---------------------------------------------------------------------------------------------
// The machine.

/// A known global, replaced by a data constructor.
#[derive(Clone, Debug, PartialEq)]
enum Callable {
    Reconstruct,
    NdarrayClass,
    DtypeClass,
    Scalar,
    FromBuffer,
    CodecsEncode,
    CopyregReconstructor,
    ObjectBase,
    SetClass,
    OrderedDictClass,
    Class(Rc<str>),
}

/// An ndarray under construction: `_reconstruct` makes it `Pending`, `BUILD` fills it. Object
/// arrays keep their (shared) elements until the result is copied out.
#[derive(Debug, Default)]
enum ArrayBuild {
    #[default]
    Pending,
    Raw(NdArray),
    Objects {
        shape: Vec<usize>,
        dtype: Dtype,
        fortran_order: bool,
        items: Vec<V>,
    },
}

#[derive(Debug)]
struct ObjBuild {
    class: Rc<str>,
    args: Vec<V>,
    state: Option<V>,
}

/// Values on the machine's stack; containers are shared like Python objects.
#[derive(Clone, Debug)]
enum V {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(Rc<str>),
    Bytes(Rc<[u8]>),
    Tuple(Rc<Vec<V>>),
    List(Rc<RefCell<Vec<V>>>),
    Dict(Rc<RefCell<Vec<(V, V)>>>),
    Set(Rc<RefCell<Vec<V>>>),
    Global(Callable),
    Array(Rc<RefCell<ArrayBuild>>),
    Dtype(Rc<RefCell<Dtype>>),
    Object(Rc<RefCell<ObjBuild>>),
}

impl V {
    fn kind(&self) -> &'static str {
        match self {
            V::None => "None",
            V::Bool(_) => "bool",
            V::Int(_) => "int",
            V::Float(_) => "float",
            V::Str(_) => "str",
            V::Bytes(_) => "bytes",
            V::Tuple(_) => "tuple",
            V::List(_) => "list",
            V::Dict(_) => "dict",
            V::Set(_) => "set",
            V::Global(_) => "global",
            V::Array(_) => "ndarray",
            V::Dtype(_) => "dtype",
            V::Object(_) => "object",
        }
    }
}

struct Machine<'a> {
    data: &'a [u8],
    pos: usize,
    stack: Vec<V>,
    marks: Vec<usize>,
    memo: HashMap<u64, V>,
    classes: &'a [&'a str],
    /// Every container that was ever on the stack (once each, by address; kept alive here so
    /// an address is never reused): dismantled when the machine drops, so a cycle among
    /// values the pickle dropped during the run (popped, memo entries overwritten) cannot
    /// leak.
    made: Vec<V>,
    made_at: HashSet<usize>,
}

const OP_NAMES: &[(u8, &str)] = &[
    (b'(', "MARK"),
    (b'.', "STOP"),
    (b'0', "POP"),
    (b'1', "POP_MARK"),
    (b'2', "DUP"),
    (b'F', "FLOAT"),
    (b'I', "INT"),
    (b'J', "BININT"),
    (b'K', "BININT1"),
    (b'L', "LONG"),
    (b'M', "BININT2"),
    (b'N', "NONE"),
    (b'P', "PERSID"),
    (b'Q', "BINPERSID"),
    (b'R', "REDUCE"),
    (b'S', "STRING"),
    (b'T', "BINSTRING"),
    (b'U', "SHORT_BINSTRING"),
    (b'V', "UNICODE"),
    (b'X', "BINUNICODE"),
    (b'a', "APPEND"),
    (b'b', "BUILD"),
    (b'c', "GLOBAL"),
    (b'd', "DICT"),
    (b'}', "EMPTY_DICT"),
    (b'e', "APPENDS"),
    (b'g', "GET"),
    (b'h', "BINGET"),
    (b'i', "INST"),
    (b'j', "LONG_BINGET"),
    (b'l', "LIST"),
    (b']', "EMPTY_LIST"),
    (b'o', "OBJ"),
    (b'p', "PUT"),
    (b'q', "BINPUT"),
    (b'r', "LONG_BINPUT"),
    (b's', "SETITEM"),
    (b't', "TUPLE"),
    (b')', "EMPTY_TUPLE"),
    (b'u', "SETITEMS"),
    (b'G', "BINFLOAT"),
    (0x80, "PROTO"),
    (0x81, "NEWOBJ"),
    (0x82, "EXT1"),
    (0x83, "EXT2"),
    (0x84, "EXT4"),
    (0x85, "TUPLE1"),
    (0x86, "TUPLE2"),
    (0x87, "TUPLE3"),
    (0x88, "NEWTRUE"),
    (0x89, "NEWFALSE"),
    (0x8a, "LONG1"),
    (0x8b, "LONG4"),
    (b'B', "BINBYTES"),
    (b'C', "SHORT_BINBYTES"),
    (0x8c, "SHORT_BINUNICODE"),
    (0x8d, "BINUNICODE8"),
    (0x8e, "BINBYTES8"),
    (0x8f, "EMPTY_SET"),
    (0x90, "ADDITEMS"),
    (0x91, "FROZENSET"),
    (0x92, "NEWOBJ_EX"),
    (0x93, "STACK_GLOBAL"),
    (0x94, "MEMOIZE"),
    (0x95, "FRAME"),
    (0x96, "BYTEARRAY8"),
    (0x97, "NEXT_BUFFER"),
    (0x98, "READONLY_BUFFER"),
];

fn op_name(op: u8) -> &'static str {
    OP_NAMES
        .iter()
        .find(|(b, _)| *b == op)
        .map(|(_, n)| *n)
        .unwrap_or("unknown")
}

fn latin1(b: &[u8]) -> String {
    b.iter().map(|&c| c as char).collect()
}

impl<'a> Machine<'a> {
    /// Pushes onto the stack; a container is also remembered in `made` (see there).
    fn push(&mut self, v: V) {
        let at = match &v {
            V::Tuple(t) => Some(Rc::as_ptr(t) as *const () as usize),
            V::List(l) | V::Set(l) => Some(Rc::as_ptr(l) as *const () as usize),
            V::Dict(d) => Some(Rc::as_ptr(d) as *const () as usize),
            V::Object(o) => Some(Rc::as_ptr(o) as *const () as usize),
            V::Array(a) => Some(Rc::as_ptr(a) as *const () as usize),
            _ => None,
        };
        if let Some(at) = at
            && self.made_at.insert(at)
        {
            self.made.push(v.clone());
        }
        self.stack.push(v);
    }

    fn malformed(&self, at: usize, msg: impl Into<String>) -> PickleError {
        PickleError::Malformed {
            offset: at,
            msg: msg.into(),
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], PickleError> {
        if self.data.len() - self.pos < n {
            return Err(PickleError::Truncated {
                offset: self.data.len(),
                what: format!(
                    "{what}: {n} bytes needed, {} left",
                    self.data.len() - self.pos
                ),
            });
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn u8(&mut self, what: &str) -> Result<u8, PickleError> {
        Ok(self.take(1, what)?[0])
    }

    fn u16(&mut self, what: &str) -> Result<u16, PickleError> {
        let b = self.take(2, what)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    fn i32(&mut self, what: &str) -> Result<i32, PickleError> {
        let b = self.take(4, what)?;
        Ok(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u32(&mut self, what: &str) -> Result<u32, PickleError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self, what: &str) -> Result<u64, PickleError> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    /// A `\n`-terminated line without the newline (text opcodes).
    fn line(&mut self, what: &str) -> Result<&'a [u8], PickleError> {
        match self.data[self.pos..].iter().position(|&b| b == b'\n') {
            Some(n) => {
                let s = &self.data[self.pos..self.pos + n];
                self.pos += n + 1;
                Ok(s)
            }
            None => Err(PickleError::Truncated {
                offset: self.data.len(),
                what: format!("{what}: no end of line"),
            }),
        }
    }

    fn len_from(&self, at: usize, n: u64) -> Result<usize, PickleError> {
        let n = usize::try_from(n).map_err(|_| self.malformed(at, "length overflows"))?;
        Ok(n)
    }

    fn pop(&mut self, at: usize) -> Result<V, PickleError> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err(self.malformed(at, "stack underflow"));
        }
        Ok(self.stack.pop().expect("checked"))
    }

    fn top(&self, at: usize) -> Result<&V, PickleError> {
        self.stack
            .last()
            .ok_or_else(|| self.malformed(at, "empty stack"))
    }

    fn pop_mark(&mut self, at: usize) -> Result<Vec<V>, PickleError> {
        let m = self
            .marks
            .pop()
            .ok_or_else(|| self.malformed(at, "no MARK"))?;
        Ok(self.stack.split_off(m))
    }

    fn resolve(&self, module: &str, name: &str, at: usize) -> Result<Callable, PickleError> {
        let np_multiarray = matches!(module, "numpy.core.multiarray" | "numpy._core.multiarray");
        let np_numeric = matches!(module, "numpy.core.numeric" | "numpy._core.numeric");
        let c = match (module, name) {
            (_, "_reconstruct") if np_multiarray => Callable::Reconstruct,
            (_, "scalar") if np_multiarray => Callable::Scalar,
            (_, "_frombuffer") if np_numeric => Callable::FromBuffer,
            ("numpy", "ndarray") => Callable::NdarrayClass,
            ("numpy", "dtype") => Callable::DtypeClass,
            ("_codecs", "encode") => Callable::CodecsEncode,
            ("copy_reg" | "copyreg", "_reconstructor") => Callable::CopyregReconstructor,
            ("__builtin__" | "builtins", "object") => Callable::ObjectBase,
            ("__builtin__" | "builtins", "set" | "frozenset") => Callable::SetClass,
            ("collections", "OrderedDict") => Callable::OrderedDictClass,
            _ => {
                let full = format!("{module}.{name}");
                let allowed = self.classes.iter().any(|c| match c.strip_suffix(".*") {
                    Some(prefix) => module == prefix || module.starts_with(&format!("{prefix}.")),
                    None => *c == full,
                });
                match allowed {
                    true => Callable::Class(Rc::from(full.as_str())),
                    false => {
                        return Err(PickleError::ForbiddenGlobal {
                            module: module.into(),
                            name: name.into(),
                            offset: at,
                            extra: if self.classes.is_empty() {
                                String::new()
                            } else {
                                format!(" (and the classes {})", self.classes.join(", "))
                            },
                        });
                    }
                }
            }
        };
        Ok(c)
    }

    fn run(&mut self) -> Result<V, PickleError> {
        loop {
            let at = self.pos;
            let op = self.u8("opcode")?;
            match op {
                b'.' => {
                    let v = self.pop(at)?;
                    if !self.stack.is_empty() || !self.marks.is_empty() {
                        return Err(self.malformed(at, "STOP with values left on the stack"));
                    }
                    return Ok(v);
                }
                0x80 => {
                    let p = self.u8("protocol")?;
                    if p > 5 {
                        return Err(self.malformed(at, format!("protocol {p} is not known")));
                    }
                }
                0x95 => {
                    // FRAME: the frame length; the opcodes continue in line.
                    let _ = self.u64("frame length")?;
                }
                b'(' => self.marks.push(self.stack.len()),
                b'0' => {
                    self.pop(at)?;
                }
                b'1' => {
                    self.pop_mark(at)?;
                }
                b'2' => {
                    let v = self.top(at)?.clone();
                    self.push(v);
                }
                b'N' => self.push(V::None),
                0x88 => self.push(V::Bool(true)),
                0x89 => self.push(V::Bool(false)),
                b'I' => {
                    let l = latin1(self.line("INT")?);
                    let v = match l.trim() {
                        "00" => V::Bool(false),
                        "01" => V::Bool(true),
                        s => V::Int(
                            s.parse()
                                .map_err(|_| self.malformed(at, format!("INT `{s}`")))?,
                        ),
                    };
                    self.push(v);
                }
                b'L' => {
                    let l = latin1(self.line("LONG")?);
                    let s = l.trim().trim_end_matches('L');
                    let v: i64 = s
                        .parse()
                        .map_err(|_| self.malformed(at, format!("LONG `{s}` (beyond i64?)")))?;
                    self.push(V::Int(v));
                }
                b'J' => {
                    let v = self.i32("BININT")?;
                    self.push(V::Int(i64::from(v)));
                }
                b'K' => {
                    let v = self.u8("BININT1")?;
                    self.push(V::Int(i64::from(v)));
                }
                b'M' => {
                    let v = self.u16("BININT2")?;
                    self.push(V::Int(i64::from(v)));
                }
                0x8a | 0x8b => {
                    let n = if op == 0x8a {
                        u64::from(self.u8("LONG1 length")?)
                    } else {
                        u64::from(self.u32("LONG4 length")?)
                    };
                    let n = self.len_from(at, n)?;
                    let b = self.take(n, "LONG bytes")?;
                    self.push(V::Int(
                        long_bytes(b).ok_or_else(|| self.malformed(at, "integer beyond i64"))?,
                    ));
                }
                b'F' => {
                    let l = latin1(self.line("FLOAT")?);
                    let v: f64 = l
                        .trim()
                        .parse()
                        .map_err(|_| self.malformed(at, format!("FLOAT `{l}`")))?;
                    self.push(V::Float(v));
                }
                b'G' => {
                    let b = self.take(8, "BINFLOAT")?;
                    let mut a = [0u8; 8];
                    a.copy_from_slice(b);
                    self.push(V::Float(f64::from_be_bytes(a)));
                }
                b'S' => {
                    let l = self.line("STRING")?;
                    let bytes = unquote_py2(l).ok_or_else(|| {
                        self.malformed(at, "STRING is not a quoted Python string literal")
                    })?;
                    self.push(V::Str(Rc::from(latin1(&bytes))));
                }
                b'T' => {
                    let n = self.i32("BINSTRING length")?;
                    if n < 0 {
                        return Err(self.malformed(at, "negative BINSTRING length"));
                    }
                    let b = self.take(n as usize, "BINSTRING")?;
                    self.push(V::Str(Rc::from(latin1(b))));
                }
                b'U' => {
                    let n = self.u8("SHORT_BINSTRING length")?;
                    let b = self.take(usize::from(n), "SHORT_BINSTRING")?;
                    self.push(V::Str(Rc::from(latin1(b))));
                }
                b'V' => {
                    let l = self.line("UNICODE")?;
                    let s = raw_unicode_escape(l)
                        .ok_or_else(|| self.malformed(at, "bad raw-unicode-escape in UNICODE"))?;
                    self.push(V::Str(Rc::from(s)));
                }
                b'X' | 0x8c | 0x8d => {
                    let n = match op {
                        b'X' => u64::from(self.u32("BINUNICODE length")?),
                        0x8c => u64::from(self.u8("SHORT_BINUNICODE length")?),
                        _ => self.u64("BINUNICODE8 length")?,
                    };
                    let n = self.len_from(at, n)?;
                    let b = self.take(n, op_name(op))?;
                    let s = std::str::from_utf8(b)
                        .map_err(|_| self.malformed(at, "string is not UTF-8"))?;
                    self.push(V::Str(Rc::from(s)));
                }
                b'B' | b'C' | 0x8e | 0x96 => {
                    let n = match op {
                        b'B' => u64::from(self.u32("BINBYTES length")?),
                        b'C' => u64::from(self.u8("SHORT_BINBYTES length")?),
                        _ => self.u64("BINBYTES8 length")?,
                    };
                    let n = self.len_from(at, n)?;
                    let b = self.take(n, op_name(op))?;
                    self.push(V::Bytes(Rc::from(b)));
                }
                b')' => self.push(V::Tuple(Rc::new(vec![]))),
                b't' => {
                    let items = self.pop_mark(at)?;
                    self.push(V::Tuple(Rc::new(items)));
                }
                0x85..=0x87 => {
                    let n = usize::from(op - 0x84);
                    let mut items = Vec::with_capacity(n);
                    for _ in 0..n {
                        items.push(self.pop(at)?);
                    }
                    items.reverse();
                    self.push(V::Tuple(Rc::new(items)));
                }
                b']' => self.push(V::List(Rc::new(RefCell::new(vec![])))),
                b'l' => {
                    let items = self.pop_mark(at)?;
                    self.push(V::List(Rc::new(RefCell::new(items))));
                }
                b'a' => {
                    let v = self.pop(at)?;
                    match self.top(at)? {
                        V::List(l) => l.borrow_mut().push(v),
                        other => {
                            return Err(self.malformed(at, format!("APPEND to a {}", other.kind())));
                        }
                    }
                }
                b'e' => {
                    let items = self.pop_mark(at)?;
                    match self.top(at)? {
                        V::List(l) => l.borrow_mut().extend(items),
                        other => {
                            return Err(
                                self.malformed(at, format!("APPENDS to a {}", other.kind()))
                            );
                        }
                    }
                }
                b'}' => self.push(V::Dict(Rc::new(RefCell::new(vec![])))),
                b'd' => {
                    let items = self.pop_mark(at)?;
                    let d = pairs(items).ok_or_else(|| self.malformed(at, "odd DICT items"))?;
                    self.push(V::Dict(Rc::new(RefCell::new(d))));
                }
                b's' => {
                    let v = self.pop(at)?;
                    let k = self.pop(at)?;
                    self.dict_insert(at, vec![(k, v)])?;
                }
                b'u' => {
                    let items = self.pop_mark(at)?;
                    let d = pairs(items).ok_or_else(|| self.malformed(at, "odd SETITEMS"))?;
                    self.dict_insert(at, d)?;
                }
                0x8f => self.push(V::Set(Rc::new(RefCell::new(vec![])))),
                0x90 => {
                    let items = self.pop_mark(at)?;
                    match self.top(at)? {
                        V::Set(s) => s.borrow_mut().extend(items),
                        other => {
                            return Err(
                                self.malformed(at, format!("ADDITEMS to a {}", other.kind()))
                            );
                        }
                    }
                }
                0x91 => {
                    let items = self.pop_mark(at)?;
                    self.push(V::Set(Rc::new(RefCell::new(items))));
                }
                b'p' => {
                    let l = latin1(self.line("PUT")?);
                    let i: u64 = l
                        .trim()
                        .parse()
                        .map_err(|_| self.malformed(at, "PUT index"))?;
                    let v = self.top(at)?.clone();
                    self.memo.insert(i, v);
                }
                b'q' => {
                    let i = u64::from(self.u8("BINPUT")?);
                    let v = self.top(at)?.clone();
                    self.memo.insert(i, v);
                }
                b'r' => {
                    let i = u64::from(self.u32("LONG_BINPUT")?);
                    let v = self.top(at)?.clone();
                    self.memo.insert(i, v);
                }
                0x94 => {
                    let i = self.memo.len() as u64;
                    let v = self.top(at)?.clone();
                    self.memo.insert(i, v);
                }
                b'g' | b'h' | b'j' => {
                    let i = match op {
                        b'g' => {
                            let l = latin1(self.line("GET")?);
                            l.trim()
                                .parse()
                                .map_err(|_| self.malformed(at, "GET index"))?
                        }
                        b'h' => u64::from(self.u8("BINGET")?),
                        _ => u64::from(self.u32("LONG_BINGET")?),
                    };
                    let v =
                        self.memo.get(&i).cloned().ok_or_else(|| {
                            self.malformed(at, format!("memo {i} was never stored"))
                        })?;
                    self.push(v);
                }
                b'c' | b'i' => {
                    let module = latin1(self.line("GLOBAL module")?);
                    let name = latin1(self.line("GLOBAL name")?);
                    let c = self.resolve(&module, &name, at)?;
                    if op == b'c' {
                        self.push(V::Global(c));
                    } else {
                        let args = self.pop_mark(at)?;
                        let v = self.call(at, c, args)?;
                        self.push(v);
                    }
                }
                0x93 => {
                    let name = self.pop(at)?;
                    let module = self.pop(at)?;
                    let (V::Str(module), V::Str(name)) = (module, name) else {
                        return Err(self.malformed(at, "STACK_GLOBAL needs two strings"));
                    };
                    let c = self.resolve(&module, &name, at)?;
                    self.push(V::Global(c));
                }
                b'o' => {
                    let mut items = self.pop_mark(at)?;
                    if items.is_empty() {
                        return Err(self.malformed(at, "OBJ without a class"));
                    }
                    let cls = items.remove(0);
                    let V::Global(c) = cls else {
                        return Err(self.malformed(at, "OBJ class is not a global"));
                    };
                    let v = self.call(at, c, items)?;
                    self.push(v);
                }
                b'R' => {
                    let args = self.pop(at)?;
                    let f = self.pop(at)?;
                    let V::Tuple(args) = args else {
                        return Err(self.malformed(at, "REDUCE arguments are not a tuple"));
                    };
                    let V::Global(c) = f else {
                        return Err(self
                            .malformed(at, format!("REDUCE of a {} (not a callable)", f.kind())));
                    };
                    let v = self.call(at, c, args.as_ref().clone())?;
                    self.push(v);
                }
                0x81 | 0x92 => {
                    let kwargs = if op == 0x92 {
                        Some(self.pop(at)?)
                    } else {
                        None
                    };
                    let args = self.pop(at)?;
                    let cls = self.pop(at)?;
                    if matches!(&kwargs, Some(V::Dict(d)) if !d.borrow().is_empty()) {
                        return Err(self.malformed(at, "NEWOBJ_EX with keyword arguments"));
                    }
                    let (V::Global(Callable::Class(class)), V::Tuple(args)) = (cls, args) else {
                        return Err(self.malformed(at, "NEWOBJ needs an allowed class and a tuple"));
                    };
                    self.push(V::Object(Rc::new(RefCell::new(ObjBuild {
                        class,
                        args: args.as_ref().clone(),
                        state: None,
                    }))));
                }
                b'b' => {
                    let state = self.pop(at)?;
                    let obj = self.top(at)?.clone();
                    self.build(at, &obj, state)?;
                }
                b'P' | b'Q' | 0x82..=0x84 | 0x97 | 0x98 => {
                    return Err(PickleError::Unsupported {
                        opcode: op,
                        what: format!(
                            "{}: persistent ids, the extension registry and out-of-band buffers are refused",
                            op_name(op)
                        ),
                        offset: at,
                    });
                }
                _ => {
                    return Err(PickleError::Unsupported {
                        opcode: op,
                        what: op_name(op).into(),
                        offset: at,
                    });
                }
            }
        }
    }

    fn dict_insert(&mut self, at: usize, items: Vec<(V, V)>) -> Result<(), PickleError> {
        match self.top(at)? {
            V::Dict(d) => {
                let mut d = d.borrow_mut();
                for (k, v) in items {
                    // Later values replace earlier ones with an equal simple key.
                    if let Some(slot) = d.iter_mut().find(|(k2, _)| simple_eq(k2, &k)) {
                        slot.1 = v;
                    } else {
                        d.push((k, v));
                    }
                }
                Ok(())
            }
            other => Err(self.malformed(at, format!("SETITEM on a {}", other.kind()))),
        }
    }

    /// The data constructor of an allowed global.
    fn call(&mut self, at: usize, c: Callable, args: Vec<V>) -> Result<V, PickleError> {
        match c {
            Callable::Reconstruct => {
                match args.first() {
                    Some(V::Global(Callable::NdarrayClass)) => {}
                    Some(V::Global(other)) => {
                        return Err(self.malformed(
                            at,
                            format!("_reconstruct of {other:?}: only numpy.ndarray is supported"),
                        ));
                    }
                    _ => return Err(self.malformed(at, "_reconstruct without a class")),
                }
                Ok(V::Array(Rc::new(RefCell::new(ArrayBuild::default()))))
            }
            Callable::DtypeClass => {
                let Some(V::Str(s)) = args.first() else {
                    return Err(self.malformed(at, "numpy.dtype needs a type string"));
                };
                let d = Dtype::parse(s).ok_or_else(|| {
                    self.malformed(
                        at,
                        format!("dtype `{s}` is not supported (numbers, objects, strings)"),
                    )
                })?;
                Ok(V::Dtype(Rc::new(RefCell::new(d))))
            }
            Callable::Scalar => {
                let (Some(V::Dtype(d)), Some(data)) = (args.first(), args.get(1)) else {
                    return Err(self.malformed(at, "numpy scalar needs (dtype, data)"));
                };
                let dtype = d.borrow().clone();
                let a = if dtype.kind == 'O' {
                    ArrayBuild::Objects {
                        shape: vec![],
                        dtype,
                        fortran_order: false,
                        items: vec![data.clone()],
                    }
                } else {
                    let raw = self.raw_bytes(at, data)?;
                    ArrayBuild::Raw(self.make_array(at, vec![], dtype, false, raw)?)
                };
                Ok(V::Array(Rc::new(RefCell::new(a))))
            }
            Callable::FromBuffer => {
                let (Some(buf), Some(V::Dtype(d)), Some(V::Tuple(shape))) =
                    (args.first(), args.get(1), args.get(2))
                else {
                    return Err(
                        self.malformed(at, "_frombuffer needs (buffer, dtype, shape, order)")
                    );
                };
                let fortran = matches!(args.get(3), Some(V::Str(s)) if s.as_ref() == "F");
                let shape = self.shape(at, shape)?;
                let dtype = d.borrow().clone();
                let raw = self.raw_bytes(at, buf)?;
                let a = self.make_array(at, shape, dtype, fortran, raw)?;
                Ok(V::Array(Rc::new(RefCell::new(ArrayBuild::Raw(a)))))
            }
            Callable::CodecsEncode => {
                let (Some(V::Str(s)), enc) = (args.first(), args.get(1)) else {
                    return Err(self.malformed(at, "_codecs.encode needs a string"));
                };
                let enc = match enc {
                    Some(V::Str(e)) => e.to_ascii_lowercase(),
                    None => "utf-8".into(),
                    _ => return Err(self.malformed(at, "_codecs.encode encoding")),
                };
                let b: Vec<u8> = match enc.as_str() {
                    "latin1" | "latin-1" | "iso-8859-1" | "iso8859-1" => s
                        .chars()
                        .map(|c| u8::try_from(u32::from(c)))
                        .collect::<Result<_, _>>()
                        .map_err(|_| self.malformed(at, "latin1 string above U+00FF"))?,
                    "utf-8" | "utf8" => s.as_bytes().to_vec(),
                    other => {
                        return Err(self.malformed(at, format!("_codecs.encode to `{other}`")));
                    }
                };
                Ok(V::Bytes(Rc::from(b)))
            }
            Callable::CopyregReconstructor => {
                let (Some(V::Global(cls)), Some(V::Global(Callable::ObjectBase))) =
                    (args.first(), args.get(1))
                else {
                    return Err(self.malformed(
                        at,
                        "copy_reg._reconstructor needs an allowed class and object",
                    ));
                };
                if !matches!(args.get(2), Some(V::None) | None) {
                    return Err(self.malformed(at, "copy_reg._reconstructor with a base state"));
                }
                match cls {
                    Callable::Class(class) => Ok(V::Object(Rc::new(RefCell::new(ObjBuild {
                        class: class.clone(),
                        args: vec![],
                        state: None,
                    })))),
                    other => {
                        Err(self.malformed(at, format!("copy_reg._reconstructor of {other:?}")))
                    }
                }
            }
            Callable::Class(class) => Ok(V::Object(Rc::new(RefCell::new(ObjBuild {
                class,
                args,
                state: None,
            })))),
            Callable::SetClass => {
                let items = match args.first() {
                    None => vec![],
                    Some(V::List(l)) | Some(V::Set(l)) => l.borrow().clone(),
                    Some(V::Tuple(t)) => t.as_ref().clone(),
                    Some(other) => {
                        return Err(self.malformed(at, format!("set() of a {}", other.kind())));
                    }
                };
                Ok(V::Set(Rc::new(RefCell::new(items))))
            }
            Callable::OrderedDictClass => {
                let items = match args.first() {
                    None => vec![],
                    Some(V::List(l)) => {
                        let mut out = vec![];
                        for it in l.borrow().iter() {
                            match it {
                                V::Tuple(kv) if kv.len() == 2 => {
                                    out.push((kv[0].clone(), kv[1].clone()))
                                }
                                _ => {
                                    return Err(
                                        self.malformed(at, "OrderedDict items are not pairs")
                                    );
                                }
                            }
                        }
                        out
                    }
                    Some(other) => {
                        return Err(
                            self.malformed(at, format!("OrderedDict() of a {}", other.kind()))
                        );
                    }
                };
                Ok(V::Dict(Rc::new(RefCell::new(items))))
            }
            Callable::NdarrayClass | Callable::ObjectBase => Err(self.malformed(
                at,
                "calling numpy.ndarray or object directly is not supported",
            )),
        }
    }

    fn raw_bytes(&self, at: usize, v: &V) -> Result<Vec<u8>, PickleError> {
        match v {
            V::Bytes(b) => Ok(b.to_vec()),
            V::Str(s) => s
                .chars()
                .map(|c| u8::try_from(u32::from(c)))
                .collect::<Result<_, _>>()
                .map_err(|_| self.malformed(at, "array data string above U+00FF")),
            other => Err(self.malformed(at, format!("array data is a {}", other.kind()))),
        }
    }

    fn shape(&self, at: usize, t: &[V]) -> Result<Vec<usize>, PickleError> {
        t.iter()
            .map(|d| match d {
                V::Int(n) if *n >= 0 => Ok(*n as usize),
                _ => Err(self.malformed(at, "array shape is not a tuple of sizes")),
            })
            .collect()
    }

    fn make_array(
        &self,
        at: usize,
        shape: Vec<usize>,
        dtype: Dtype,
        fortran_order: bool,
        raw: Vec<u8>,
    ) -> Result<NdArray, PickleError> {
        let n = shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .and_then(|n| n.checked_mul(dtype.itemsize))
            .ok_or_else(|| self.malformed(at, "array size overflows"))?;
        if raw.len() != n {
            return Err(self.malformed(
                at,
                format!(
                    "array {shape:?} of {} needs {n} bytes, the pickle has {}",
                    dtype.descr(),
                    raw.len()
                ),
            ));
        }
        Ok(NdArray {
            shape,
            dtype,
            fortran_order,
            data: ArrayData::Raw(raw),
        })
    }

    fn build(&mut self, at: usize, obj: &V, state: V) -> Result<(), PickleError> {
        match obj {
            V::Array(a) => {
                let V::Tuple(t) = &state else {
                    return Err(self.malformed(at, "ndarray state is not a tuple"));
                };
                let t: &[V] = t.as_ref();
                let t = match t.len() {
                    5 => &t[1..],
                    4 => t,
                    n => return Err(self.malformed(at, format!("ndarray state of {n} items"))),
                };
                let (V::Tuple(shape), V::Dtype(d), fortran, data) = (&t[0], &t[1], &t[2], &t[3])
                else {
                    return Err(
                        self.malformed(at, "ndarray state is not (shape, dtype, fortran, data)")
                    );
                };
                let fortran = match fortran {
                    V::Bool(b) => *b,
                    V::Int(i) => *i != 0,
                    _ => return Err(self.malformed(at, "ndarray fortran flag")),
                };
                let shape = self.shape(at, shape)?;
                let dtype = d.borrow().clone();
                let built = if dtype.kind == 'O' {
                    let V::List(items) = data else {
                        return Err(self.malformed(at, "object array data is not a list"));
                    };
                    let items = items.borrow().clone();
                    if items.len() != shape.iter().product::<usize>() {
                        return Err(self.malformed(
                            at,
                            format!("object array {shape:?} with {} items", items.len()),
                        ));
                    }
                    ArrayBuild::Objects {
                        shape,
                        dtype,
                        fortran_order: fortran,
                        items,
                    }
                } else {
                    let raw = self.raw_bytes(at, data)?;
                    ArrayBuild::Raw(self.make_array(at, shape, dtype, fortran, raw)?)
                };
                *a.borrow_mut() = built;
                Ok(())
            }
            V::Dtype(d) => {
                let V::Tuple(t) = &state else {
                    return Err(self.malformed(at, "dtype state is not a tuple"));
                };
                if t.len() < 2 {
                    return Err(self.malformed(at, "short dtype state"));
                }
                // (version, byteorder, subarray, names, fields, elsize, alignment, flags[, metadata])
                if t.len() >= 5 && (!matches!(t[3], V::None) || !matches!(t[4], V::None)) {
                    return Err(
                        self.malformed(at, "structured dtypes (with fields) are not supported")
                    );
                }
                if t.len() >= 3 && !matches!(t[2], V::None) {
                    return Err(self.malformed(at, "sub-array dtypes are not supported"));
                }
                let mut d = d.borrow_mut();
                if let V::Str(o) = &t[1] {
                    d.order = match (o.as_ref(), d.kind, d.itemsize) {
                        (_, 'O' | 'S' | 'b', _) | (_, _, 1) => ByteOrder::NotApplicable,
                        (">", _, _) => ByteOrder::Big,
                        ("<" | "=" | "|", _, _) => ByteOrder::Little,
                        (o, _, _) => {
                            return Err(self.malformed(at, format!("dtype byte order `{o}`")));
                        }
                    };
                }
                match t.get(5) {
                    Some(V::Int(e)) if *e > 0 && (d.kind == 'U' || d.kind == 'S') => {
                        d.itemsize = *e as usize;
                    }
                    _ => {}
                }
                Ok(())
            }
            V::Object(o) => {
                o.borrow_mut().state = Some(state);
                Ok(())
            }
            other => Err(self.malformed(at, format!("BUILD on a {}", other.kind()))),
        }
    }
}

fn pairs(items: Vec<V>) -> Option<Vec<(V, V)>> {
    if items.len() % 2 == 1 {
        return None;
    }
    let mut out = Vec::with_capacity(items.len() / 2);
    let mut it = items.into_iter();
    while let (Some(k), Some(v)) = (it.next(), it.next()) {
        out.push((k, v));
    }
    Some(out)
}

fn simple_eq(a: &V, b: &V) -> bool {
    match (a, b) {
        (V::Str(x), V::Str(y)) => x == y,
        (V::Bytes(x), V::Bytes(y)) => x == y,
        (V::Int(x), V::Int(y)) => x == y,
        (V::Bool(x), V::Bool(y)) => x == y,
        (V::None, V::None) => true,
        _ => false,
    }
}

/// Little-endian two's complement (LONG1 / LONG4) within i64.
fn long_bytes(b: &[u8]) -> Option<i64> {
    if b.is_empty() {
        return Some(0);
    }
    let neg = b[b.len() - 1] & 0x80 != 0;
    let fill = if neg { 0xff } else { 0 };
    if b.len() > 8 {
        // Accept only pure sign extension beyond 8 bytes.
        if b[8..].iter().any(|&x| x != fill) || ((b[7] & 0x80 != 0) != neg) {
            return None;
        }
    }
    let mut a = [fill; 8];
    for (i, &x) in b.iter().take(8).enumerate() {
        a[i] = x;
    }
    Some(i64::from_le_bytes(a))
}

/// A Python 2 `repr` string literal (`'…'` or `"…"`) to its bytes.
fn unquote_py2(line: &[u8]) -> Option<Vec<u8>> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    let q = *line.first()?;
    if !(q == b'\'' || q == b'"') || line.len() < 2 || *line.last()? != q {
        return None;
    }
    let body = &line[1..line.len() - 1];
    let mut out = Vec::with_capacity(body.len());
    let mut i = 0;
    while i < body.len() {
        let c = body[i];
        if c != b'\\' {
            out.push(c);
            i += 1;
            continue;
        }
        let e = *body.get(i + 1)?;
        i += 2;
        match e {
            b'\\' => out.push(b'\\'),
            b'\'' => out.push(b'\''),
            b'"' => out.push(b'"'),
            b'n' => out.push(b'\n'),
            b'r' => out.push(b'\r'),
            b't' => out.push(b'\t'),
            b'a' => out.push(0x07),
            b'b' => out.push(0x08),
            b'f' => out.push(0x0c),
            b'v' => out.push(0x0b),
            b'\n' => {}
            b'x' => {
                let h = std::str::from_utf8(body.get(i..i + 2)?).ok()?;
                out.push(u8::from_str_radix(h, 16).ok()?);
                i += 2;
            }
            b'0'..=b'7' => {
                let mut v = u32::from(e - b'0');
                let mut k = 0;
                while k < 2 && i < body.len() && (b'0'..=b'7').contains(&body[i]) {
                    v = v * 8 + u32::from(body[i] - b'0');
                    i += 1;
                    k += 1;
                }
                out.push(u8::try_from(v & 0xff).ok()?);
            }
            other => {
                out.push(b'\\');
                out.push(other);
            }
        }
    }
    Some(out)
}

/// Python's `raw-unicode-escape` decoding (protocol-0 `UNICODE`).
fn raw_unicode_escape(b: &[u8]) -> Option<String> {
    let mut s = String::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'\\' && i + 1 < b.len() && (b[i + 1] == b'u' || b[i + 1] == b'U') {
            let n = if b[i + 1] == b'u' { 4 } else { 8 };
            let h = std::str::from_utf8(b.get(i + 2..i + 2 + n)?).ok()?;
            s.push(char::from_u32(u32::from_str_radix(h, 16).ok()?)?);
            i += 2 + n;
        } else {
            s.push(b[i] as char);
            i += 1;
        }
    }
    Some(s)
}

/// Copies a machine value into an owned [`PyValue`], bounded by depth and `budget` (bytes).
fn to_owned(v: &V, depth: usize, budget: &mut usize) -> Result<PyValue, PickleError> {
    if depth > MAX_DEPTH {
        return Err(PickleError::TooLarge(format!(
            "nesting deeper than {MAX_DEPTH} (a self-referencing structure?)"
        )));
    }
    let mut spend = |n: usize| -> Result<(), PickleError> {
        if *budget < n {
            return Err(PickleError::TooLarge(
                "the pickle expands far beyond its size (shared references repeated); refused"
                    .into(),
            ));
        }
        *budget -= n;
        Ok(())
    };
    spend(16)?;
    let d = depth + 1;
    Ok(match v {
        V::None => PyValue::None,
        V::Bool(b) => PyValue::Bool(*b),
        V::Int(i) => PyValue::Int(*i),
        V::Float(f) => PyValue::Float(*f),
        V::Str(s) => {
            spend(s.len())?;
            PyValue::Str(s.to_string())
        }
        V::Bytes(b) => {
            spend(b.len())?;
            PyValue::Bytes(b.to_vec())
        }
        V::Tuple(t) => PyValue::Tuple(
            t.iter()
                .map(|x| to_owned(x, d, budget))
                .collect::<Result<_, _>>()?,
        ),
        V::List(l) => PyValue::List(
            l.borrow()
                .iter()
                .map(|x| to_owned(x, d, budget))
                .collect::<Result<_, _>>()?,
        ),
        V::Set(l) => PyValue::Set(
            l.borrow()
                .iter()
                .map(|x| to_owned(x, d, budget))
                .collect::<Result<_, _>>()?,
        ),
        V::Dict(m) => PyValue::Dict(
            m.borrow()
                .iter()
                .map(|(k, x)| Ok((to_owned(k, d, budget)?, to_owned(x, d, budget)?)))
                .collect::<Result<_, PickleError>>()?,
        ),
        V::Global(c) => {
            return Err(PickleError::Malformed {
                offset: 0,
                msg: format!("a bare global {c:?} in the data"),
            });
        }
        V::Array(a) => match &*a.borrow() {
            ArrayBuild::Raw(arr) => {
                if let ArrayData::Raw(r) = &arr.data {
                    spend(r.len())?;
                }
                PyValue::Array(arr.clone())
            }
            ArrayBuild::Objects {
                shape,
                dtype,
                fortran_order,
                items,
            } => PyValue::Array(NdArray {
                shape: shape.clone(),
                dtype: dtype.clone(),
                fortran_order: *fortran_order,
                data: ArrayData::Objects(
                    items
                        .iter()
                        .map(|x| to_owned(x, d, budget))
                        .collect::<Result<_, _>>()?,
                ),
            }),
            ArrayBuild::Pending => {
                return Err(PickleError::Malformed {
                    offset: 0,
                    msg: "an ndarray without its BUILD state".into(),
                });
            }
        },
        V::Dtype(t) => PyValue::Dtype(t.borrow().clone()),
        V::Object(o) => {
            let o = o.borrow();
            PyValue::Object(PyObject {
                class: o.class.to_string(),
                args: o
                    .args
                    .iter()
                    .map(|x| to_owned(x, d, budget))
                    .collect::<Result<_, _>>()?,
                state: match &o.state {
                    Some(s) => Some(Box::new(to_owned(s, d, budget)?)),
                    None => None,
                },
            })
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_container_holding_itself_is_freed() {
        // `]2a` (a list appended to itself) and a dict that is its own value.
        let list = Rc::new(RefCell::new(Vec::new()));
        list.borrow_mut().push(V::List(Rc::clone(&list)));
        let dict = Rc::new(RefCell::new(Vec::new()));
        dict.borrow_mut()
            .push((V::Int(1), V::Dict(Rc::clone(&dict))));
        let (wl, wd) = (Rc::downgrade(&list), Rc::downgrade(&dict));
        dismantle(V::List(list));
        dismantle(V::Dict(dict));
        assert!(
            wl.upgrade().is_none() && wd.upgrade().is_none(),
            "cycles leaked"
        );
        // And through the loader: an unfinished pickle leaves the cycle on the stack.
        assert!(load(b"]2a").is_err());
    }

    #[test]
    fn a_cycle_through_a_shared_tuple_is_freed() {
        // Found by the fuzzer (pickle and npy targets): a list L holding a tuple T = (L,), with
        // only T reachable from outside (the memo); T could not be unwrapped, so L was never
        // emptied and both leaked.
        let list = Rc::new(RefCell::new(Vec::new()));
        let tuple = Rc::new(vec![V::List(Rc::clone(&list))]);
        list.borrow_mut().push(V::Tuple(Rc::clone(&tuple)));
        let memo = V::Tuple(Rc::clone(&tuple));
        let (wl, wt) = (Rc::downgrade(&list), Rc::downgrade(&tuple));
        drop((list, tuple));
        dismantle(memo);
        assert!(
            wl.upgrade().is_none() && wt.upgrade().is_none(),
            "cycle leaked"
        );
        // Through the loader: `]2\x85q\x00a0N.` builds it with T memoised, returns None.
        assert!(matches!(
            load(b"\x80\x02]2\x85q\x00a0N."),
            Ok(PyValue::None)
        ));
    }

    #[test]
    fn a_cycle_the_pickle_dropped_during_the_run_is_freed() {
        // Found by the fuzzer: a cycle no longer on the stack or in the memo when the machine
        // stops (`]2a0`: a list appended to itself, then popped) was dropped without being
        // dismantled and leaked. Every container the machine made is dismantled at its end.
        let mut m = Machine {
            data: b"]2a0N.",
            pos: 0,
            stack: Vec::new(),
            marks: Vec::new(),
            memo: HashMap::new(),
            classes: &[],
            made: Vec::new(),
            made_at: HashSet::new(),
        };
        assert!(matches!(m.run(), Ok(V::None)));
        let V::List(list) = &m.made[0] else {
            panic!("the list is remembered: {:?}", m.made)
        };
        let weak = Rc::downgrade(list);
        drop(m);
        assert!(
            weak.upgrade().is_none(),
            "the popped self-appended list leaked"
        );
    }

    /// A tiny pickle assembler for the tests.
    #[derive(Default)]
    struct Asm(Vec<u8>);

    impl Asm {
        fn op(mut self, b: &[u8]) -> Self {
            self.0.extend_from_slice(b);
            self
        }
        fn short_str(self, s: &str) -> Self {
            let mut a = self.op(b"U");
            a.0.push(s.len() as u8);
            a.op(s.as_bytes())
        }
        fn binstring(self, b: &[u8]) -> Self {
            let mut a = self.op(b"T");
            a.0.extend((b.len() as i32).to_le_bytes());
            a.op(b)
        }
        fn binint1(mut self, v: u8) -> Self {
            self.0.extend([b'K', v]);
            self
        }
        fn binput(mut self, i: u8) -> Self {
            self.0.extend([b'q', i]);
            self
        }
        fn binget(mut self, i: u8) -> Self {
            self.0.extend([b'h', i]);
            self
        }
        fn global(self, m: &str, n: &str) -> Self {
            self.op(format!("c{m}\n{n}\n").as_bytes())
        }
        /// A Python-2 cPickle protocol-2 ndarray (`_reconstruct` + `BUILD`), dtype memoised at
        /// `memo` (defined there with byte order `order`, or fetched when `reuse`).
        fn ndarray(
            self,
            shape: &[u8],
            descr: &str,
            order: &str,
            fortran: bool,
            data: &[u8],
            memo: u8,
            reuse: bool,
        ) -> Self {
            let mut a = self
                .global("numpy.core.multiarray", "_reconstruct")
                .global("numpy", "ndarray")
                .binint1(0)
                .op(&[0x85])
                .short_str("b")
                .op(&[0x87, b'R'])
                .op(b"(")
                .binint1(1)
                .op(b"(");
            for &d in shape {
                a = a.binint1(d);
            }
            a = a.op(b"t");
            if reuse {
                a = a.binget(memo);
            } else {
                a = a
                    .global("numpy", "dtype")
                    .short_str(descr)
                    .binint1(0)
                    .binint1(1)
                    .op(&[0x87, b'R'])
                    .binput(memo)
                    .op(b"(")
                    .binint1(3)
                    .short_str(order)
                    .op(b"NNN")
                    .op(b"J")
                    .op(&(-1i32).to_le_bytes())
                    .op(b"J")
                    .op(&(-1i32).to_le_bytes())
                    .binint1(0)
                    .op(b"tb");
            }
            a.op(if fortran { &[0x88] } else { &[0x89] })
                .binstring(data)
                .op(b"tb")
        }
    }

    fn f64s(v: &[f64]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    /// The Python-2 protocol-2 form numpy arrays take in DIP-IMU: dict with str keys; a shared
    /// dtype fetched by BINGET after its BUILD set the byte order (big endian here) is seen with
    /// that order by the second array.
    #[test]
    fn python2_protocol2_arrays_with_shared_dtype() {
        let a: Vec<f64> = (0..6).map(|i| i as f64 * 0.5 - 1.0).collect();
        let b = [3.25f64, -7.0];
        let be: Vec<u8> = b.iter().flat_map(|x| x.to_be_bytes()).collect();
        let ae: Vec<u8> = a.iter().flat_map(|x| x.to_be_bytes()).collect();
        let p = Asm::default()
            .op(&[0x80, 2, b'}'])
            .binput(0)
            .op(b"(")
            .short_str("gt")
            .ndarray(&[2, 3], "f8", ">", false, &ae, 5, false)
            .short_str("other")
            .ndarray(&[2], "f8", ">", false, &be, 5, true)
            .op(b"u.");
        let v = load(&p.0).unwrap();
        assert_eq!(v.keys(), vec!["gt", "other"]);
        let PyValue::Array(gt) = v.get("gt").unwrap() else {
            panic!()
        };
        assert_eq!(gt.shape, vec![2, 3]);
        assert_eq!(gt.dtype.order, ByteOrder::Big);
        assert_eq!(gt.to_f64().unwrap(), a);
        let PyValue::Array(o) = v.get("other").unwrap() else {
            panic!()
        };
        assert_eq!(o.to_f64().unwrap(), b.to_vec());
    }

    /// Fortran-order data is returned in C order.
    #[test]
    fn fortran_order_is_transposed() {
        // C order [[0,1,2],[3,4,5]] stored column-major: 0,3,1,4,2,5.
        let data = f64s(&[0.0, 3.0, 1.0, 4.0, 2.0, 5.0]);
        let p = Asm::default()
            .op(&[0x80, 2])
            .ndarray(&[2, 3], "f8", "<", true, &data, 1, false)
            .op(b".");
        let PyValue::Array(a) = load(&p.0).unwrap() else {
            panic!()
        };
        assert_eq!(a.to_f64().unwrap(), vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    }

    /// Protocol 0 (text) values: ints, bools, floats, longs, None, quoted Python 2 strings with
    /// escapes, raw-unicode-escape strings, lists, tuples, dicts, memo.
    #[test]
    fn protocol0_text_values() {
        let p = b"(dp0\nS'a\\'b\\x00\\n\\\\'\np1\n(lp2\nI7\naI01\naF-2.5\naL12345678901L\naNa(I1\nI2\ntp3\nasVcaf\\u00e9\np4\ng2\ns.";
        let v = load(p).unwrap();
        let PyValue::List(l) = v.get("a'b\u{0}\n\\").expect("escaped key") else {
            panic!("{v:?}")
        };
        assert_eq!(
            l,
            &vec![
                PyValue::Int(7),
                PyValue::Bool(true),
                PyValue::Float(-2.5),
                PyValue::Int(12_345_678_901),
                PyValue::None,
                PyValue::Tuple(vec![PyValue::Int(1), PyValue::Int(2)]),
            ]
        );
        // `g2` fetched the same (shared) list, seen with all its items.
        assert_eq!(v.get("café"), Some(&PyValue::List(l.clone())));
    }

    #[test]
    fn long_and_binary_numbers() {
        let cases: Vec<(Vec<u8>, PyValue)> = vec![
            (vec![0x8a, 1, 0xff, b'.'], PyValue::Int(-1)),
            (vec![0x8a, 2, 0x00, 0x80, b'.'], PyValue::Int(-32768)),
            (vec![0x8a, 0, b'.'], PyValue::Int(0)),
            (
                vec![0x8a, 9, 1, 0, 0, 0, 0, 0, 0, 0, 0, b'.'],
                PyValue::Int(1),
            ),
            (vec![b'M', 0x34, 0x12, b'.'], PyValue::Int(0x1234)),
            (
                [vec![b'G'], 1.5f64.to_be_bytes().to_vec(), vec![b'.']].concat(),
                PyValue::Float(1.5),
            ),
        ];
        for (p, want) in cases {
            assert_eq!(load(&p).unwrap(), want, "{p:?}");
        }
        let big = [0x8a, 9, 0, 0, 0, 0, 0, 0, 0, 0, 1, b'.'];
        assert!(matches!(load(&big), Err(PickleError::Malformed { .. })));
    }

    #[derive(Debug)]
    enum Want {
        Global(&'static str, &'static str),
        Unsupported,
        Malformed,
        TooLarge,
    }

    /// Dangerous or unknown constructs are refused with an error naming the global or opcode,
    /// and nothing runs: the `os.system` payload would create a file, which must not exist.
    #[test]
    fn refused_constructs_name_the_global_and_run_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let canary = dir.path().join("pwned");
        let cmd = format!("touch {}", canary.display());
        let mut evil_p0 = format!("cos\nsystem\n(S'{cmd}'\ntR.").into_bytes();
        let mut stack_global = vec![0x80, 4];
        for s in ["builtins", "eval"] {
            stack_global.push(0x8c);
            stack_global.push(s.len() as u8);
            stack_global.extend(s.as_bytes());
        }
        stack_global.extend([0x93]);
        stack_global.extend(Asm::default().short_str("1").0);
        stack_global.extend([0x85, b'R', b'.']);
        let inst = format!("(S'{cmd}'\nios\nsystem\n.").into_bytes();
        let newobj = Asm::default()
            .op(&[0x80, 2])
            .global("subprocess", "Popen")
            .op(b")")
            .op(&[0x81, b'.'])
            .0;
        let self_ref = b"]q\x00h\x00a.".to_vec();
        // 200,000 nested lists: refused at MAX_DEPTH and dropped without recursion (a
        // recursive drop would overflow the test thread's stack and abort).
        let mut deep = vec![0x80, 4];
        deep.extend(std::iter::repeat_n(b']', 200_000));
        deep.extend(std::iter::repeat_n(b'a', 199_999));
        deep.push(b'.');
        let mut amplify = vec![0x80, 4, 0x8e];
        amplify.extend((1u64 << 20).to_le_bytes());
        amplify.extend(vec![0u8; 1 << 20]);
        amplify.extend([b'q', 0, b'0', b']', b'(']);
        for _ in 0..5000 {
            amplify.extend([b'h', 0]);
        }
        amplify.extend([b'e', b'.']);
        let cases: Vec<(&str, Vec<u8>, Want)> = vec![
            (
                "os.system protocol 0",
                std::mem::take(&mut evil_p0),
                Want::Global("os", "system"),
            ),
            (
                "builtins.eval STACK_GLOBAL",
                stack_global,
                Want::Global("builtins", "eval"),
            ),
            ("INST os.system", inst, Want::Global("os", "system")),
            (
                "NEWOBJ subprocess.Popen",
                newobj,
                Want::Global("subprocess", "Popen"),
            ),
            ("PERSID", b"P1\n.".to_vec(), Want::Unsupported),
            ("EXT1", vec![0x80, 2, 0x82, 1, b'.'], Want::Unsupported),
            ("unknown opcode", vec![0x80, 2, 0xff], Want::Unsupported),
            ("REDUCE of a string", b"S'x'\n)R.".to_vec(), Want::Malformed),
            ("stack underflow", b"a.".to_vec(), Want::Malformed),
            ("missing memo", b"h\x05.".to_vec(), Want::Malformed),
            ("self-referencing list", self_ref, Want::TooLarge),
            ("200,000 nested lists", deep, Want::TooLarge),
            ("1 MiB repeated 5000 times", amplify, Want::TooLarge),
            ("protocol 9", vec![0x80, 9, b'N', b'.'], Want::Malformed),
        ];
        for (what, p, want) in cases {
            let err = load(&p).unwrap_err();
            let ok = match (&want, &err) {
                (Want::Global(m, n), PickleError::ForbiddenGlobal { module, name, .. }) => {
                    module == m && name == n && err.to_string().contains(&format!("`{m}.{n}`"))
                }
                (Want::Unsupported, PickleError::Unsupported { .. }) => true,
                (Want::Malformed, PickleError::Malformed { .. }) => true,
                (Want::TooLarge, PickleError::TooLarge(_)) => true,
                _ => false,
            };
            assert!(ok, "{what}: wanted {want:?}, got {err}");
            eprintln!("{what}: {err}");
        }
        assert!(!canary.exists(), "nothing may be executed");
    }

    /// Every prefix of a valid pickle is an error, never a panic or a wrong value.
    #[test]
    fn every_truncation_is_an_error() {
        let data = f64s(&[1.0, 2.0, 3.0]);
        let p = Asm::default()
            .op(&[0x80, 2, b'}'])
            .binput(0)
            .op(b"(")
            .short_str("x")
            .ndarray(&[3], "f8", "<", false, &data, 1, false)
            .short_str("y")
            .op(b"(I1\nF2.5\nl")
            .op(b"u.")
            .0;
        assert!(load(&p).is_ok());
        for n in 0..p.len() {
            assert!(load(&p[..n]).is_err(), "prefix of {n} bytes was accepted");
        }
    }

    /// An allowed class becomes an inert object with its BUILD state (protocol 2 NEWOBJ and
    /// protocol 0 `copy_reg._reconstructor`); without the allowance it is refused.
    #[test]
    fn allowed_classes_are_inert_records() {
        let p2 = Asm::default()
            .op(&[0x80, 2])
            .global("scipy.sparse.csc", "csc_matrix")
            .op(b")")
            .op(&[0x81, b'}'])
            .short_str("format")
            .short_str("csc")
            .op(b"sb.")
            .0;
        let p0 = b"ccopy_reg\n_reconstructor\n(cscipy.sparse.csc\ncsc_matrix\nc__builtin__\nobject\nNtR(dS'format'\nS'csc'\nsb.".to_vec();
        for p in [p2, p0] {
            let classes = ["scipy.sparse.csc.csc_matrix"];
            let PyValue::Object(o) = load_with(&p, &classes).unwrap() else {
                panic!()
            };
            assert_eq!(o.class, "scipy.sparse.csc.csc_matrix");
            assert_eq!(
                o.state.as_deref().and_then(|s| s.get("format")),
                Some(&PyValue::Str("csc".into()))
            );
            let err = load(&p).unwrap_err();
            assert!(
                err.to_string().contains("scipy.sparse.csc.csc_matrix"),
                "{err}"
            );
        }
    }

    #[test]
    fn dtype_strings() {
        for (s, kind, size, order) in [
            ("<f8", 'f', 8, ByteOrder::Little),
            ("f4", 'f', 4, ByteOrder::Little),
            (">i2", 'i', 2, ByteOrder::Big),
            ("u1", 'u', 1, ByteOrder::NotApplicable),
            ("|b1", 'b', 1, ByteOrder::NotApplicable),
            ("O8", 'O', 8, ByteOrder::NotApplicable),
            ("<U7", 'U', 28, ByteOrder::Little),
            ("|S4", 'S', 4, ByteOrder::NotApplicable),
            ("float64", 'f', 8, ByteOrder::Little),
        ] {
            let d = Dtype::parse(s).unwrap_or_else(|| panic!("{s}"));
            assert_eq!((d.kind, d.itemsize, d.order), (kind, size, order), "{s}");
        }
        for bad in ["c16", "V8", "", "<", "M8[ns]"] {
            assert!(Dtype::parse(bad).is_none(), "{bad}");
        }
        assert!((half_to_f64(0x3c00) - 1.0).abs() < 1e-12);
        assert!((half_to_f64(0xc000) + 2.0).abs() < 1e-12);
    }

    #[test]
    fn nested_numbers() {
        let v = PyValue::List(vec![
            PyValue::List(vec![PyValue::Int(1), PyValue::Float(2.0)]),
            PyValue::Tuple(vec![PyValue::Float(3.0), PyValue::Bool(true)]),
        ]);
        assert_eq!(
            v.to_f64_nested().unwrap(),
            (vec![2, 2], vec![1.0, 2.0, 3.0, 1.0])
        );
        let ragged = PyValue::List(vec![PyValue::List(vec![PyValue::Int(1)]), PyValue::Int(2)]);
        assert!(ragged.to_f64_nested().unwrap_err().contains("ragged"));
    }

    /// The fixtures written by Python itself (protocols 2–5, numpy 2: `numpy._core`,
    /// `_codecs.encode`, `STACK_GLOBAL`, `FRAME`, `MEMOIZE`, `_frombuffer`) and by the
    /// Python-2-style writer (protocols 0 and 2, latin1 strings) all give the arrays of
    /// `expected.npz`, read here by ndarray-npy (an independent reader).
    #[test]
    fn python_written_fixtures_match_npz() {
        use ndarray::IxDyn;
        use ndarray_npy::NpzReader;
        let dir = std::path::PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/fixtures/pickle"
        ));
        let mut npz =
            NpzReader::new(std::fs::File::open(dir.join("expected.npz")).unwrap()).unwrap();
        let mut want: Vec<(String, Vec<usize>, Vec<f64>)> = vec![];
        for k in ["f8", "f8_again", "be_f8"] {
            let a = npz.by_name::<ndarray::OwnedRepr<f64>, IxDyn>(k).unwrap();
            want.push((k.into(), a.shape().to_vec(), a.iter().copied().collect()));
        }
        let a = npz
            .by_name::<ndarray::OwnedRepr<f32>, IxDyn>("f4_fortran")
            .unwrap();
        want.push((
            "f4_fortran".into(),
            a.shape().to_vec(),
            a.iter().map(|&x| f64::from(x)).collect(),
        ));
        let a = npz.by_name::<ndarray::OwnedRepr<i64>, IxDyn>("i8").unwrap();
        want.push((
            "i8".into(),
            a.shape().to_vec(),
            a.iter().map(|&x| x as f64).collect(),
        ));
        let a = npz.by_name::<ndarray::OwnedRepr<u8>, IxDyn>("u1").unwrap();
        want.push((
            "u1".into(),
            a.shape().to_vec(),
            a.iter().map(|&x| f64::from(x)).collect(),
        ));
        for file in [
            "py2_protocol0.pkl",
            "py2_protocol2.pkl",
            "py3_protocol2.pkl",
            "py3_protocol3.pkl",
            "py3_protocol4.pkl",
            "py3_protocol5.pkl",
        ] {
            let v = load_file(&dir.join(file), &[]).unwrap_or_else(|e| panic!("{file}: {e}"));
            for (k, shape, values) in &want {
                let PyValue::Array(a) = v.get(k).unwrap_or_else(|| panic!("{file}: {k}")) else {
                    panic!("{file}: {k} is not an array")
                };
                assert_eq!(&a.shape, shape, "{file}: {k}");
                assert_eq!(&a.to_f64().unwrap(), values, "{file}: {k}");
            }
            let PyValue::List(nested) = v.get("nested").unwrap() else {
                panic!("{file}")
            };
            assert_eq!(
                nested[..4],
                [
                    PyValue::Int(1),
                    PyValue::Float(2.5),
                    PyValue::None,
                    PyValue::Bool(true)
                ]
            );
            let PyValue::Tuple(t) = &nested[4] else {
                panic!("{file}")
            };
            assert_eq!(t[0], PyValue::Str("caf\u{e9}".into()), "{file}");
            let second = t[1].as_string().unwrap();
            assert!(
                second.ends_with('\u{e9}'),
                "{file}: latin1 str / bytes: {second:?}"
            );
        }
    }
}
