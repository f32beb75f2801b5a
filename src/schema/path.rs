//! Definition paths: the one way any feature names a number of a vehicle definition —
//! dispersion targets, a flight's mass-state overrides, trajectory and gain-schedule
//! columns, and every later "edit by path" (tuning parameters, sweeps).
//!
//! A path is `field.field[selector]…`: a selector picks list elements by index (`[2]`),
//! by the element's `name` or `axis` (`[engine]`, `[pitch]`), or all of them (`[*]`);
//! on a number array it is an index (`k_tr[2][1]`). Examples:
//! `base.mass_kg`, `modes[*].freq_hz`, `effectors[engine].thrust_n`,
//! `control.loops[pitch].command_filter[1].freq_hz`, `control.actuators[0].mix.pitch`.
//! The grammar and the selector rules are in `docs/studies.md`.
//!
//! A path is parsed once ([`Path::parse`]) and resolved once against the definition's
//! serialized form ([`select`], which knows the names the file uses); the [`Step`]s it
//! yields then address the typed definition directly through [`Node`], so applying a
//! value costs a few field lookups instead of a round trip through JSON.
//! [`interpolate`] blends two definitions of one shape number by number.

use serde_json::Value;

/// Why a path is refused. Each message names the part of the path at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// The text is not a path.
    #[error("{0}")]
    Syntax(String),
    /// A field name matches nothing.
    #[error("no field '{key}' under '{under}'")]
    NoField {
        /// The field asked for.
        key: String,
        /// The path so far (`(vehicle)` at the top).
        under: String,
    },
    /// A selector on something that is not a list.
    #[error("'{at}' is not a list, cannot select [{selector}]")]
    NotAList {
        /// The path so far.
        at: String,
        /// The selector.
        selector: String,
    },
    /// An index past the end.
    #[error("'{at}' has {len} elements, index {index} is out of range")]
    OutOfRange {
        /// The list.
        at: String,
        /// The index asked for.
        index: usize,
        /// Its length.
        len: usize,
    },
    /// No element carries the name.
    #[error("no element named '{selector}' in '{at}' (names: {})", names.join(", "))]
    NoElement {
        /// The name asked for.
        selector: String,
        /// The list.
        at: String,
        /// The names its elements carry.
        names: Vec<String>,
    },
    /// The path reaches something that holds no number.
    #[error("'{at}': {reason}")]
    NotNumeric {
        /// The path.
        at: String,
        /// What it holds instead.
        reason: String,
    },
    /// A value of another shape than the definition's.
    #[error("'{at}': {value} does not have the shape of the definition's {current}")]
    Shape {
        /// The path.
        at: String,
        /// The value offered.
        value: String,
        /// The definition's value there.
        current: String,
    },
    /// Two definitions that cannot be blended.
    #[error("{at}: {reason}")]
    Mismatch {
        /// Where they differ.
        at: String,
        /// How.
        reason: String,
    },
}

/// How a selector picks list elements.
#[derive(Debug, Clone, PartialEq)]
pub enum Selector {
    /// The element at an index.
    Index(usize),
    /// The element whose `name` (or `axis`) is this.
    Name(String),
    /// Every element.
    All,
}

/// One `field[selector]…` segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// The field name.
    pub key: String,
    /// Selectors after it, in order.
    pub selectors: Vec<Selector>,
}

/// A parsed definition path.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    text: String,
    segments: Vec<Segment>,
}

impl Path {
    /// Parses `a.b[sel].c`. The shorthand `aero.…` means `conditions[*].aero.…`.
    pub fn parse(text: &str) -> Result<Path, PathError> {
        let full = match text.strip_prefix("aero.") {
            Some(rest) => format!("conditions[*].aero.{rest}"),
            None => text.to_string(),
        };
        let mut segments = Vec::new();
        for seg in full.split('.') {
            let (key, mut rest) = match seg.find('[') {
                Some(p) => (&seg[..p], &seg[p..]),
                None => (seg, ""),
            };
            if key.is_empty() {
                return Err(PathError::Syntax(format!("empty field name in '{text}'")));
            }
            if !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(PathError::Syntax(format!(
                    "malformed field name '{key}' in '{text}' (letters, digits and _)"
                )));
            }
            let mut selectors = Vec::new();
            while !rest.is_empty() {
                if !rest.starts_with('[') {
                    return Err(PathError::Syntax(format!("malformed selector in '{seg}'")));
                }
                let end = rest
                    .find(']')
                    .ok_or_else(|| PathError::Syntax(format!("unclosed '[' in '{seg}'")))?;
                let sel = &rest[1..end];
                selectors.push(match sel {
                    "*" => Selector::All,
                    "" => return Err(PathError::Syntax(format!("empty selector in '{seg}'"))),
                    _ => sel
                        .parse::<usize>()
                        .map_or_else(|_| Selector::Name(sel.to_string()), Selector::Index),
                });
                rest = &rest[end + 1..];
            }
            segments.push(Segment {
                key: key.to_string(),
                selectors,
            });
        }
        Ok(Path {
            text: text.to_string(),
            segments,
        })
    }

    /// The path as written.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// Its segments (after the `aero.` shorthand is expanded).
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }
}

