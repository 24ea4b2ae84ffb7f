//! User files: the hand-written TOML a lab keeps for its volunteers (spec/mpl.md section 3).
//!
//! ```toml
//! [[user]]
//! id = "volunteer-07"
//! type = "reserved"        # aggressive | medium | reserved
//! a = -0.72                # [-1, 1]
//! c = 0.35                 # [-1, 1]
//! b = [0.01, -0.02, 0.0, 0.03]
//! ```

use std::collections::HashSet;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::user::User;

/// A problem with a user file; names the file, the line, the user and the field.
#[derive(Debug, Clone, PartialEq)]
pub struct UserFileError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line, 0 when unknown.
    pub line: usize,
    /// 1-based `[[user]]` entry, when the problem is inside one.
    pub entry: Option<usize>,
    /// The user's id, when known.
    pub user: Option<String>,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl std::error::Error for UserFileError {}

impl fmt::Display for UserFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        match (&self.user, self.entry) {
            (Some(id), Some(n)) => write!(f, ": user {id:?} (entry {n})")?,
            (None, Some(n)) => write!(f, ": user entry {n}")?,
            (Some(id), None) => write!(f, ": user {id:?}")?,
            (None, None) => {}
        }
        write!(f, ": {}", self.message)
    }
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct Doc {
    #[serde(default)]
    user: Vec<toml::Spanned<User>>,
}

#[derive(Serialize)]
struct DocOut<'a> {
    user: &'a [User],
}

/// Where each `[[user]]` entry starts, bytes.
fn entry_starts(text: &str) -> Vec<usize> {
    text.match_indices("[[user]]").map(|(i, _)| i).collect()
}

/// The `[[user]]` entry (1-based) that contains byte `offset`, and its `id` if it has one.
fn entry_at(text: &str, offset: usize) -> (Option<usize>, Option<String>) {
    let starts = entry_starts(text);
    let Some(k) = starts.iter().rposition(|s| *s <= offset) else {
        return (None, None);
    };
    let end = starts.get(k + 1).copied().unwrap_or(text.len());
    let id = text[starts[k]..end].lines().find_map(|l| {
        let rest = l
            .trim()
            .strip_prefix("id")?
            .trim_start()
            .strip_prefix('=')?
            .trim();
        Some(rest.trim_matches('"').to_string())
    });
    (Some(k + 1), id)
}

/// Byte range of the `index`-th (0-based) `[[user]]` entry, of the entries starting at
/// `starts`.
fn entry_range(text: &str, starts: &[usize], index: usize) -> Option<std::ops::Range<usize>> {
    let start = *starts.get(index)?;
    Some(start..starts.get(index + 1).copied().unwrap_or(text.len()))
}

/// The key of the `key = value` line holding byte `offset` (the field a parse error is in).
fn key_at(text: &str, offset: usize) -> Option<&str> {
    let offset = offset.min(text.len());
    let start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
    let (key, _) = text[start..].split_once('=')?;
    let key = key.trim();
    (!key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-'))
    .then_some(key)
}

/// Allowed values of a field, for the parse errors that do not list them.
fn allowed_of(key: &str) -> Option<&'static str> {
    match key {
        "type" => Some("allowed: aggressive, medium, reserved"),
        "a" | "c" => Some("allowed: a number in -1..=1"),
        "b" => Some("allowed: 4 numbers, each in -1..=1"),
        "id" => Some("allowed: a string, unique in the file"),
        _ => None,
    }
}

