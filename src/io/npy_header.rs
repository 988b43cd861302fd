//! The `.npy` header: magic, version, and the Python-literal dict with `descr`,
//! `fortran_order` and `shape`. Only what event arrays need: scalar dtypes of kinds
//! `b i u f` (1–8 bytes, either byte order) and flat structured dtypes of them.

/// Longest header accepted (bytes).
pub const MAX_HEADER: usize = 1 << 20;

/// A scalar dtype such as `<u2`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scalar {
    pub kind: u8,
    pub size: usize,
    pub big: bool,
}

/// A value read from an array element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    Int(i128),
    Float(f64),
}

impl Scalar {
    pub fn parse(s: &str) -> Result<Scalar, String> {
        let b = s.as_bytes();
        if b.len() < 3 {
            return Err(format!("unsupported dtype `{s}`"));
        }
        let big = match b[0] {
            b'>' => true,
            b'<' | b'|' | b'=' => false,
            _ => return Err(format!("unsupported dtype `{s}`")),
        };
        let kind = b[1];
        let size: usize = s[2..]
            .parse()
            .map_err(|_| format!("unsupported dtype `{s}`"))?;
        let ok = match kind {
            b'i' | b'u' => matches!(size, 1 | 2 | 4 | 8),
            b'f' => matches!(size, 4 | 8),
            b'b' => size == 1,
            _ => false,
        };
        if !ok {
            return Err(format!(
                "unsupported dtype `{s}` (integers, floats or bools)"
            ));
        }
        Ok(Scalar { kind, size, big })
    }

    pub fn is_float(self) -> bool {
        self.kind == b'f'
    }

    /// Read one value from `b` (exactly `size` bytes).
    #[inline]
    pub fn read(self, b: &[u8]) -> Value {
        let mut raw = [0u8; 8];
        raw[..self.size].copy_from_slice(&b[..self.size]);
        if self.big {
            raw[..self.size].reverse();
        }
        let u = u64::from_le_bytes(raw);
        match (self.kind, self.size) {
            (b'f', 4) => Value::Float(f32::from_bits(u as u32) as f64),
            (b'f', _) => Value::Float(f64::from_bits(u)),
            (b'i', n) => {
                let shift = 64 - 8 * n as u32;
                Value::Int((((u << shift) as i64) >> shift) as i128)
            }
            _ => Value::Int(u as i128),
        }
    }
}

/// A field of a structured dtype.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    /// `None` for padding / unsupported fields (skipped).
    pub scalar: Option<Scalar>,
    pub offset: usize,
}

/// The element type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dtype {
    Scalar(Scalar),
    Struct { fields: Vec<Field>, itemsize: usize },
}

impl Dtype {
    pub fn itemsize(&self) -> usize {
        match self {
            Dtype::Scalar(s) => s.size,
            Dtype::Struct { itemsize, .. } => *itemsize,
        }
    }
}

/// A parsed header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NpyHeader {
    pub dtype: Dtype,
    pub fortran: bool,
    pub shape: Vec<u64>,
    /// Offset of the data from the start of the file.
    pub data_offset: usize,
}

impl NpyHeader {
    /// Number of elements (checked product of the shape).
    pub fn len(&self) -> Option<u64> {
        self.shape.iter().try_fold(1u64, |a, &d| a.checked_mul(d))
    }

    pub fn is_empty(&self) -> bool {
        self.len() == Some(0)
    }

    /// Bytes of data the header announces.
    pub fn data_bytes(&self) -> Option<u64> {
        self.len()?.checked_mul(self.dtype.itemsize() as u64)
    }
}