impl std::fmt::Display for Path {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

/// One step into a definition: a field, or a list (or number array) element.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Step {
    /// A field by the name the file uses.
    Key(String),
    /// An element by index.
    Index(usize),
}

/// One place a path selects.
#[derive(Debug, Clone)]
pub struct Match<'a> {
    /// The path to it with the selectors as written, except that `[*]` over a list
    /// other than `conditions` names the element picked (its name, or its index).
    pub display: String,
    /// The labels of the elements `[*]` picked, conditions excepted: matches with the
    /// same labels are one element.
    pub picked: Vec<String>,
    /// The steps to it.
    pub steps: Vec<Step>,
    /// What is there, in the serialized definition.
    pub value: &'a Value,
}

/// The label an element goes by: its `name`, else its `axis`.
fn label_of(x: &Value) -> Option<&str> {
    ["name", "axis"]
        .iter()
        .find_map(|f| x.get(f).and_then(|n| n.as_str()))
}

/// Every place `path` selects in `root` (a definition's serialized form), in order.
pub fn select<'a>(root: &'a Value, path: &Path) -> Result<Vec<Match<'a>>, PathError> {
    let mut cur = vec![Match {
        display: String::new(),
        picked: Vec::new(),
        steps: Vec::new(),
        value: root,
    }];
    for seg in &path.segments {
        let mut next = Vec::new();
        for m in cur {
            let child = m.value.get(&seg.key).ok_or_else(|| PathError::NoField {
                key: seg.key.clone(),
                under: if m.display.is_empty() {
                    "(vehicle)".into()
                } else {
                    m.display.clone()
                },
            })?;
            let mut here = Match {
                display: if m.display.is_empty() {
                    seg.key.clone()
                } else {
                    format!("{}.{}", m.display, seg.key)
                },
                picked: m.picked,
                steps: m.steps,
                value: child,
            };
            here.steps.push(Step::Key(seg.key.clone()));
            let mut items = vec![here];
            for sel in &seg.selectors {
                let mut expanded = Vec::new();
                for it in items {
                    expanded.extend(pick(it, sel)?);
                }
                items = expanded;
            }
            next.extend(items);
        }
        cur = next;
    }
    Ok(cur)
}

/// The elements of one list a selector picks.
fn pick<'a>(m: Match<'a>, sel: &Selector) -> Result<Vec<Match<'a>>, PathError> {
    let text = match sel {
        Selector::Index(i) => i.to_string(),
        Selector::Name(n) => n.clone(),
        Selector::All => "*".into(),
    };
    let arr = m.value.as_array().ok_or_else(|| PathError::NotAList {
        at: m.display.clone(),
        selector: text.clone(),
    })?;
    let child = |i: usize, display: String, picked: Vec<String>| {
        let mut steps = m.steps.clone();
        steps.push(Step::Index(i));
        Match {
            display,
            picked,
            steps,
            value: &arr[i],
        }
    };
    match sel {
        Selector::All => {
            // A draw over every flight condition is one draw; over any other list,
            // each element is its own.
            let shared = m.display.ends_with("conditions");
            Ok((0..arr.len())
                .map(|i| {
                    let label = label_of(&arr[i]).map_or(i.to_string(), str::to_string);
                    if shared {
                        child(i, format!("{}[*]", m.display), m.picked.clone())
                    } else {
                        let mut p = m.picked.clone();
                        p.push(label.clone());
                        child(i, format!("{}[{label}]", m.display), p)
                    }
                })
                .collect())
        }
        Selector::Index(i) if *i < arr.len() => Ok(vec![child(
            *i,
            format!("{}[{text}]", m.display),
            m.picked.clone(),
        )]),
        Selector::Index(i) => Err(PathError::OutOfRange {
            at: m.display.clone(),
            index: *i,
            len: arr.len(),
        }),
        Selector::Name(n) => {
            let i = arr
                .iter()
                .position(|x| label_of(x) == Some(n.as_str()))
                .ok_or_else(|| PathError::NoElement {
                    selector: n.clone(),
                    at: m.display.clone(),
                    names: arr.iter().filter_map(label_of).map(String::from).collect(),
                })?;
            Ok(vec![child(
                i,
                format!("{}[{text}]", m.display),
                m.picked.clone(),
            )])
        }
    }
}

