//! The identifier rules of `model::names` at load: a model name that generated code cannot use
//! as its symbol prefix (a name the generated code itself uses, a C or a Rust keyword, a name
//! that is too long) is refused with its location, key `name` and the rule's message.
#![allow(clippy::unwrap_used)]

use gearforge_core::model::{
    C_KEYWORDS, MAX_NAME_LEN, RESERVED_PREFIXES, RUST_KEYWORDS, load_str, prefix_problem,
    symbol_problem,
};

/// A valid first-order model with the name `{name}` at line 2, column 7.
fn model(name: &str) -> String {
    format!(
        "# a model whose name is under test\n\
         name: {name}\n\
         description: d\n\
         parameters:\n  a: {{ nominal: 1, range: [0, 2] }}\n\
         normal_form: {{ order: 1, theta_f: [a], theta_g: 1 }}\n\
         disturbance: {{ bound: 0.1 }}\n\
         controller: {{ surface: {{ coefficients: [] }}, switching: {{ gain: 1 }}, \
         adaptation: {{ gain: 1 }}, sample_time: 0.001 }}\n"
    )
}

#[test]
fn bad_model_names_are_refused_at_load() {
    let too_long = "a".repeat(MAX_NAME_LEN + 1);
    // (name as written, name, substring of the message)
    let table: [(&str, &str, &str); 8] = [
        (
            "core",
            "core",
            "`core` is reserved: generated code uses the name `core`",
        ),
        (
            "std",
            "std",
            "`std` is reserved: generated code uses the name `std`",
        ),
        ("\"std\"", "std", "`std` is reserved"),
        (
            "int",
            "int",
            "`int` is a C keyword and cannot name anything",
        ),
        ("register", "register", "`register` is a C keyword"),
        (
            "match",
            "match",
            "`match` is a Rust keyword and cannot name anything",
        ),
        ("while", "while", "`while` is a C and a Rust keyword"),
        (&too_long, &too_long, "is too long (65 characters)"),
    ];
    for (written, name, message) in table {
        let yaml = model(written);
        let errs = load_str(&yaml, "names.yaml").expect_err(name);
        assert_eq!(errs.len(), 1, "{name}: {errs}");
        let e = &errs.errors[0];
        assert_eq!(
            (e.file.as_str(), e.loc.line, e.loc.column, e.key.as_str()),
            ("names.yaml", 2, 7, "name"),
            "{name}: {errs}"
        );
        assert!(e.message.contains(message), "{name}: {errs}");
        // The loader's message is the rule's, the one code generation reports too.
        assert_eq!(Some(e.message.clone()), prefix_problem(name), "{name}");
        assert!(
            errs.to_string()
                .starts_with(&format!("names.yaml:2:7: name: `{name}` ")),
            "{errs}"
        );
    }
}

#[test]
fn every_keyword_and_reserved_name_is_refused() {
    for name in C_KEYWORDS
        .iter()
        .chain(RUST_KEYWORDS)
        .chain(RESERVED_PREFIXES)
    {
        assert!(prefix_problem(name).is_some(), "{name}");
        // Names that are no valid model name anyway (`_Bool`, `Self`) are refused too.
        assert!(load_str(&model(name), "names.yaml").is_err(), "{name}");
    }
    for name in C_KEYWORDS.iter().chain(RUST_KEYWORDS) {
        assert!(symbol_problem(name).is_some(), "{name}");
    }
}

#[test]
fn names_near_the_rules_load() {
    let longest = "a".repeat(MAX_NAME_LEN);
    for name in [
        "core1",
        "stdlib",
        "my_core",
        "integer",
        "matches",
        longest.as_str(),
    ] {
        let m = load_str(&model(name), "names.yaml").unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(m.name.value, name);
    }
    // `core` and `std` are reserved as symbol prefixes only: a parameter may be called `std`.
    let yaml = model("m").replace("a: {", "std: {").replace("[a]", "[std]");
    load_str(&yaml, "names.yaml").unwrap_or_else(|e| panic!("{e}"));
}
