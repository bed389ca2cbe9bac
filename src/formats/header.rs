//! The ASCII `% key value` header shared by Prophesee `.raw` and `.dat` files (Prophesee's specification: https://docs.prophesee.ai/stable/data/file_formats/raw.html).
//!
//! The header ends at a `% end` line or at the first line that does not begin with `% `.
//! Everything after it is binary payload. Header bytes that are not UTF-8 are read lossily.

use crate::error::{Error, Result};
use crate::events::Geometry;
use std::io::Read;
use std::path::Path;

/// Headers longer than this are treated as garbage (real ones are a few hundred bytes).
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// A parsed header: its `key value` lines in file order and its length in bytes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Header {
    pub lines: Vec<(String, String)>,
    /// Bytes from the start of the file to the first payload byte.
    pub len: u64,
}

impl Header {
    /// The value of the first line with this key (keys compare case-sensitively, as OpenEB does).
    pub fn get(&self, key: &str) -> Option<&str> {
        self.lines.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// Case-insensitive lookup (DAT files write `Height`, `Width`; raw files `geometry`).
    pub fn get_ci(&self, key: &str) -> Option<&str> {
        self.lines.iter().find(|(k, _)| k.eq_ignore_ascii_case(key)).map(|(_, v)| v.as_str())
    }

    /// The `;key=value` options of the `% format` line (`EVT3;height=720;width=1280`).
    pub fn format_option(&self, key: &str) -> Option<&str> {
        let f = self.get("format")?;
        f.split(';').skip(1).find_map(|kv| {
            let (k, v) = kv.split_once('=')?;
            (k.trim() == key).then_some(v.trim())
        })
    }

    /// The format name of the `% format` line, without options.
    pub fn format_name(&self) -> Option<&str> {
        self.get("format").map(|f| f.split(';').next().unwrap_or("").trim())
    }
}

/// Parse the header at the start of `r`. Reads byte-wise through a small buffer; the caller
/// seeks to `Header::len` afterwards. Errors: a header line that never ends (no newline before
/// EOF) or a header longer than [`MAX_HEADER_BYTES`].
pub fn read_header<R: Read>(r: &mut R, path: &Path) -> Result<Header> {
    let mut data = Vec::new();
    let mut chunk = [0u8; 4096];
    let mut header = Header::default();
    let mut pos = 0usize; // start of the current line in `data`
    let mut eof = false;
    loop {
        // Need at least two bytes to decide whether a header line starts here.
        while data.len() < pos + 2 && !eof {
            let n = read_some(r, &mut chunk, path)?;
            eof = n == 0;
            data.extend_from_slice(&chunk[..n]);
        }
        if data.len() < pos + 2 || &data[pos..pos + 2] != b"% " {
            header.len = pos as u64;
            return Ok(header);
        }
        let nl = loop {
            if let Some(i) = data[pos..].iter().position(|&b| b == b'\n') {
                break pos + i;
            }
            if eof {
                return Err(Error::header(
                    path,
                    format!("header line at byte {pos} has no line end (truncated file?)"),
                ));
            }
            if data.len() > MAX_HEADER_BYTES {
                return Err(Error::header(
                    path,
                    format!("header longer than {MAX_HEADER_BYTES} bytes (not an event file?)"),
                ));
            }
            let n = read_some(r, &mut chunk, path)?;
            eof = n == 0;
            data.extend_from_slice(&chunk[..n]);
        };
        let line = String::from_utf8_lossy(&data[pos + 2..nl]);
        let line = line.trim_end_matches('\r').trim();
        pos = nl + 1;
        if line == "end" {
            header.len = pos as u64;
            return Ok(header);
        }
        let (k, v) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
        header.lines.push((k.to_string(), v.trim().to_string()));
        if pos > MAX_HEADER_BYTES {
            return Err(Error::header(
                path,
                format!("header longer than {MAX_HEADER_BYTES} bytes (not an event file?)"),
            ));
        }
    }
}

fn read_some<R: Read>(r: &mut R, buf: &mut [u8], path: &Path) -> Result<usize> {
    loop {
        match r.read(buf) {
            Ok(n) => return Ok(n),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(Error::read(path, e)),
        }
    }
}

/// Parse `WxH` (as in `--geometry 1280x720` and `% geometry 1280x720`) within
/// [`Geometry::is_supported`].
pub fn parse_geometry(s: &str) -> Option<Geometry> {
    let (w, h) = s.trim().split_once(['x', 'X'])?;
    let width: u32 = w.trim().parse().ok()?;
    let height: u32 = h.trim().parse().ok()?;
    let g = Geometry { width, height };
    g.is_supported().then_some(g)
}

/// Geometry of a `.raw` file: `height=`/`width=` in `% format`, then `% geometry WxH`, then the
/// `system_ID` table (21 → 640×480; 48, 49 → 1280×720). `None` when the header says nothing.
pub fn raw_geometry(h: &Header) -> Option<Geometry> {
    let opt = |k| h.format_option(k).and_then(|v| v.parse::<u32>().ok());
    if let (Some(width), Some(height)) = (opt("width"), opt("height")) {
        if (1..=65535).contains(&width) && (1..=65535).contains(&height) {
            return Some(Geometry { width, height });
        }
    }
    if let Some(g) = h.get("geometry").and_then(parse_geometry) {
        return Some(g);
    }
    match h.get("system_ID").map(str::trim) {
        Some("21") => Some(Geometry::GEN3),
        Some("48") | Some("49") => Some(Geometry::GEN41),
        _ => None,
    }
}

/// Geometry of a `.dat` file from `% Width` and `% Height`.
pub fn dat_geometry(h: &Header) -> Option<Geometry> {
    let width: u32 = h.get_ci("Width")?.parse().ok()?;
    let height: u32 = h.get_ci("Height")?.parse().ok()?;
    let ok = |v: u32| (1..=65535).contains(&v);
    (ok(width) && ok(height)).then_some(Geometry { width, height })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(bytes: &[u8]) -> Result<Header> {
        read_header(&mut &bytes[..], Path::new("t.raw"))
    }

    #[test]
    fn header_ends_at_first_non_percent_line_or_end_marker() {
        let h = parse(b"% evt 3.0\n% format EVT3;height=720;width=1280\r\n\x01\x02").unwrap();
        assert_eq!(h.len, 47);
        assert_eq!(h.get("evt"), Some("3.0"));
        assert_eq!(h.format_name(), Some("EVT3"));
        assert_eq!(raw_geometry(&h), Some(Geometry::GEN41));
        let h = parse(b"% a b\n% end\n% c d\n").unwrap();
        assert_eq!(h.lines.len(), 1);
        assert_eq!(h.len, 12);
    }

    #[test]
    fn geometry_falls_back_to_geometry_line_then_system_id() {
        let h = parse(b"% geometry 320x320\n% system_ID 21\n").unwrap();
        assert_eq!(raw_geometry(&h), Some(Geometry { width: 320, height: 320 }));
        let h = parse(b"% system_ID 21\n").unwrap();
        assert_eq!(raw_geometry(&h), Some(Geometry::GEN3));
        let h = parse(b"% system_ID 7\n").unwrap();
        assert_eq!(raw_geometry(&h), None);
    }

    #[test]
    fn unterminated_header_line_is_an_error_naming_its_offset() {
        let e = parse(b"% evt 3.0\n% form").unwrap_err().to_string();
        assert!(e.contains("t.raw") && e.contains("byte 10"), "{e}");
    }

    #[test]
    fn geometry_strings() {
        assert_eq!(parse_geometry("1280x720"), Some(Geometry::GEN41));
        assert_eq!(parse_geometry("0x720"), None);
        assert_eq!(parse_geometry("1280"), None);
        assert_eq!(parse_geometry("axb"), None);
        // 2·w·h must stay below 2^31 (pixel indices downstream).
        assert_eq!(parse_geometry("65535x65535"), None);
        assert_eq!(parse_geometry("16384x2048"), Some(Geometry { width: 16384, height: 2048 }));
        assert_eq!(parse_geometry("16384x2049"), None);
        assert_eq!(parse_geometry("16385x1"), None);
    }
}
