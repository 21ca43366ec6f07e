//! Identifier rules: names reach generated C and Rust code, so they must be valid, non-keyword
//! identifiers in both languages.

use crate::expr::FUNCTIONS;

/// C keywords: C99 and C11 (including the `_Xxx` ones), plus the C23 spellings (`bool`,
/// `true`, `alignas` ...) that a C23 compiler also treats as keywords.
pub const C_KEYWORDS: &[&str] = &[
    "auto",
    "break",
    "case",
    "char",
    "const",
    "continue",
    "default",
    "do",
    "double",
    "else",
    "enum",
    "extern",
    "float",
    "for",
    "goto",
    "if",
    "inline",
    "int",
    "long",
    "register",
    "restrict",
    "return",
    "short",
    "signed",
    "sizeof",
    "static",
    "struct",
    "switch",
    "typedef",
    "union",
    "unsigned",
    "void",
    "volatile",
    "while",
    "_Bool",
    "_Complex",
    "_Imaginary",
    "_Alignas",
    "_Alignof",
    "_Atomic",
    "_Generic",
    "_Noreturn",
    "_Static_assert",
    "_Thread_local",
    "alignas",
    "alignof",
    "bool",
    "constexpr",
    "false",
    "nullptr",
    "static_assert",
    "thread_local",
    "true",
    "typeof",
    "typeof_unqual",
];

/// Rust 2024 keywords: strict, reserved and weak ones.
pub const RUST_KEYWORDS: &[&str] = &[
    "as",
    "async",
    "await",
    "break",
    "const",
    "continue",
    "crate",
    "dyn",
    "else",
    "enum",
    "extern",
    "false",
    "fn",
    "for",
    "gen",
    "if",
    "impl",
    "in",
    "let",
    "loop",
    "match",
    "mod",
    "move",
    "mut",
    "pub",
    "ref",
    "return",
    "self",
    "Self",
    "static",
    "struct",
    "super",
    "trait",
    "true",
    "type",
    "unsafe",
    "use",
    "where",
    "while",
    "abstract",
    "become",
    "box",
    "do",
    "final",
    "macro",
    "override",
    "priv",
    "try",
    "typeof",
    "unsized",
    "virtual",
    "yield",
    "macro_rules",
    "raw",
    "safe",
    "union",
];

/// Names the generated code itself uses, so that no symbol prefix may be one of them: the Rust
/// crates `core` and `std`, which generated Rust code names in paths.
pub const RESERVED_PREFIXES: &[&str] = &["core", "std"];

/// The longest name (in characters) that may reach generated code.
pub const MAX_NAME_LEN: usize = 64;

/// Whether `name` is a C or a Rust keyword.
pub fn is_keyword(name: &str) -> bool {
    C_KEYWORDS.contains(&name) || RUST_KEYWORDS.contains(&name)
}

/// `[a-z][a-z0-9_]*`.
pub(crate) fn is_lower_ident(name: &str) -> bool {
    let mut chars = name.chars();
    chars.next().is_some_and(|c| c.is_ascii_lowercase())
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
}

