//! CSV / text events: one event per line, fields separated by `,`, `;`, tabs or spaces.
//! Default column order `t,x,y,p` (or from a header naming the columns); time in µs, or in
//! seconds when written with a decimal point (see [`TimeUnit`]). Read and write.

use super::atomic::AtomicFile;
use super::prophesee::Opened;
use super::{
    Column, CsvHeader, CsvOptions, DecodeReport, EventSink, EventSource, IoError, TimeUnit,
};
use crate::events::{Events, SensorSize};
use std::io::{BufRead, BufReader, Cursor, Read, Write};
use std::path::{Path, PathBuf};

/// Longest line accepted (bytes): protects against a binary file read as text.
const MAX_LINE: usize = 4096;

/// Streaming CSV reader.
pub struct CsvReader {
    path: PathBuf,
    reader: Box<dyn BufRead + Send>,
    opts: CsvOptions,
    /// Index of each of t, x, y, p in a row; resolved on the first line.
    cols: Option<[usize; 4]>,
    seconds: Option<bool>,
    size: Option<SensorSize>,
    line: String,
    line_no: u64,
    last_t: Option<i64>,
    report: DecodeReport,
    done: bool,
}

/// Open a CSV/text file (`file` holds its first bytes and the rest).
pub fn open_csv(
    path: &Path,
    file: Opened,
    opts: &CsvOptions,
    size: Option<SensorSize>,
) -> Result<Box<dyn EventSource>, IoError> {
    let r: Box<dyn Read + Send> = Box::new(Cursor::new(file.probe).chain(file.rest));
    Ok(Box::new(CsvReader::new(path, r, opts, size)))
}

fn fields(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c == ',' || c == ';' || c.is_ascii_whitespace())
        .filter(|f| !f.is_empty())
}

pub(crate) fn column_of(name: &str) -> Option<Column> {
    match name.trim().trim_matches('"').to_ascii_lowercase().as_str() {
        "t" | "ts" | "time" | "timestamp" | "t_us" | "timestamp_us" => Some(Column::T),
        "x" => Some(Column::X),
        "y" => Some(Column::Y),
        "p" | "pol" | "polarity" => Some(Column::P),
        _ => None,
    }
}

fn index_of(order: &[Column; 4]) -> [usize; 4] {
    let pos = |c| order.iter().position(|&o| o == c).unwrap_or(0);
    [
        pos(Column::T),
        pos(Column::X),
        pos(Column::Y),
        pos(Column::P),
    ]
}

impl CsvReader {
    pub fn new(
        path: &Path,
        reader: Box<dyn Read + Send>,
        opts: &CsvOptions,
        size: Option<SensorSize>,
    ) -> Self {
        let seconds = match opts.time_unit {
            TimeUnit::Auto => None,
            TimeUnit::Micros => Some(false),
            TimeUnit::Seconds => Some(true),
        };
        Self {
            path: path.to_path_buf(),
            reader: Box::new(BufReader::with_capacity(1 << 20, reader)),
            opts: opts.clone(),
            cols: None,
            seconds,
            size,
            line: String::new(),
            line_no: 0,
            last_t: None,
            report: DecodeReport::default(),
            done: false,
        }
    }

    fn err(&self, msg: impl std::fmt::Display) -> IoError {
        IoError::format(&self.path, format!("line {}: {msg}", self.line_no))
    }