/// The steps to every number under `v` (itself, or the entries of a number array),
/// appended to `steps`.
pub fn numbers_under(v: &Value, steps: &[Step], at: &str) -> Result<Vec<Vec<Step>>, PathError> {
    fn walk(
        v: &Value,
        steps: &mut Vec<Step>,
        out: &mut Vec<Vec<Step>>,
    ) -> Result<(), &'static str> {
        match v {
            Value::Number(_) => {
                out.push(steps.clone());
                Ok(())
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    steps.push(Step::Index(i));
                    walk(x, steps, out)?;
                    steps.pop();
                }
                Ok(())
            }
            Value::Null => Err("the field is not set in the vehicle file"),
            _ => Err("not a numeric field"),
        }
    }
    let mut out = Vec::new();
    walk(v, &mut steps.to_vec(), &mut out).map_err(|reason| PathError::NotNumeric {
        at: at.to_string(),
        reason: reason.to_string(),
    })?;
    Ok(out)
}

/// Every numeric leaf path of a serialized definition, with `[name]` selectors where
/// list elements carry a name or axis (for suggestions in messages).
pub fn numeric_paths(v: &Value) -> Vec<String> {
    fn walk(v: &Value, prefix: &str, out: &mut Vec<String>) {
        match v {
            Value::Number(_) => out.push(prefix.to_string()),
            Value::Object(m) => {
                for (k, x) in m {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(x, &p, out);
                }
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    let sel = label_of(x).map_or(i.to_string(), str::to_string);
                    walk(x, &format!("{prefix}[{sel}]"), out);
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(v, "", &mut out);
    out
}

/// A typed definition, addressable by [`Step`]s: fields by the names the file uses,
/// list and array elements by index, real numbers as `f64`. Whole numbers (counts,
/// grid ids), strings and choices are not numbers here: a path cannot set them.
pub trait Node {
    /// The field `key`, if this is a record that has it (and it is set).
    fn field(&mut self, _key: &str) -> Option<&mut dyn Node> {
        None
    }
    /// Element `i`, if this is a list or array that long.
    fn item(&mut self, _i: usize) -> Option<&mut dyn Node> {
        None
    }
    /// The number, if this is a real number.
    fn number(&mut self) -> Option<&mut f64> {
        None
    }
}

/// The node at `steps` under `root`.
pub fn node_at<'a>(root: &'a mut dyn Node, steps: &[Step]) -> Option<&'a mut dyn Node> {
    let mut cur = root;
    for s in steps {
        cur = match s {
            Step::Key(k) => cur.field(k)?,
            Step::Index(i) => cur.item(*i)?,
        };
    }
    Some(cur)
}

/// The real number at `steps` under `root`.
pub fn number_at<'a>(root: &'a mut dyn Node, steps: &[Step]) -> Option<&'a mut f64> {
    node_at(root, steps)?.number()
}

/// Sets the number, or the numbers of a same-shape array, at `steps` to `x`; nothing
/// is written unless the whole value fits.
pub fn set_at(root: &mut dyn Node, steps: &[Step], at: &str, x: &Value) -> Result<(), PathError> {
    fn fill(n: &mut dyn Node, x: &Value) {
        match x {
            Value::Array(a) => {
                for (i, y) in a.iter().enumerate() {
                    if let Some(c) = n.item(i) {
                        fill(c, y);
                    }
                }
            }
            _ => {
                if let (Some(slot), Some(v)) = (n.number(), x.as_f64()) {
                    *slot = v;
                }
            }
        }
    }
    let node = node_at(root, steps).ok_or_else(|| PathError::NotNumeric {
        at: at.to_string(),
        reason: "not a number of the definition".into(),
    })?;
    fn has_null(x: &Value) -> bool {
        match x {
            Value::Null => true,
            Value::Array(a) => a.iter().any(has_null),
            _ => false,
        }
    }
    if has_null(x) {
        // TOML's nan and inf arrive here as null: say what they were.
        return Err(PathError::NotNumeric {
            at: at.to_string(),
            reason: format!(
                "{x}: not a finite number (nan and inf are never a definition's value)"
            ),
        });
    }
    if !same_shape(node, x) {
        return Err(PathError::Shape {
            at: at.to_string(),
            value: x.to_string(),
            current: "value".into(),
        });
    }
    fill(node, x);
    Ok(())
}