/// Parse the header at the start of `b`.
pub fn parse(b: &[u8]) -> Result<NpyHeader, String> {
    if !b.starts_with(b"\x93NUMPY") || b.len() < 10 {
        return Err("not a .npy file (no \\x93NUMPY magic)".into());
    }
    let (len, start) = match b[6] {
        1 => (u16::from_le_bytes([b[8], b[9]]) as usize, 10),
        2 | 3 => {
            let l = b.get(8..12).ok_or("truncated .npy header")?;
            (u32::from_le_bytes([l[0], l[1], l[2], l[3]]) as usize, 12)
        }
        v => {
            return Err(format!(
                ".npy format version {v} is not supported (1, 2, 3)"
            ))
        }
    };
    if len > MAX_HEADER {
        return Err(format!(
            ".npy header of {len} bytes is larger than {MAX_HEADER}"
        ));
    }
    let text = b
        .get(start..start + len)
        .ok_or_else(|| format!("the .npy header ({len} bytes) is truncated"))?;
    let text = std::str::from_utf8(text).map_err(|_| ".npy header is not text")?;
    let lit = Parser {
        s: text.as_bytes(),
        i: 0,
    }
    .value()?;
    let Lit::Dict(items) = lit else {
        return Err(".npy header is not a dict".into());
    };
    let get = |k: &str| items.iter().find(|(n, _)| n == k).map(|(_, v)| v);
    let dtype = match get("descr").ok_or(".npy header lacks `descr`")? {
        Lit::Str(s) => Dtype::Scalar(Scalar::parse(s)?),
        Lit::List(fields) => struct_dtype(fields)?,
        _ => return Err("unsupported `descr` in .npy header".into()),
    };
    let fortran = matches!(get("fortran_order"), Some(Lit::Bool(true)));
    let shape = match get("shape").ok_or(".npy header lacks `shape`")? {
        Lit::Tuple(v) => v
            .iter()
            .map(|d| match d {
                Lit::Int(n) if *n >= 0 => Ok(*n as u64),
                _ => Err("bad `shape` in .npy header".to_string()),
            })
            .collect::<Result<Vec<u64>, String>>()?,
        _ => return Err("bad `shape` in .npy header".into()),
    };
    Ok(NpyHeader {
        dtype,
        fortran,
        shape,
        data_offset: start + len,
    })
}

fn struct_dtype(fields: &[Lit]) -> Result<Dtype, String> {
    let mut out = Vec::new();
    let mut offset = 0usize;
    for f in fields {
        let Lit::Tuple(parts) = f else {
            return Err("bad structured `descr` in .npy header".into());
        };
        let (name, ty) = match parts.as_slice() {
            [Lit::Str(n), Lit::Str(t)] => (n.clone(), t.clone()),
            [Lit::Tuple(names), Lit::Str(t)] => match names.last() {
                Some(Lit::Str(n)) => (n.clone(), t.clone()),
                _ => return Err("bad field title in .npy header".into()),
            },
            _ => return Err("sub-array fields are not supported in event arrays".into()),
        };
        let size = void_size(&ty).map_or_else(|| Scalar::parse(&ty).map(|s| s.size), Ok)?;
        let scalar = Scalar::parse(&ty).ok();
        out.push(Field {
            name,
            scalar,
            offset,
        });
        offset = offset
            .checked_add(size)
            .ok_or("structured dtype too large")?;
    }
    if offset == 0 {
        return Err("empty structured dtype".into());
    }
    Ok(Dtype::Struct {
        fields: out,
        itemsize: offset,
    })
}

/// `|V4` padding fields.
fn void_size(t: &str) -> Option<usize> {
    let rest = t.strip_prefix("|V").or_else(|| t.strip_prefix("V"))?;
    rest.parse().ok().filter(|&n: &usize| n <= 1 << 16)
}