/// The line of `field = ...` inside the entry spanning `span`.
fn field_line(text: &str, span: std::ops::Range<usize>, field: &str) -> Option<usize> {
    let body = text.get(span.clone())?;
    let mut offset = span.start;
    for l in body.split_inclusive('\n') {
        let t = l.trim_start();
        if t.strip_prefix(field)
            .is_some_and(|rest| rest.trim_start().starts_with('='))
        {
            return Some(line_of(text, offset));
        }
        offset += l.len();
    }
    None
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Parses user-file text; `path` names it in errors. Unknown keys, unknown types, values out
/// of range and duplicate ids are refused.
pub fn parse_users(path: &Path, text: &str) -> Result<Vec<User>, UserFileError> {
    let err =
        |line: usize, entry: Option<usize>, user: Option<String>, message: String| UserFileError {
            path: path.to_path_buf(),
            line,
            entry,
            user,
            message,
        };
    let doc: Doc = toml::from_str(text).map_err(|e| {
        let offset = e.span().map(|s| s.start).unwrap_or(0);
        let (entry, user) = entry_at(text, offset);
        let line = if e.span().is_some() {
            line_of(text, offset)
        } else {
            0
        };
        let message = e.message().trim();
        let message = match e.span().and_then(|s| key_at(text, s.start)) {
            Some(key) => match allowed_of(key).filter(|_| !message.contains("expected one of")) {
                Some(allowed) => format!("field `{key}`: {message}; {allowed}"),
                None => format!("field `{key}`: {message}"),
            },
            None => message.to_string(),
        };
        err(line, entry, user, message)
    })?;
    let starts = entry_starts(text);
    let mut seen = HashSet::new();
    let mut users = Vec::with_capacity(doc.user.len());
    // Lines counted on from the previous entry, not from the top of the file each time: a
    // file of 20,000 users is checked in linear time.
    let (mut at, mut line) = (0, 1);
    for (i, spanned) in doc.user.into_iter().enumerate() {
        let start = spanned.span().start.clamp(at, text.len());
        line += text[at..start].matches('\n').count();
        at = start;
        let span = entry_range(text, &starts, i).unwrap_or(spanned.span());
        let u = spanned.into_inner();
        u.validate().map_err(|e| {
            err(
                field_line(text, span.clone(), e.field).unwrap_or(line),
                Some(i + 1),
                Some(u.id.clone()),
                e.field_and_reason(),
            )
        })?;
        if !seen.insert(u.id.clone()) {
            return Err(err(
                line,
                Some(i + 1),
                Some(u.id.clone()),
                "id is a duplicate: every id must be unique in the file".into(),
            ));
        }
        users.push(u);
    }
    if users.is_empty() {
        return Err(err(0, None, None, "no [[user]] entries".into()));
    }
    Ok(users)
}

/// Reads and parses a user file.
pub fn load_users(path: &Path) -> Result<Vec<User>, UserFileError> {
    let text = mpl_files::read_text_limited(path, mpl_files::USER_FILE_LIMIT).map_err(|e| {
        UserFileError {
            path: path.to_path_buf(),
            line: 0,
            entry: None,
            user: None,
            message: format!("cannot read the user file: {e}"),
        }
    })?;
    parse_users(path, &text)
}

/// The TOML text of a user file holding `users`.
pub fn users_to_toml(users: &[User]) -> String {
    toml::to_string(&DocOut { user: users }).unwrap_or_default()
}

/// Writes `users` to `path` atomically (temporary file, then rename).
pub fn save_users(path: &Path, users: &[User]) -> std::io::Result<()> {
    mpl_files::write_atomic(path, users_to_toml(users).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::user::UserType;

    const GOOD: &str = r#"
[[user]]
id = "volunteer-07"
type = "reserved"
a = -0.72
c = 0.35
b = [0.01, -0.02, 0.0, 0.03]

[[user]]
id = "volunteer-08"
type = "aggressive"
a = 0.9
c = -0.1
b = [0.0, 0.0, 0.0, 0.0]
"#;

    fn bad(text: &str) -> String {
        parse_users(Path::new("users.toml"), text)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_hand_written_file_round_trips() {
        let users = parse_users(Path::new("users.toml"), GOOD).unwrap();
        assert_eq!(users.len(), 2);
        assert_eq!(users[0].user_type, UserType::Reserved);
        assert_eq!(users[0].b, [0.01, -0.02, 0.0, 0.03]);
        let again = parse_users(Path::new("again.toml"), &users_to_toml(&users)).unwrap();
        assert_eq!(again, users);
    }

    #[test]
    fn each_bad_file_names_the_user_and_the_field() {
        let m = bad(&GOOD.replace("c = -0.1", "c = -0.1\nmood = 3"));
        assert!(
            m.contains("users.toml:14")
                && m.contains("\"volunteer-08\" (entry 2)")
                && m.contains("unknown field `mood`"),
            "{m}"
        );
        let m = bad(&GOOD.replace("a = 0.9", "a = 1.5"));
        assert!(
            m.contains("users.toml:12:")
                && m.contains("\"volunteer-08\" (entry 2)")
                && m.contains("a = 1.5 is out of range; allowed -1..=1"),
            "{m}"
        );
        let m = bad(&GOOD.replace("volunteer-08", "volunteer-07"));
        assert!(
            m.contains("\"volunteer-07\" (entry 2)") && m.contains("duplicate"),
            "{m}"
        );
        let m = bad(&GOOD.replace("\"reserved\"", "\"grumpy\""));
        assert!(
            m.contains("\"volunteer-07\" (entry 1)")
                && m.contains("field `type`: unknown variant `grumpy`")
                && m.contains("`aggressive`, `medium`, `reserved`"),
            "{m}"
        );
        let m = bad(&GOOD.replace("b = [0.01, -0.02, 0.0, 0.03]", "b = [0.01, -0.02, 0.0]"));
        assert!(
            m.contains("\"volunteer-07\" (entry 1)") && m.contains("expected"),
            "{m}"
        );
        let m = bad(&GOOD.replace("b = [0.0, 0.0, 0.0, 0.0]", "b = [0.0, 0.0, 2.0, 0.0]"));
        assert!(m.contains("b[2] = 2 is out of range"), "{m}");
        let m = bad(&GOOD.replace("a = -0.72", "a = \"x\""));
        assert!(
            m.contains("users.toml:5") && m.contains("field `a`") && m.contains("-1..=1"),
            "{m}"
        );
        let m = bad("");
        assert!(m.contains("no [[user]] entries"), "{m}");
        let m = bad(&GOOD.replace("id = \"volunteer-08\"\n", ""));
        assert!(
            m.contains("entry 2") && m.contains("missing field `id`"),
            "{m}"
        );
    }

    #[test]
    fn lines_and_entries_are_right_deep_in_a_large_file() {
        let users = crate::sample_users(1, crate::Split::Test, crate::Family::V1, 3000);
        let text = users_to_toml(&users);
        assert_eq!(parse_users(Path::new("u.toml"), &text).unwrap(), users);
        let last = &users[2999].id;
        let broken = text.replacen(
            &format!("id = \"{last}\""),
            &format!("id = \"{last}\"\nmood = 1"),
            1,
        );
        let m = bad(&broken);
        let line = broken[..broken.find("mood").unwrap()].matches('\n').count() + 1;
        assert!(
            m.contains(&format!("users.toml:{line}:")) && m.contains("entry 3000"),
            "{m}"
        );
        let dup = text.replacen(&users[2998].id, last, 1);
        let m = bad(&dup);
        let line = dup[..dup.rfind("[[user]]").unwrap()].matches('\n').count() + 1;
        assert!(
            m.contains(&format!("users.toml:{line}:")) && m.contains("duplicate"),
            "{m}"
        );
    }
}
