//! Action labels: which frames of a sequence are which action, and the checks that decide whether
//! a label can be trusted.
//!
//! The layout is UTKinect-Action3D's `actionLabel.txt`: a sequence name on a line of its own, then
//! one `action: first last` line per action (frame numbers, inclusive):
//!
//! ```text
//! s01_e01
//! walk: 252 390
//! push: 1686 1748
//! ```

/// One labelled action.
#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    /// Action name.
    pub action: String,
    /// First frame number.
    pub from: f64,
    /// Last frame number.
    pub to: f64,
    /// Line in the label file.
    pub line: usize,
}

/// A sequence's labels.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// Sequence name (e.g. `s01_e01`).
    pub name: String,
    /// Its actions in file order.
    pub labels: Vec<Label>,
}

/// Parse a label file; errors name line and column.
pub fn parse(text: &str, path: &str) -> Result<Vec<Sequence>, super::ImportError> {
    let at = |line: usize, column: usize, message: String| super::ImportError {
        path: path.to_string(),
        line,
        column,
        message,
    };
    let mut out: Vec<Sequence> = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        match l.split_once(':') {
            None => {
                if l.split_whitespace().count() != 1 {
                    return Err(at(
                        i + 1,
                        1,
                        format!(
                            "'{}': expected a sequence name or 'action: first last'",
                            crate::text::excerpt(l)
                        ),
                    ));
                }
                out.push(Sequence {
                    name: l.to_string(),
                    labels: Vec::new(),
                });
            }
            Some((action, span)) => {
                let Some(seq) = out.last_mut() else {
                    return Err(at(i + 1, 1, "a label before any sequence name".into()));
                };
                let nums: Vec<&str> = span.split_whitespace().collect();
                if nums.len() != 2 {
                    return Err(at(
                        i + 1,
                        action.len() + 2,
                        format!("'{}': expected two frame numbers", span.trim()),
                    ));
                }
                let mut v = [0.0; 2];
                for (k, n) in nums.iter().enumerate() {
                    v[k] = n
                        .parse::<f64>()
                        .ok()
                        // NaN: the action was not labelled (reported by `problems`)
                        .filter(|x| x.is_nan() || (x.is_finite() && x.abs() <= 1e9))
                        .ok_or_else(|| {
                            at(
                                i + 1,
                                action.len() + 2,
                                format!("'{n}' is not a frame number"),
                            )
                        })?;
                }
                seq.labels.push(Label {
                    action: action.trim().to_string(),
                    from: v[0],
                    to: v[1],
                    line: i + 1,
                });
            }
        }
    }
    if out.is_empty() {
        return Err(at(0, 0, "no sequence in the label file".into()));
    }
    Ok(out)
}

/// A label is suspect when it lasts this many times its action's median over the file.
pub const LONG_FACTOR: f64 = 3.0;

/// Why a label of `seq` cannot be trusted (empty: it can): it ends before it starts, it overlaps
/// another action of the same sequence, or it lasts more than [`LONG_FACTOR`] times the median of
/// its action over `all` (`seconds` converts a frame-number span to seconds, for the message).
pub fn problems(
    label: &Label,
    seq: &Sequence,
    all: &[Sequence],
    seconds: impl Fn(f64) -> f64,
) -> Vec<String> {
    let mut why = Vec::new();
    if label.from.is_nan() || label.to.is_nan() {
        why.push("not labelled (NaN in the label file)".into());
        return why;
    }
    if label.to <= label.from {
        why.push(format!(
            "ends (frame {}) before it starts (frame {})",
            label.to, label.from
        ));
    }
    for other in &seq.labels {
        if other.line != label.line && other.from < label.to && label.from < other.to {
            why.push(format!(
                "overlaps '{}' (frames {}-{}, line {})",
                other.action, other.from, other.to, other.line
            ));
        }
    }
    let mut spans: Vec<f64> = all
        .iter()
        .flat_map(|s| &s.labels)
        .filter(|l| l.action == label.action && l.to > l.from)
        .map(|l| l.to - l.from)
        .collect();
    if spans.len() >= 3 {
        spans.sort_by(f64::total_cmp);
        let median = spans[spans.len() / 2];
        let span = label.to - label.from;
        if span > LONG_FACTOR * median {
            why.push(format!(
                "lasts {:.1} s, {:.1}x the median '{}' ({:.1} s)",
                seconds(span),
                span / median,
                label.action,
                seconds(median)
            ));
        }
    }
    why
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = "s01_e01\nwalk: 10 100\npush: 200 260\npull: 250 300\ns02_e01\npush: 50 110\n\
                        s03_e01\npush: 40 600\npull: 700 750\ns04_e01\npush: 20 70\ncarry: NaN NaN\n";

    #[test]
    fn when_labels_are_read_expect_sequences_and_the_untrustworthy_ones_named() {
        let all = parse(FILE, "l.txt").expect("parse");
        assert_eq!(all.len(), 4);
        let s1 = &all[0];
        assert_eq!(s1.labels[1].action, "push");
        assert_eq!((s1.labels[1].from, s1.labels[1].to), (200.0, 260.0));
        let fps = |f: f64| f / 30.0;
        let p = problems(&s1.labels[1], s1, &all, fps);
        assert!(p.len() == 1 && p[0].contains("overlaps 'pull'"), "{p:?}");
        let s3 = &all[2];
        let p = problems(&s3.labels[0], s3, &all, fps);
        assert!(p.len() == 1 && p[0].contains("18.7 s"), "{p:?}");
        assert!(problems(&all[1].labels[0], &all[1], &all, fps).is_empty());
        let p = problems(&all[3].labels[1], &all[3], &all, fps);
        assert!(p.len() == 1 && p[0].contains("not labelled"), "{p:?}");
    }

    #[test]
    fn when_labels_are_malformed_expect_line_and_column() {
        let e = parse("walk: 1 2\n", "l.txt")
            .expect_err("no sequence")
            .to_string();
        assert!(e.starts_with("l.txt:1:1:"), "{e}");
        let e = parse("s1\nwalk: 1 x\n", "l.txt")
            .expect_err("bad")
            .to_string();
        assert!(e.starts_with("l.txt:2:6:") && e.contains("'x'"), "{e}");
        let e = parse("s1\nwalk: 1\n", "l.txt")
            .expect_err("bad")
            .to_string();
        assert!(e.contains("two frame numbers"), "{e}");
    }
}
