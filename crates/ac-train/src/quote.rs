//! Values from an input file as error messages quote them: a corrupted or hostile file
//! may hold a key or string of megabytes, and a message that repeats it whole buries
//! the part a reader needs.

/// At most this many characters of one quoted value.
pub const MAX_QUOTED_CHARS: usize = 80;

/// `s` Debug-quoted, cut to [`MAX_QUOTED_CHARS`] characters (then `...`).
pub fn quoted(s: &str) -> String {
    match s.char_indices().nth(MAX_QUOTED_CHARS) {
        None => format!("{s:?}"),
        Some((end, _)) => format!("{:?}...", &s[..end]),
    }
}

/// A parser's message with every value it quotes (serde's `` `key` `` and `"string"`)
/// cut to [`MAX_QUOTED_CHARS`] characters.
pub fn cut_quoted(message: &str) -> String {
    let mut out = String::with_capacity(message.len().min(1024));
    let mut open: Option<char> = None;
    let mut inside = 0usize;
    let mut chars = message.chars().peekable();
    while let Some(c) = chars.next() {
        match open {
            None => {
                if c == '`' || c == '"' {
                    open = Some(c);
                    inside = 0;
                }
                out.push(c);
            }
            Some(q) if c == q => {
                open = None;
                out.push(c);
            }
            Some(_) => {
                if c == '\\' {
                    // An escaped quote does not close the value.
                    if let Some(next) = chars.next() {
                        if inside < MAX_QUOTED_CHARS {
                            out.push(c);
                            out.push(next);
                        }
                        inside += 1;
                    }
                    continue;
                }
                if inside < MAX_QUOTED_CHARS {
                    out.push(c);
                } else if inside == MAX_QUOTED_CHARS {
                    out.push_str("...");
                }
                inside += 1;
            }
        }
    }
    out
}

/// A TOML parser's error as `line L, column C: message`, without the echo of the line
/// that its `Display` gives (a line may be megabytes long).
pub fn toml_error(text: &str, e: &toml::de::Error) -> String {
    let message = cut_quoted(e.message().trim_end());
    match e.span().and_then(|span| text.get(..span.start)) {
        Some(before) => {
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            format!("line {line}, column {column}: {message}")
        }
        None => message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn short_values_are_kept_long_ones_cut() {
        assert_eq!(quoted("sgd"), "\"sgd\"");
        let long = "x".repeat(1000);
        let q = quoted(&long);
        assert_eq!(q, format!("\"{}\"...", "x".repeat(80)));
        assert_eq!(
            cut_quoted("unknown field `cycels`, expected `cycles`"),
            "unknown field `cycels`, expected `cycles`"
        );
        let m = cut_quoted(&format!("unknown field `{long}`, expected one of `cycles`"));
        assert_eq!(
            m,
            format!(
                "unknown field `{}...`, expected one of `cycles`",
                "x".repeat(80)
            )
        );
        let m = cut_quoted(&format!(
            "invalid value: string \"{long}\\\"{long}\" at line 1"
        ));
        assert!(m.ends_with("...\" at line 1"), "{m}");
        assert!(m.len() < 120, "{m}");
    }

    proptest! {
        #[test]
        fn no_quoted_run_outlasts_the_cut(s in "\\PC{0,400}") {
            let q = quoted(&s);
            // Debug escapes take at most 10 characters per character.
            prop_assert!(q.chars().count() <= 10 * MAX_QUOTED_CHARS + 5);
            let m = cut_quoted(&s);
            // Never longer than the message, but for the added ellipses.
            prop_assert!(m.chars().count() <= s.chars().count() + 3 * (s.matches(['`', '"']).count() + 1));
            // Text outside quotes is kept as it is.
            if !s.contains(['`', '"']) {
                prop_assert_eq!(&m, &s);
            }
        }
    }
}