/// Whether `x` is a number where `n` is one, or an array exactly as long and as deep
/// as `n` with numbers where it has them.
pub fn same_shape(n: &mut dyn Node, x: &Value) -> bool {
    match x {
        Value::Number(v) => v.as_f64().is_some() && n.number().is_some(),
        Value::Array(a) => {
            !a.is_empty()
                && n.item(a.len()).is_none()
                && a.iter()
                    .enumerate()
                    .all(|(i, y)| n.item(i).is_some_and(|c| same_shape(c, y)))
        }
        _ => false,
    }
}

/// (1 − w) a + w b on every real number of two serialized definitions of one shape
/// (a number equal in both stays exactly that number); everything else must be equal.
pub fn interpolate(a: &Value, b: &Value, w: f64) -> Result<Value, PathError> {
    lerp(a, b, w, "")
}

/// (1 − w) a + w b, and a itself when a = b: a property constant across two states
/// stays bit for bit constant between them.
pub fn mix(a: f64, b: f64, w: f64) -> f64 {
    if a == b {
        a
    } else {
        (1.0 - w) * a + w * b
    }
}

fn lerp(a: &Value, b: &Value, w: f64, at: &str) -> Result<Value, PathError> {
    let mismatch = |reason: String| PathError::Mismatch {
        at: if at.is_empty() {
            "(top)".into()
        } else {
            at.to_string()
        },
        reason,
    };
    Ok(match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            if x.is_f64() || y.is_f64() {
                let (p, q) = (x.as_f64().unwrap_or(0.0), y.as_f64().unwrap_or(0.0));
                Value::from(mix(p, q, w))
            } else if x == y {
                a.clone()
            } else {
                return Err(mismatch(format!("whole number {x} vs {y}")));
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                return Err(mismatch(format!("{} vs {} entries", x.len(), y.len())));
            }
            let mut out = Vec::with_capacity(x.len());
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                out.push(lerp(p, q, w, &format!("{at}[{i}]"))?);
            }
            Value::Array(out)
        }
        (Value::Object(x), Value::Object(y)) => {
            let mut out = serde_json::Map::new();
            for (k, p) in x {
                let here = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                let q = y.get(k).ok_or_else(|| PathError::Mismatch {
                    at: here.clone(),
                    reason: "only in the first".into(),
                })?;
                out.insert(k.clone(), lerp(p, q, w, &here)?);
            }
            if let Some(k) = y.keys().find(|k| !x.contains_key(*k)) {
                return Err(PathError::Mismatch {
                    at: if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    },
                    reason: "only in the second".into(),
                });
            }
            Value::Object(out)
        }
        _ if a == b => a.clone(),
        _ => return Err(mismatch(format!("{a} vs {b}"))),
    })
}

// ---- Node for the building blocks of definitions ----

impl Node for f64 {
    fn number(&mut self) -> Option<&mut f64> {
        Some(self)
    }
}

impl<T: Node> Node for Option<T> {
    fn field(&mut self, key: &str) -> Option<&mut dyn Node> {
        self.as_mut()?.field(key)
    }
    fn item(&mut self, i: usize) -> Option<&mut dyn Node> {
        self.as_mut()?.item(i)
    }
    fn number(&mut self) -> Option<&mut f64> {
        self.as_mut()?.number()
    }
}

impl<T: Node> Node for Vec<T> {
    fn item(&mut self, i: usize) -> Option<&mut dyn Node> {
        self.get_mut(i).map(|x| x as &mut dyn Node)
    }
}

impl<T: Node, const N: usize> Node for [T; N] {
    fn item(&mut self, i: usize) -> Option<&mut dyn Node> {
        self.get_mut(i).map(|x| x as &mut dyn Node)
    }
}

impl<A: Node, B: Node> Node for (A, B) {
    fn item(&mut self, i: usize) -> Option<&mut dyn Node> {
        match i {
            0 => Some(&mut self.0),
            1 => Some(&mut self.1),
            _ => None,
        }
    }
}

