//! Device specs: `KIND[:PATH][?KEY=VALUE&…]`, e.g. `ascii:/dev/ttyUSB0?baud=9600&sep=%2C`.
//! Values may be percent-encoded (`%20` a space, `%2C` a comma, `%3B` a semicolon).

use std::cell::RefCell;
use std::collections::BTreeSet;

use crate::error::{Error, EscapeError, ValueError};

/// A parsed device spec. Every key must be used by the driver it names: an unknown key is
/// an error, so a typo does not pass silently.
#[derive(Debug, Clone)]
pub struct DeviceSpec {
    /// The text as given.
    pub text: String,
    /// `sim`, `ascii`, `modbus`, …
    pub kind: String,
    /// The device path, empty when none.
    pub path: String,
    options: Vec<(String, String)>,
    used: RefCell<BTreeSet<String>>,
}

impl DeviceSpec {
    /// Parses a spec.
    pub fn parse(text: &str) -> Result<Self, Error> {
        let (head, query) = match text.split_once('?') {
            Some((h, q)) => (h, Some(q)),
            None => (text, None),
        };
        let (kind, path) = match head.split_once(':') {
            Some((k, p)) => (k, p),
            None => (head, ""),
        };
        if kind.is_empty() {
            return Err(Error::NoKind {
                spec: text.to_string(),
            });
        }
        let mut options = Vec::new();
        for pair in query.unwrap_or("").split('&').filter(|p| !p.is_empty()) {
            let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
            let v = percent_decode(v).map_err(|source| Error::BadEscape {
                key: k.to_string(),
                spec: text.to_string(),
                source,
            })?;
            if options.iter().any(|(ok, _): &(String, String)| ok == k) {
                return Err(Error::RepeatedOption {
                    key: k.to_string(),
                    spec: text.to_string(),
                });
            }
            options.push((k.to_string(), v));
        }
        Ok(Self {
            text: text.to_string(),
            kind: kind.to_string(),
            path: path.to_string(),
            options,
            used: RefCell::new(BTreeSet::new()),
        })
    }

    /// The value of an option, marking it used.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.used.borrow_mut().insert(key.to_string());
        self.options
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// A finite number option.
    pub fn get_f64(&self, key: &str) -> Result<Option<f64>, Error> {
        match self.get(key) {
            None => Ok(None),
            Some(v) => {
                let x: f64 = v.trim().parse().map_err(|source| Error::OptionNotANumber {
                    key: key.to_string(),
                    value: v.to_string(),
                    source,
                })?;
                if !x.is_finite() {
                    return Err(Error::OptionNotFinite {
                        key: key.to_string(),
                        value: v.to_string(),
                    });
                }
                Ok(Some(x))
            }
        }
    }

    /// Fails on options no driver asked for.
    pub fn check_all_used(&self) -> Result<(), Error> {
        let used = self.used.borrow();
        let unknown: Vec<String> = self
            .options
            .iter()
            .map(|(k, _)| k)
            .filter(|k| !used.contains(*k))
            .cloned()
            .collect();
        if !unknown.is_empty() {
            return Err(Error::UnknownOptions {
                keys: unknown,
                spec: self.text.clone(),
            });
        }
        Ok(())
    }
}

fn percent_decode(text: &str) -> Result<String, EscapeError> {
    // The crate leaves a malformed escape as it is; in a spec it is a mistake.
    for (i, _) in text.match_indices('%') {
        let hex = text.get(i + 1..i + 3).ok_or(EscapeError::Truncated)?;
        if !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(EscapeError::NotHex {
                hex: hex.to_string(),
            });
        }
    }
    let decoded = percent_encoding::percent_decode_str(text)
        .decode_utf8()
        .map_err(EscapeError::NotUtf8)?;
    Ok(decoded.into_owned())
}