/// `[A-Za-z][A-Za-z0-9_]*`.
pub(crate) fn is_ident(name: &str) -> bool {
    let mut chars = name.chars();
    chars.next().is_some_and(|c| c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Why `name` cannot be the symbol prefix of generated code (the model name), if it cannot:
/// it must match `[a-z][a-z0-9_]*`, have at most [`MAX_NAME_LEN`] characters, and be neither a
/// C or Rust keyword nor one of [`RESERVED_PREFIXES`].
///
/// ```
/// use gearforge_core::model::prefix_problem;
/// assert_eq!(prefix_problem("two_wheel"), None);
/// assert!(prefix_problem("Two").is_some());
/// assert!(prefix_problem("int").is_some());
/// assert!(prefix_problem("std").is_some());
/// ```
pub fn prefix_problem(name: &str) -> Option<String> {
    if !is_lower_ident(name) {
        return Some(format!(
            "`{name}` is not a valid model name; use lower-case letters, digits and `_`, \
             starting with a letter (`[a-z][a-z0-9_]*`), e.g. `two_wheel`"
        ));
    }
    length_problem(name)
        .or_else(|| keyword_problem(name))
        .or_else(|| {
            RESERVED_PREFIXES.contains(&name).then(|| {
                format!(
                    "`{name}` is reserved: generated code uses the name `{name}` itself; choose \
                     another name"
                )
            })
        })
}

/// Why `name` cannot name something in generated code (a parameter, an estimate ...), if it
/// cannot: it must match `[A-Za-z][A-Za-z0-9_]*`, have at most [`MAX_NAME_LEN`] characters and
/// not be a C or Rust keyword.
///
/// ```
/// use gearforge_core::model::symbol_problem;
/// assert_eq!(symbol_problem("J1"), None);
/// assert!(symbol_problem("x */").is_some());
/// assert!(symbol_problem("fn").is_some());
/// ```
pub fn symbol_problem(name: &str) -> Option<String> {
    if !is_ident(name) {
        return Some(format!(
            "`{name}` is not a valid name; use letters, digits and `_`, starting with a letter \
             (`[A-Za-z][A-Za-z0-9_]*`), e.g. `J1` or `delta`"
        ));
    }
    length_problem(name).or_else(|| keyword_problem(name))
}

/// Why `name` is not a valid parameter, body or coordinate name, if it is not: a valid symbol
/// ([`symbol_problem`]) other than the reserved `t` (time) and `u` (the input torque) and the
/// functions of expressions (`sin`, `exp` ...: `exp` alone would not parse, and `exp(x)` is
/// the function).
pub(crate) fn symbol_name_problem(name: &str) -> Option<String> {
    if name == "t" || name == "u" {
        return Some(format!(
            "`{name}` is reserved (`t` is time, `u` the input torque); choose another name"
        ));
    }
    if FUNCTIONS.contains(&name) {
        return Some(format!(
            "`{name}` is a function of expressions (`{name}(x)`), so it cannot name a symbol in \
             them; choose another name"
        ));
    }
    symbol_problem(name)
}

pub(crate) fn length_problem(name: &str) -> Option<String> {
    let n = name.chars().count();
    (n > MAX_NAME_LEN).then(|| {
        format!(
            "`{name}` is too long ({n} characters); a name in generated code has at most \
             {MAX_NAME_LEN} characters"
        )
    })
}

fn keyword_problem(name: &str) -> Option<String> {
    let lang = match (C_KEYWORDS.contains(&name), RUST_KEYWORDS.contains(&name)) {
        (true, true) => "a C and a Rust keyword",
        (true, false) => "a C keyword",
        (false, true) => "a Rust keyword",
        (false, false) => return None,
    };
    Some(format!(
        "`{name}` is {lang} and cannot name anything in generated code; choose another name"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identifier_table() {
        let (long, too_long) = ("a".repeat(MAX_NAME_LEN), "a".repeat(MAX_NAME_LEN + 1));
        let table = [
            ("two_wheel", true, true),
            ("J1", false, true),
            ("1a", false, false),
            ("a-b", false, false),
            ("", false, false),
            ("_x", false, false),
            ("int", false, false),
            ("fn", false, false),
            ("Self", false, false),
            ("t", true, false),
            ("exp", true, false),
            ("sqrt", true, false),
            ("core", false, true),
            ("std", false, true),
            (long.as_str(), true, true),
            (too_long.as_str(), false, false),
        ];
        for (name, model_ok, symbol_ok) in table {
            assert_eq!(prefix_problem(name).is_none(), model_ok, "{name}");
            assert_eq!(symbol_name_problem(name).is_none(), symbol_ok, "{name}");
        }
    }
}