/// Values a path passes through or stops at but never sets.
macro_rules! opaque_nodes {
    ($($t:ty),* $(,)?) => { $(impl $crate::schema::path::Node for $t {})* };
}
opaque_nodes!(String, bool, u32, u64, usize);
pub(crate) use opaque_nodes;

/// `Node` for a record: each field by the name the file uses.
macro_rules! record_node {
    ($t:ty { $($key:literal => $field:ident),* $(,)? }) => {
        impl $crate::schema::path::Node for $t {
            fn field(&mut self, key: &str) -> Option<&mut dyn $crate::schema::path::Node> {
                match key {
                    $($key => Some(&mut self.$field),)*
                    _ => None,
                }
            }
        }
    };
}
pub(crate) use record_node;

#[cfg(test)]
mod tests {
    use super::*;

    /// TOML's nan arrives as null: refused saying what it was, the number unchanged.
    #[test]
    fn set_at_refuses_a_non_finite_value_by_name() {
        let mut x = 2.0_f64;
        let e = set_at(&mut x, &[], "base.mass_kg", &Value::Null)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("base.mass_kg") && e.contains("not a finite number"),
            "{e}"
        );
        assert_eq!(x, 2.0);
    }

    #[test]
    fn parse_reads_selectors_and_expands_the_aero_shorthand() {
        let p = Path::parse("control.loops[pitch].command_filter[1].freq_hz").unwrap();
        assert_eq!(p.segments().len(), 4);
        assert_eq!(
            p.segments()[1].selectors,
            vec![Selector::Name("pitch".into())]
        );
        assert_eq!(p.segments()[2].selectors, vec![Selector::Index(1)]);
        let a = Path::parse("aero.k_tr[2][*]").unwrap();
        assert_eq!(a.segments()[0].key, "conditions");
        assert_eq!(a.segments()[0].selectors, vec![Selector::All]);
        assert_eq!(
            a.segments()[2].selectors,
            vec![Selector::Index(2), Selector::All]
        );
        for bad in ["", "a..b", "a[1", "a[]", "a]x", ".a"] {
            assert!(Path::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn select_picks_by_index_name_axis_and_wildcard() {
        let v: Value = serde_json::json!({
            "loops": [{"axis": "pitch", "kp": 1.0}, {"axis": "yaw", "kp": 2.0}],
            "modes": [{"name": "b1", "f": [1.0, 2.0]}, {"name": "b2", "f": [3.0, 4.0]}],
            "conditions": [{"q": 1.0}, {"q": 2.0}]
        });
        let one = |p: &str| {
            let m = select(&v, &Path::parse(p).unwrap()).unwrap();
            (m.len(), m[0].value.clone(), m[0].display.clone())
        };
        assert_eq!(one("loops[yaw].kp").1, serde_json::json!(2.0));
        assert_eq!(one("modes[b2].f[0]").1, serde_json::json!(3.0));
        let all = select(&v, &Path::parse("modes[*].f").unwrap()).unwrap();
        assert_eq!(all.len(), 2);
        assert_eq!(all[1].display, "modes[b2].f");
        assert_eq!(all[1].picked, vec!["b2".to_string()]);
        let conds = select(&v, &Path::parse("conditions[*].q").unwrap()).unwrap();
        assert!(conds
            .iter()
            .all(|m| m.display == "conditions[*].q" && m.picked.is_empty()));
        let e = select(&v, &Path::parse("loops[roll].kp").unwrap()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "no element named 'roll' in 'loops' (names: pitch, yaw)"
        );
        assert!(matches!(
            select(&v, &Path::parse("modes[5]").unwrap()),
            Err(PathError::OutOfRange {
                index: 5,
                len: 2,
                ..
            })
        ));
    }

    #[test]
    fn interpolate_blends_numbers_and_keeps_equal_ones_exact() {
        let a = serde_json::json!({"x": 0.1, "v": [1.0, 3.0], "s": "n", "k": 2});
        let b = serde_json::json!({"x": 0.1, "v": [2.0, 5.0], "s": "n", "k": 2});
        let m = interpolate(&a, &b, 0.25).unwrap();
        assert_eq!(
            m,
            serde_json::json!({"x": 0.1, "v": [1.25, 3.5], "s": "n", "k": 2})
        );
        let c = serde_json::json!({"x": 0.1, "v": [2.0], "s": "n", "k": 2});
        assert!(interpolate(&a, &c, 0.5).is_err());
    }
}
