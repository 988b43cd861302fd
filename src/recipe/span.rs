//! Byte offsets of a recipe's text -> line:column and the dotted key they belong to.

use std::ops::Range;

/// 1-based line and column of a byte offset (columns count characters).
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..floor_char_boundary(text, offset)];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map(|i| i + 1).unwrap_or(0);
    let col = before[line_start..].chars().count() + 1;
    (line, col)
}

fn floor_char_boundary(text: &str, mut i: usize) -> usize {
    while i > 0 && !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// Best-effort dotted key at a byte offset: the last `[table]` header above it joined with
/// the key written before `=` on the offset's line (for error messages of the TOML parser,
/// which point at the value but do not always name the key).
pub fn key_at(text: &str, span: &Range<usize>) -> Option<String> {
    let start = floor_char_boundary(text, span.start.min(text.len()));
    let mut table: Option<String> = None;
    let mut offset = 0usize;
    for line in text.split_inclusive('\n') {
        let end = offset + line.len();
        let trimmed = line.trim();
        if start >= end {
            if let Some(h) = header_of(trimmed) {
                table = Some(h);
            }
            offset = end;
            continue;
        }
        if let Some(h) = header_of(trimmed) {
            return Some(h);
        }
        let upto = &line[..(start - offset).min(line.len())];
        let key =
            upto.split('=').next().map(str::trim).filter(|k| {
                upto.contains('=') && !k.is_empty() && !k.contains(['{', '[', ',', '"'])
            });
        return match (table, key) {
            (Some(t), Some(k)) => Some(format!("{t}.{k}")),
            (None, Some(k)) => Some(k.to_string()),
            (Some(t), None) => Some(t),
            (None, None) => None,
        };
    }
    table
}

fn header_of(trimmed: &str) -> Option<String> {
    let inner = trimmed
        .strip_prefix("[[")
        .and_then(|s| s.split("]]").next())
        .or_else(|| trimmed.strip_prefix('[').and_then(|s| s.split(']').next()))?;
    if trimmed.starts_with('[') {
        Some(inner.trim().to_string())
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one() {
        let t = "a = 1\nbb = 2\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 6), (2, 1));
        assert_eq!(line_col(t, 11), (2, 6));
    }

    #[test]
    fn key_at_joins_table_and_key() {
        let t = "version = 1\n[haze]\nA = \"x\"\n";
        let off = t.find("\"x\"").unwrap();
        assert_eq!(key_at(t, &(off..off + 3)).as_deref(), Some("haze.A"));
        let off = t.find("1").unwrap();
        assert_eq!(key_at(t, &(off..off + 1)).as_deref(), Some("version"));
    }
}