/// `2.5` (all three) or `1,2,3`.
pub fn parse_one_or_three(text: &str) -> Result<[f64; 3], ValueError> {
    let values: Vec<f64> = text
        .split(',')
        .map(|s| {
            let v: f64 = s.trim().parse().map_err(|source| ValueError::NotANumber {
                text: s.to_string(),
                source,
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(ValueError::NotFinite {
                    text: s.to_string(),
                })
            }
        })
        .collect::<Result<_, _>>()?;
    match values.as_slice() {
        [v] => Ok([*v; 3]),
        [a, b, c] => Ok([*a, *b, *c]),
        _ => Err(ValueError::OneOrThree { got: values.len() }),
    }
}

/// `x,y,z` with optional signs, e.g. `-y,x,z`: tool axis i is the named sensor axis.
pub fn parse_axis_map(text: &str) -> Result<([usize; 3], [f64; 3]), ValueError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(ValueError::AxisCount {
            text: text.to_string(),
        });
    }
    let mut map = [0; 3];
    let mut sign = [1.0; 3];
    for (i, p) in parts.iter().enumerate() {
        let (s, axis) = match p.strip_prefix('-') {
            Some(rest) => (-1.0, rest),
            None => (1.0, p.strip_prefix('+').unwrap_or(p)),
        };
        map[i] = match axis {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => {
                return Err(ValueError::Axis {
                    axis: p.to_string(),
                });
            }
        };
        sign[i] = s;
    }
    let mut seen = map;
    seen.sort_unstable();
    if seen != [0, 1, 2] {
        return Err(ValueError::AxisRepeated {
            text: text.to_string(),
        });
    }
    Ok((map, sign))
}

/// `1/0/true/false/yes/no/on/off`.
pub fn parse_bool(text: &str) -> Result<bool, ValueError> {
    match text {
        "1" | "true" | "yes" | "on" => Ok(true),
        "0" | "false" | "no" | "off" => Ok(false),
        _ => Err(ValueError::NotBool {
            text: text.to_string(),
        }),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn spec_parts_and_options() {
        let s = DeviceSpec::parse("ascii:/dev/ttyUSB0?baud=9600&sep=%2C%20&prefix=F:").unwrap();
        assert_eq!(s.kind, "ascii");
        assert_eq!(s.path, "/dev/ttyUSB0");
        assert_eq!(s.get("sep"), Some(", "));
        assert_eq!(s.get("prefix"), Some("F:"));
        assert_eq!(s.get_f64("baud").unwrap(), Some(9600.0));
        s.check_all_used().unwrap();
        let s = DeviceSpec::parse("sim").unwrap();
        assert_eq!((s.kind.as_str(), s.path.as_str()), ("sim", ""));
    }

    #[test]
    fn unknown_and_repeated_options_are_errors() {
        let s = DeviceSpec::parse("sim?rat=5").unwrap();
        let e = s.check_all_used().unwrap_err();
        assert!(e.to_string().contains("rat"), "{e}");
        assert!(DeviceSpec::parse("sim?rate=1&rate=2").is_err());
        assert!(DeviceSpec::parse("sim?sep=%G1").is_err());
    }

    #[test]
    fn escapes_decode_and_malformed_ones_are_errors() {
        let s = DeviceSpec::parse("sim?a=%3b%3B%25&b=%C3%A9").unwrap();
        assert_eq!((s.get("a"), s.get("b")), (Some(";;%"), Some("\u{e9}")));
        for bad in ["%", "%4", "x%4", "%+1", "%-1", "%%41", "%\u{e9}", "%FF"] {
            assert!(DeviceSpec::parse(&format!("sim?a={bad}")).is_err(), "{bad}");
        }
    }

    #[test]
    fn axis_maps() {
        assert_eq!(
            parse_axis_map("-y,x,z").unwrap(),
            ([1, 0, 2], [-1.0, 1.0, 1.0])
        );
        assert!(parse_axis_map("x,x,z").is_err());
        assert!(parse_axis_map("x,y").is_err());
        assert_eq!(parse_one_or_three("2").unwrap(), [2.0; 3]);
        assert!(parse_one_or_three("1,2").is_err());
        assert!(parse_one_or_three("nan").is_err());
    }
}