/// Build a header block (padded to a multiple of 64 bytes, version 1.0) with
/// `header_len` total bytes if given (to rewrite a header in place).
pub fn build(descr: &str, shape: &str, total: Option<usize>) -> Vec<u8> {
    let dict = format!("{{'descr': {descr}, 'fortran_order': False, 'shape': {shape}, }}");
    let unpadded = 10 + dict.len() + 1;
    let total = total.unwrap_or(unpadded.div_ceil(64) * 64).max(unpadded);
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&((total - 10) as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.resize(total - 1, b' ');
    out.push(b'\n');
    out
}

#[derive(Debug, Clone, PartialEq)]
enum Lit {
    Str(String),
    Int(i64),
    Bool(bool),
    Tuple(Vec<Lit>),
    List(Vec<Lit>),
    Dict(Vec<(String, Lit)>),
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

const MAX_DEPTH: usize = 8;

impl Parser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.s.get(self.i).copied()
    }
    fn value(mut self) -> Result<Lit, String> {
        self.parse(0)
    }
    fn parse(&mut self, depth: usize) -> Result<Lit, String> {
        if depth > MAX_DEPTH {
            return Err(".npy header nested too deeply".into());
        }
        match self.peek().ok_or(".npy header ends early")? {
            b'\'' | b'"' => self.string().map(Lit::Str),
            b'(' => self.seq(b')', depth).map(Lit::Tuple),
            b'[' => self.seq(b']', depth).map(Lit::List),
            b'{' => self.dict(depth),
            b'T' | b'F' => {
                let rest = &self.s[self.i..];
                if rest.starts_with(b"True") {
                    self.i += 4;
                    Ok(Lit::Bool(true))
                } else if rest.starts_with(b"False") {
                    self.i += 5;
                    Ok(Lit::Bool(false))
                } else {
                    Err("bad literal in .npy header".into())
                }
            }
            _ => self.int().map(Lit::Int),
        }
    }
    fn string(&mut self) -> Result<String, String> {
        let q = self.s[self.i];
        self.i += 1;
        let start = self.i;
        while self.i < self.s.len() && self.s[self.i] != q {
            self.i += 1;
        }
        if self.i >= self.s.len() {
            return Err("unterminated string in .npy header".into());
        }
        let v = String::from_utf8_lossy(&self.s[start..self.i]).into_owned();
        self.i += 1;
        Ok(v)
    }
    fn int(&mut self) -> Result<i64, String> {
        let start = self.i;
        while self.i < self.s.len() && (self.s[self.i].is_ascii_digit() || self.s[self.i] == b'-') {
            self.i += 1;
        }
        let t = std::str::from_utf8(&self.s[start..self.i]).unwrap_or("");
        // A trailing `L` (Python 2 longs).
        if self.s.get(self.i) == Some(&b'L') {
            self.i += 1;
        }
        t.parse()
            .map_err(|_| "bad number in .npy header".to_string())
    }
    fn seq(&mut self, close: u8, depth: usize) -> Result<Vec<Lit>, String> {
        self.i += 1;
        let mut v = Vec::new();
        loop {
            if self.peek() == Some(close) {
                self.i += 1;
                return Ok(v);
            }
            v.push(self.parse(depth + 1)?);
            match self.peek() {
                Some(b',') => self.i += 1,
                Some(c) if c == close => {}
                _ => return Err("bad sequence in .npy header".into()),
            }
        }
    }
    fn dict(&mut self, depth: usize) -> Result<Lit, String> {
        self.i += 1;
        let mut v = Vec::new();
        loop {
            match self.peek() {
                Some(b'}') => {
                    self.i += 1;
                    return Ok(Lit::Dict(v));
                }
                Some(b'\'' | b'"') => {}
                _ => return Err("bad dict in .npy header".into()),
            }
            let k = self.string()?;
            if self.peek() != Some(b':') {
                return Err("bad dict in .npy header".into());
            }
            self.i += 1;
            let val = self.parse(depth + 1)?;
            v.push((k, val));
            match self.peek() {
                Some(b',') => self.i += 1,
                Some(b'}') => {}
                _ => return Err("bad dict in .npy header".into()),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_simple_and_structured() {
        let h = build("'<u2'", "(3,)", None);
        let p = parse(&h).unwrap();
        assert_eq!(p.shape, vec![3]);
        assert_eq!(p.dtype, Dtype::Scalar(Scalar::parse("<u2").unwrap()));
        assert_eq!(p.data_offset % 64, 0);
        let h = build(
            "[('t', '<i8'), ('x', '<u2'), ('', '|V2'), ('p', '|u1')]",
            "(5,)",
            None,
        );
        let p = parse(&h).unwrap();
        let Dtype::Struct { fields, itemsize } = p.dtype else {
            panic!()
        };
        assert_eq!(itemsize, 13);
        assert_eq!(fields[3].offset, 12);
        assert_eq!(fields[2].scalar, None);
    }

    #[test]
    fn reads_signed_and_big_endian() {
        let s = Scalar::parse(">i2").unwrap();
        assert_eq!(s.read(&[0xFF, 0xFE]), Value::Int(-2));
        let s = Scalar::parse("<f4").unwrap();
        assert_eq!(s.read(&1.5f32.to_le_bytes()), Value::Float(1.5));
    }

    #[test]
    fn rejects_garbage() {
        assert!(parse(b"\x93NUMPY\x01\x00\xff\xff{").is_err());
        assert!(parse(b"\x93NUMPY\x01\x00\x05\x00{((((").is_err());
        assert!(parse(b"\x93NUMPY\x09\x00\x05\x00{}").is_err());
    }
}
