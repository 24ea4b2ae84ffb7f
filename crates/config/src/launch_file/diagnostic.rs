//! Launch-file errors that point at file, line and column.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A problem with a launch file (exit code 2).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line, 0 when the problem has no place (missing file, missing section).
    pub line: usize,
    /// 1-based column.
    pub col: usize,
    /// The field concerned, e.g. `run.ticks`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub message: String,
    /// The offending source line.
    pub snippet: Option<String>,
}

impl std::error::Error for ConfigError {}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "{}:{}:{}: ", self.path.display(), self.line, self.col)?;
        } else {
            write!(f, "{}: ", self.path.display())?;
        }
        if self.field.is_empty() {
            write!(f, "{}", self.message)?;
        } else {
            write!(f, "{}: {}", self.field, self.message)?;
        }
        if let Some(s) = &self.snippet {
            write!(
                f,
                "\n  {:>4} | {s}\n       | {}^",
                self.line,
                " ".repeat(self.col.saturating_sub(1))
            )?;
        }
        Ok(())
    }
}

/// 1-based (line, column) of byte `offset` in `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rsplit('\n')
        .next()
        .map(|l| l.chars().count())
        .unwrap_or(0)
        + 1;
    (line, col)
}

impl ConfigError {
    /// An error at `span` of `text` (an empty span at 0 means "no place").
    pub fn at(path: &Path, text: &str, span: Range<usize>, field: &str, message: String) -> Self {
        if span == (0..0) {
            return Self {
                path: path.to_path_buf(),
                line: 0,
                col: 0,
                field: field.into(),
                message,
                snippet: None,
            };
        }
        let (line, col) = line_col(text, span.start);
        let snippet = text.lines().nth(line - 1).map(str::to_string);
        Self {
            path: path.to_path_buf(),
            line,
            col,
            field: field.into(),
            message,
            snippet,
        }
    }

    /// A file that cannot be read.
    pub fn io(path: &Path, e: &std::io::Error) -> Self {
        Self {
            path: path.to_path_buf(),
            line: 0,
            col: 0,
            field: String::new(),
            message: format!("cannot read the launch file: {e}"),
            snippet: None,
        }
    }

    /// A syntax or type error reported by the TOML parser.
    pub fn from_toml(path: &Path, text: &str, e: &toml::de::Error) -> Self {
        let message = e.message().trim().to_string();
        match e.span() {
            Some(span) => Self::at(path, text, span, "", message),
            None => Self {
                path: path.to_path_buf(),
                line: 0,
                col: 0,
                field: String::new(),
                message,
                snippet: None,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column_are_one_based() {
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
        assert_eq!(line_col("ab", 0), (1, 1));
    }
}
