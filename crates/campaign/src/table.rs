//! The CSV tables of a campaign (`episodes.csv`, `events.csv`, `faults.csv`): one column per
//! field of the row type in its declaration order; empty = none; strings quoted. Numbers are
//! written in their shortest exact form and read back exactly, so a table read and written
//! again is the same bytes (`tandem campaign merge` relies on it).

use serde::de::{DeserializeOwned, IgnoredAny, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Map, Number, Value};

/// The field names of a serialized struct, in order.
struct Keys(Vec<String>);

impl<'de> Deserialize<'de> for Keys {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Keys, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Keys;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a struct")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Keys, A::Error> {
                let mut keys = Vec::new();
                while let Some(k) = map.next_key::<String>()? {
                    map.next_value::<IgnoredAny>()?;
                    keys.push(k);
                }
                Ok(Keys(keys))
            }
        }
        d.deserialize_map(V)
    }
}

/// Why a table could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// A value that is not a number, a string, a boolean or null.
    #[error("not a table cell: {0}")]
    Cell(String),
    /// A row that is not a struct.
    #[error("a row must be a struct")]
    NotARow,
    /// The text has no header line.
    #[error("empty table")]
    Empty,
    /// A line that does not parse.
    #[error("line {line}: {message}")]
    Line {
        /// Its number (the header is line 1).
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A row that serde cannot convert.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

fn cell(v: &Value) -> Result<String, TableError> {
    Ok(match v {
        Value::Null => String::new(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => n.to_string(),
        Value::String(s) => format!("\"{}\"", s.replace('"', "\"\"")),
        other => return Err(TableError::Cell(other.to_string())),
    })
}

/// The table of `rows` (header line first).
pub fn write<T: Serialize>(rows: &[T], header_of: &T) -> Result<String, TableError> {
    let text = serde_json::to_string(header_of)?;
    let Keys(keys) = serde_json::from_str(&text)?;
    let mut out = keys.join(",");
    out.push('\n');
    for row in rows {
        let Value::Object(map) = serde_json::to_value(row)? else {
            return Err(TableError::NotARow);
        };
        let cells: Result<Vec<String>, TableError> =
            keys.iter().map(|k| cell(map.get(k).unwrap_or(&Value::Null))).collect();
        out.push_str(&cells?.join(","));
        out.push('\n');
    }
    Ok(out)
}

/// Splits one line into cells: `(text, quoted)`.
fn split(line: &str) -> Result<Vec<(String, bool)>, String> {
    let mut cells = Vec::new();
    let mut chars = line.chars().peekable();
    loop {
        let mut text = String::new();
        let quoted = chars.peek() == Some(&'"');
        if quoted {
            chars.next();
            loop {
                match chars.next() {
                    Some('"') if chars.peek() == Some(&'"') => {
                        chars.next();
                        text.push('"');
                    }
                    Some('"') => break,
                    Some(c) => text.push(c),
                    None => return Err("unterminated quote".into()),
                }
            }
        }
        while let Some(&c) = chars.peek() {
            if c == ',' {
                break;
            }
            if quoted {
                return Err("text after a closing quote".into());
            }
            text.push(c);
            chars.next();
        }
        cells.push((text, quoted));
        if chars.next().is_none() {
            return Ok(cells);
        }
    }
}

fn value(text: &str, quoted: bool) -> Value {
    if quoted {
        return Value::String(text.to_owned());
    }
    match text {
        "" => Value::Null,
        "true" => Value::Bool(true),
        "false" => Value::Bool(false),
        _ => {
            if let Ok(u) = text.parse::<u64>() {
                Value::Number(u.into())
            } else if let Ok(i) = text.parse::<i64>() {
                Value::Number(i.into())
            } else if let Some(n) = text.parse::<f64>().ok().and_then(Number::from_f64) {
                Value::Number(n)
            } else {
                Value::String(text.to_owned())
            }
        }
    }
}

/// Reads a table written by [`write()`].
pub fn read<T: DeserializeOwned>(text: &str) -> Result<Vec<T>, TableError> {
    let mut lines = text.lines();
    let at = |line: usize| move |message: String| TableError::Line { line, message };
    let header: Vec<String> = split(lines.next().ok_or(TableError::Empty)?)
        .map_err(at(1))?
        .into_iter()
        .map(|(t, _)| t)
        .collect();
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let cells = split(line).map_err(at(i + 2))?;
        if cells.len() != header.len() {
            return Err(at(i + 2)(format!("{} cells, {} columns", cells.len(), header.len())));
        }
        let map: Map<String, Value> =
            header.iter().cloned().zip(cells.iter().map(|(t, q)| value(t, *q))).collect();
        out.push(serde_json::from_value(Value::Object(map)).map_err(|e| at(i + 2)(e.to_string()))?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct R {
        name: String,
        n: u64,
        x: f64,
        y: Option<f64>,
        ok: bool,
    }

    #[test]
    fn a_table_reads_back_exactly_and_writes_the_same_bytes() {
        let rows = vec![
            R { name: "a, \"b\"".into(), n: 3, x: 0.1 + 0.2, y: None, ok: true },
            R { name: "12".into(), n: 0, x: -1e-17, y: Some(30.0), ok: false },
            R {
                name: String::new(),
                n: u64::MAX,
                x: 1.0 / 3.0,
                y: Some(f64::MIN_POSITIVE),
                ok: true,
            },
        ];
        let text = write(&rows, &rows[0]).unwrap();
        assert!(text.starts_with("name,n,x,y,ok\n"), "{text}");
        let back: Vec<R> = read(&text).unwrap();
        assert_eq!(back, rows);
        assert_eq!(write(&back, &back[0]).unwrap(), text);
    }
}