    /// Read the next line into `self.line`; `false` at the end.
    fn next_line(&mut self) -> Result<bool, IoError> {
        self.line.clear();
        let mut limited = (&mut self.reader).take(MAX_LINE as u64 + 1);
        let n = limited
            .read_line(&mut self.line)
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::InvalidData => IoError::format(
                    &self.path,
                    format!("line {}: not UTF-8 text", self.line_no + 1),
                ),
                _ => IoError::os(&self.path, e),
            })?;
        if n == 0 {
            return Ok(false);
        }
        self.line_no += 1;
        if n > MAX_LINE && !self.line.ends_with('\n') {
            return Err(self.err(format!("longer than {MAX_LINE} bytes: not an event CSV")));
        }
        Ok(true)
    }

    /// Resolve columns from the first non-comment line; `true` if it was a header.
    fn resolve_columns(&mut self) -> Result<bool, IoError> {
        let first: Vec<String> = fields(&self.line).map(str::to_string).collect();
        let numeric = first
            .first()
            .map(|f| f.parse::<f64>().is_ok())
            .unwrap_or(false);
        let is_header = match self.opts.header {
            CsvHeader::Auto => !numeric,
            CsvHeader::Yes => true,
            CsvHeader::No => false,
        };
        let order = match (self.opts.columns, is_header) {
            (Some(c), _) => c,
            (None, true) => {
                let named: Option<Vec<Column>> = first.iter().map(|f| column_of(f)).collect();
                match named {
                    Some(v) if v.len() == 4 => v.try_into().map_err(|_| self.err("header"))?,
                    _ => {
                        return Err(self.err(format!(
                            "header `{}` does not name the columns t, x, y, p (pass \
                             --csv-columns, e.g. t,x,y,p)",
                            self.line.trim()
                        )))
                    }
                }
            }
            (None, false) => [Column::T, Column::X, Column::Y, Column::P],
        };
        self.cols = Some(index_of(&order));
        Ok(is_header)
    }

    fn parse_row(&mut self) -> Result<Option<(u16, u16, i64, u8)>, IoError> {
        let cols = self.cols.unwrap_or([0, 1, 2, 3]);
        let mut f: [&str; 8] = [""; 8];
        let mut n = 0;
        for (i, v) in fields(&self.line).enumerate() {
            if i < 8 {
                f[i] = v;
            }
            n = i + 1;
        }
        if n < 4 {
            return Err(self.err(format!(
                "expected 4 fields, found {n}: `{}`",
                self.line.trim()
            )));
        }
        let (ts, xs, ys, ps) = (f[cols[0]], f[cols[1]], f[cols[2]], f[cols[3]]);
        let seconds = match self.seconds {
            Some(s) => s,
            None => {
                let s = ts.contains(['.', 'e', 'E']);
                if s {
                    self.report.notes.push(format!(
                        "{}: times are decimals, read as seconds (pass --time-unit us to \
                         override)",
                        self.path.display()
                    ));
                }
                self.seconds = Some(s);
                s
            }
        };
        let t = if seconds {
            let v: f64 = ts
                .parse()
                .map_err(|_| self.err(format!("bad time `{ts}`")))?;
            let us = (v * 1e6).round();
            if !us.is_finite() || us.abs() > 9.0e18 {
                return Err(self.err(format!("time `{ts}` s is out of range")));
            }
            us as i64
        } else {
            ts.parse::<i64>().map_err(|_| {
                self.err(format!(
                    "bad time `{ts}` (integer µs expected; pass --time-unit s for seconds)"
                ))
            })?
        };
        let x: u16 = xs
            .parse()
            .map_err(|_| self.err(format!("bad x `{xs}` (0..65535)")))?;
        let y: u16 = ys
            .parse()
            .map_err(|_| self.err(format!("bad y `{ys}` (0..65535)")))?;
        let p: u8 = match ps {
            "1" | "1.0" | "True" | "true" => 1,
            "0" | "0.0" | "-1" | "-1.0" | "False" | "false" => 0,
            _ => return Err(self.err(format!("bad polarity `{ps}` (0/1, or -1/1)"))),
        };
        if let Some(prev) = self.last_t.filter(|&prev| t < prev) {
            return Err(self.err(format!(
                "time {t} µs goes back (previous row: {prev} µs); sort the file by time"
            )));
        }
        self.last_t = Some(t);
        if let Some(s) = self.size {
            if x >= s.width || y >= s.height {
                self.report.dropped_outside += 1;
                return Ok(None);
            }
        }
        Ok(Some((x, y, t, p)))
    }
}

impl EventSource for CsvReader {
    fn sensor_size(&self) -> Option<SensorSize> {
        self.size
    }

