//! Reading and writing site files: `x,y` a line, an optional header, `#` comments.

use std::fmt;
use std::path::Path;

/// A site file that could not be read.
#[derive(Debug)]
pub enum SitesFileError {
    /// The file could not be opened or read.
    Io(std::io::Error),
    /// A line is not two finite numbers.
    BadLine {
        /// 1-based line number.
        line: usize,
        /// The offending text.
        text: String,
    },
}

impl fmt::Display for SitesFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(e) => write!(f, "{e}"),
            Self::BadLine { line, text } => {
                write!(
                    f,
                    "line {line}: expected 'x,y' with two finite numbers, got '{text}'"
                )
            }
        }
    }
}

impl std::error::Error for SitesFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            Self::BadLine { .. } => None,
        }
    }
}

/// Parses site text: one `x,y` (or `x y`) a line; a first line that is not numeric is a header;
/// blank lines and lines starting with `#` are skipped.
///
/// # Errors
/// [`SitesFileError::BadLine`] naming the first malformed line.
pub fn parse_sites(text: &str) -> Result<Vec<f64>, SitesFileError> {
    let mut out = Vec::new();
    let mut seen_data = false;
    for (k, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty());
        let parsed = match (parts.next(), parts.next(), parts.next()) {
            (Some(a), Some(b), None) => match (a.parse::<f64>(), b.parse::<f64>()) {
                (Ok(x), Ok(y)) if x.is_finite() && y.is_finite() => Some((x, y)),
                _ => None,
            },
            _ => None,
        };
        match parsed {
            Some((x, y)) => {
                out.push(x);
                out.push(y);
                seen_data = true;
            }
            None if !seen_data && k == first_content_line(text) && is_header(line) => {}
            None => {
                return Err(SitesFileError::BadLine {
                    line: k + 1,
                    text: raw.to_string(),
                })
            }
        }
    }
    Ok(out)
}

fn first_content_line(text: &str) -> usize {
    text.lines()
        .position(|l| {
            let t = l.trim();
            !t.is_empty() && !t.starts_with('#')
        })
        .unwrap_or(0)
}

fn is_header(line: &str) -> bool {
    line.chars().any(|c| c.is_ascii_alphabetic()) && line.parse::<f64>().is_err()
}

/// Reads a site file.
///
/// # Errors
/// [`SitesFileError`].
pub fn read_sites(path: &Path) -> Result<Vec<f64>, SitesFileError> {
    let text = std::fs::read_to_string(path).map_err(SitesFileError::Io)?;
    parse_sites(&text)
}

/// Formats sites as `x,y` lines under an `x,y` header; Rust's shortest round-trip formatting
/// makes the file reproduce every bit.
pub fn format_sites(sites: &[f64]) -> String {
    let mut s = String::with_capacity(sites.len() * 20 + 4);
    s.push_str("x,y\n");
    for p in sites.chunks_exact(2) {
        use std::fmt::Write;
        let _ = writeln!(s, "{:?},{:?}", p[0], p[1]);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_bit_exact() {
        let v = vec![0.1, 1.0 / 3.0, -2.5e-300, 1e12, std::f64::consts::PI, 0.0];
        let back = parse_sites(&format_sites(&v)).unwrap();
        assert_eq!(
            v.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            back.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
    }

    #[test]
    fn malformed_line_is_named() {
        let e = parse_sites("x,y\n0.1,0.2\n0.3\n").unwrap_err();
        assert!(matches!(e, SitesFileError::BadLine { line: 3, .. }), "{e}");
        let e = parse_sites("0.1,0.2\nnan,0.2\n").unwrap_err();
        assert!(matches!(e, SitesFileError::BadLine { line: 2, .. }), "{e}");
        let e = parse_sites("0.1,0.2\nx,y\n").unwrap_err();
        assert!(matches!(e, SitesFileError::BadLine { line: 2, .. }), "{e}");
        assert_eq!(
            parse_sites("# c\nx y\n1 2\n\n3,4\n").unwrap(),
            vec![1.0, 2.0, 3.0, 4.0]
        );
    }
}
