//! Located error messages and did-you-mean suggestions.

use std::fmt;
use std::sync::Arc;

/// A position in an input file (1-based line and column) or on the command line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    pub file: Arc<str>,
    pub line: usize,
    pub col: usize,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 { write!(f, "{}", self.file) } else { write!(f, "{}:{}:{}", self.file, self.line, self.col) }
    }
}

impl Location {
    pub fn new(file: &Arc<str>, line: usize, col: usize) -> Self {
        Location { file: file.clone(), line, col }
    }

    /// The location of byte `offset` within `src` (which starts at this location).
    pub fn advance(&self, src: &str, offset: usize) -> Location {
        let (mut line, mut col) = (self.line, self.col);
        for (i, ch) in src.char_indices() {
            if i >= offset {
                break;
            }
            if ch == '\n' {
                line += 1;
                col = 1;
            } else {
                col += 1;
            }
        }
        Location { file: self.file.clone(), line, col }
    }

    /// The location of a (1-based) line/column position reported relative to a text that
    /// starts at this location.
    pub fn relative(&self, line: usize, col: usize) -> Location {
        if line <= 1 {
            Location { file: self.file.clone(), line: self.line, col: self.col + col.saturating_sub(1) }
        } else {
            Location { file: self.file.clone(), line: self.line + line - 1, col }
        }
    }
}

/// One error, with where it happened if known.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    pub loc: Option<Location>,
    pub message: String,
}

impl Diagnostic {
    pub fn new(loc: Option<Location>, message: impl Into<String>) -> Self {
        Diagnostic { loc, message: message.into() }
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.loc {
            Some(l) => write!(f, "{l}: error: {}", self.message),
            None => write!(f, "error: {}", self.message),
        }
    }
}

/// All errors found while loading or checking a graph.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct Diagnostics(pub Vec<Diagnostic>);

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{d}")?;
        }
        Ok(())
    }
}

impl From<Diagnostic> for Diagnostics {
    fn from(d: Diagnostic) -> Self {
        Diagnostics(vec![d])
    }
}

/// Levenshtein distance (small strings only).
fn distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(!ca.eq_ignore_ascii_case(cb));
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// `"; did you mean \"x\"?"` for the closest candidate, or a list of what exists.
pub fn suggest<'a>(wanted: &str, candidates: impl IntoIterator<Item = &'a str>) -> String {
    let all: Vec<&str> = candidates.into_iter().collect();
    let best = all.iter().map(|c| (distance(wanted, c), *c)).min_by_key(|(d, c)| (*d, c.len()));
    match best {
        Some((d, c)) if d <= (wanted.len().max(3) / 3).max(2) => format!("; did you mean {c:?}?"),
        _ if all.is_empty() => "; there are none".to_string(),
        _ if all.len() <= 12 => format!("; expected one of: {}", all.join(", ")),
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn suggestions() {
        assert_eq!(suggest("Gian", ["Gain", "Sum", "Constant"]), "; did you mean \"Gain\"?");
        assert_eq!(suggest("zzzzzz", ["a", "b"]), "; expected one of: a, b");
        assert_eq!(suggest("x", std::iter::empty()), "; there are none");
    }
    #[test]
    fn relative_locations() {
        let l = Location::new(&Arc::from("f.ron"), 10, 5);
        assert_eq!(l.relative(1, 3), Location::new(&Arc::from("f.ron"), 10, 7));
        assert_eq!(l.relative(3, 2), Location::new(&Arc::from("f.ron"), 12, 2));
        assert_eq!(l.advance("ab\ncd", 4), Location::new(&Arc::from("f.ron"), 11, 2));
    }
}