    fn next_batch(&mut self, max: usize) -> Result<Option<Events>, IoError> {
        let max = max.clamp(1, 1 << 20);
        let mut out = Events::with_capacity(max.min(1 << 16));
        while !self.done && out.len() < max {
            if !self.next_line()? {
                self.done = true;
                break;
            }
            let l = self.line.trim_start();
            if l.is_empty() || l.starts_with('#') || l.starts_with('%') {
                continue;
            }
            if self.cols.is_none() && self.resolve_columns()? {
                continue;
            }
            if let Some((x, y, t, p)) = self.parse_row()? {
                out.push(x, y, t, p);
            }
        }
        Ok((!out.is_empty()).then_some(out))
    }

    fn dropped(&self) -> u64 {
        self.report.dropped_outside
    }

    fn report(&self) -> DecodeReport {
        self.report.clone()
    }
}

/// Writes `t,x,y,p` CSV (µs) with a header line.
pub struct CsvSink {
    file: AtomicFile,
    buf: Vec<u8>,
    last: Option<i64>,
    count: u64,
}

impl CsvSink {
    pub fn create(path: &Path) -> Result<Self, IoError> {
        let mut file = AtomicFile::create(path)?;
        file.write_all(b"t,x,y,p\n")?;
        Ok(Self {
            file,
            buf: Vec::new(),
            last: None,
            count: 0,
        })
    }
}

/// Check a batch continues a time-sorted stream (shared by the text/NumPy sinks).
pub(crate) fn check_sorted(
    path: &Path,
    events: &Events,
    last: &mut Option<i64>,
    count: u64,
) -> Result<(), IoError> {
    for (i, &t) in events.t.iter().enumerate() {
        if let Some(prev) = last.filter(|&p| t < p) {
            return Err(IoError::format(
                path,
                format!(
                    "event {}: time {t} µs is before the previous {prev} µs; the writer needs \
                     time-sorted events",
                    count + i as u64
                ),
            ));
        }
        *last = Some(t);
    }
    Ok(())
}

impl EventSink for CsvSink {
    fn write(&mut self, events: &Events) -> Result<(), IoError> {
        check_sorted(self.file.path(), events, &mut self.last, self.count)?;
        self.count += events.len() as u64;
        self.buf.clear();
        for i in 0..events.len() {
            let _ = writeln!(
                self.buf,
                "{},{},{},{}",
                events.t[i], events.x[i], events.y[i], events.p[i]
            );
        }
        self.file.write_all(&self.buf)
    }

    fn finish(self: Box<Self>) -> Result<(), IoError> {
        self.file.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str, opts: &CsvOptions) -> Result<(Events, DecodeReport), IoError> {
        let r: Box<dyn Read + Send> = Box::new(Cursor::new(text.as_bytes().to_vec()));
        let mut c = CsvReader::new(Path::new("mem.csv"), r, opts, None);
        let mut all = Events::new();
        while let Some(b) = c.next_batch(2)? {
            all.extend_from(&b);
        }
        Ok((all, c.report.clone()))
    }

    #[test]
    fn header_names_set_column_order() {
        let (e, _) = read("x,y,p,t\n1,2,1,10\n3,4,0,20\n", &CsvOptions::default()).unwrap();
        assert_eq!(e.x, vec![1, 3]);
        assert_eq!(e.t, vec![10, 20]);
        assert_eq!(e.p, vec![1, 0]);
    }

    #[test]
    fn seconds_are_detected_and_noted() {
        let (e, r) = read("0.000001 1 2 1\n0.5 1 2 -1\n", &CsvOptions::default()).unwrap();
        assert_eq!(e.t, vec![1, 500_000]);
        assert_eq!(e.p, vec![1, 0]);
        assert_eq!(r.notes.len(), 1);
    }

    #[test]
    fn backwards_time_names_the_line() {
        let err = read("t,x,y,p\n10,1,1,1\n5,1,1,1\n", &CsvOptions::default()).unwrap_err();
        assert!(err.to_string().contains("line 3"), "{err}");
    }

    #[test]
    fn bad_polarity_and_short_rows_are_errors() {
        assert!(read("1,2,3,7\n", &CsvOptions::default()).is_err());
        assert!(read("1,2,3\n", &CsvOptions::default()).is_err());
    }
}
