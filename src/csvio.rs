//! CSV through the `csv` crate, as the project's files are written and read: writers serialize
//! one struct per row (numbers formatted by the functions here, never by the crate's own float
//! format), readers get each record with its line number for error messages.

use crate::error::{Error, Result};
use serde::Serializer;
use std::path::Path;

/// A writer of rows into memory: `\n` line ends, a field quoted only where it must be, no
/// header (written first with [`csv::Writer::write_record`], so a file without rows has one).
pub fn writer() -> csv::Writer<Vec<u8>> {
    csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new())
}

/// The bytes a [`writer`] holds; a failed write names `path`.
pub fn finish(w: csv::Writer<Vec<u8>>, path: &Path) -> Result<Vec<u8>> {
    w.into_inner().map_err(|e| Error::write(path, e.into_error()))
}

/// A failed row write as an error naming `path`.
pub fn write_err(path: &Path) -> impl Fn(csv::Error) -> Error + '_ {
    move |e| Error::write(path, io_error(e))
}

/// A failed row write as the I/O error behind it (its kind kept: a closed pipe stays one).
pub fn io_error(e: csv::Error) -> std::io::Error {
    match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        k => std::io::Error::other(format!("{k:?}")),
    }
}

/// `serialize_with`: a number with `D` decimals (`{:.D}`).
pub fn fixed<const D: usize, S: Serializer>(v: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{v:.prec$}", prec = D))
}

/// `serialize_with`: a number with `D` decimals, an empty field for `None`.
pub fn fixed_opt<const D: usize, S: Serializer>(
    v: &Option<f64>,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    match v {
        Some(v) => fixed::<D, S>(v, s),
        None => s.serialize_none(),
    }
}

/// `serialize_with`: a number as `{}` writes it (`120`, `0.25`), an empty field for `None`.
pub fn display_opt<S: Serializer>(v: &Option<f64>, s: S) -> std::result::Result<S::Ok, S::Error> {
    match v {
        Some(v) => s.collect_str(v),
        None => s.serialize_none(),
    }
}

/// `serialize_with`: a number as `{}` writes it.
pub fn display<S: Serializer>(v: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.collect_str(v)
}

/// One record of a CSV text.
pub struct Record<'t> {
    /// 1-based, blank lines counted.
    pub line: usize,
    /// The line as written, without its line end (for messages).
    pub text: &'t str,
    record: csv::StringRecord,
}

impl Record<'_> {
    /// The fields, each trimmed of whitespace.
    pub fn fields(&self) -> Vec<&str> {
        self.record.iter().map(str::trim).collect()
    }
}

/// The records of a CSV text, in order, blank (empty or whitespace-only) lines skipped. Fields
/// are split at every comma: there is no quoting (a `"` is an ordinary character, as the files
/// read here never quote), and a line ends at `\n` (a `\r` before it is whitespace to trim).
pub fn records<'t>(text: &'t str, path: &'t Path) -> impl Iterator<Item = Result<Record<'t>>> + 't {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .quoting(false)
        .terminator(csv::Terminator::Any(b'\n'))
        .from_reader(text.as_bytes());
    std::iter::from_fn(move || loop {
        let mut record = csv::StringRecord::new();
        // Where the reader stands: the record starts here, after any empty lines it skips.
        let pos = reader.position().clone();
        match reader.read_record(&mut record) {
            Ok(false) => return None,
            Err(e) => {
                let line = e.position().map_or(1, |p| p.line() as usize);
                return Some(Err(Error::parse(path, line, e.to_string())));
            }
            Ok(true) => {
                if record.len() == 1 && record[0].trim().is_empty() {
                    continue;
                }
                let skipped = text.as_bytes()[pos.byte() as usize..]
                    .iter()
                    .take_while(|&&b| b == b'\n')
                    .count();
                let start = pos.byte() as usize + skipped;
                let text = text[start..].lines().next().unwrap_or("");
                return Some(Ok(Record { line: pos.line() as usize + skipped, text, record }));
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Vec<(usize, String, Vec<String>)> {
        records(text, Path::new("t.csv"))
            .map(|r| r.unwrap())
            .map(|r| {
                (r.line, r.text.to_string(), r.fields().iter().map(|f| f.to_string()).collect())
            })
            .collect()
    }

    #[test]
    fn records_count_blank_lines_trim_fields_and_do_not_quote() {
        let text = "\n  \na, b ,c\r\n\n\n1,2\n\"x\",3,\r\n,,\n\u{a0}\nlast";
        let got = read(text);
        let want: Vec<(usize, &str, Vec<&str>)> = vec![
            (3, "a, b ,c", vec!["a", "b", "c"]),
            (6, "1,2", vec!["1", "2"]),
            (7, "\"x\",3,", vec!["\"x\"", "3", ""]),
            (8, ",,", vec!["", "", ""]),
            (10, "last", vec!["last"]),
        ];
        assert_eq!(got.len(), want.len(), "{got:?}");
        for (g, w) in got.iter().zip(&want) {
            assert_eq!((g.0, g.1.as_str()), (w.0, w.1));
            assert_eq!(g.2, w.2);
        }
        // The same numbers as `str::lines` gives, blank lines left out.
        let by_lines: Vec<usize> = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, _)| i + 1)
            .collect();
        assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), by_lines);
        assert!(read("").is_empty() && read("\n\n \n").is_empty());
    }

    #[test]
    fn fixed_and_display_cells() {
        #[derive(serde::Serialize)]
        struct Row {
            #[serde(serialize_with = "fixed::<3, _>")]
            a: f64,
            #[serde(serialize_with = "fixed_opt::<2, _>")]
            b: Option<f64>,
            #[serde(serialize_with = "fixed_opt::<2, _>")]
            c: Option<f64>,
            #[serde(serialize_with = "display")]
            d: f64,
            #[serde(serialize_with = "display_opt")]
            e: Option<f64>,
        }
        let mut w = writer();
        w.write_record(["a", "b", "c", "d", "e"]).unwrap();
        w.serialize(Row { a: 1.0, b: Some(2.3456), c: None, d: 120.0, e: Some(0.25) }).unwrap();
        let text = String::from_utf8(finish(w, Path::new("t.csv")).unwrap()).unwrap();
        assert_eq!(text, "a,b,c,d,e\n1.000,2.35,,120,0.25\n");
    }
}
