//! A table of bad models: each row names the line, column, key path and a substring of the
//! first error (in file order). Plus: several errors at once, the alias bomb, and a proptest
//! that no input makes the loader panic.
#![allow(clippy::unwrap_used)]

use gearforge_core::model::{ModelErrors, load_str};
use proptest::prelude::*;

#[path = "model_bad/rows.rs"]
mod rows;
#[path = "model_bad/table.rs"]
mod table;

use table::*;

/// Every row of the table.
fn rows() -> Vec<Row> {
    let mut v = rows::rows_a();
    v.extend(rows::rows_b());
    v
}

fn first_error(yaml: &str) -> ModelErrors {
    match load_str(yaml, "bad.yaml") {
        Ok(_) => panic!("loaded but should not:\n{yaml}"),
        Err(e) => e,
    }
}

#[test]
fn bases_are_valid() {
    for base in [NF, TRAIN, EQ] {
        load_str(base, "base.yaml").unwrap_or_else(|e| panic!("{e}\n{base}"));
    }
}

#[test]
fn bad_model_table() {
    let rows = rows();
    assert!(rows.len() >= 35);
    let mut failures = Vec::new();
    for r in &rows {
        let errs = first_error(&r.yaml);
        let e = &errs.errors[0];
        let column = column_of(&r.yaml, r.line, r.marker) + r.offset;
        let ok = e.file == "bad.yaml"
            && (e.loc.line, e.loc.column) == (r.line, column)
            && e.key == r.key
            && e.message.contains(r.message)
            && !e.message.contains('\n')
            && e.message.chars().next().is_some_and(|c| !c.is_uppercase());
        if !ok {
            failures.push(format!(
                "{}: expected {}:{} `{}` ~ `{}`\n   got {}",
                r.what, r.line, column, r.key, r.message, errs
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn display_is_file_line_col_key_message() {
    let errs = first_error(&edit(NF, "[a]", "[b]"));
    assert_eq!(
        errs.to_string(),
        "bad.yaml:5:36: normal_form.theta_f[0]: unknown symbol `b` in `b`; only declared \
         parameters may appear here (`a`)"
    );
}

#[test]
fn all_independent_errors_are_reported() {
    let yaml = edit(
        &edit(&edit(TRAIN, "name: m", "name: M"), "to: w2", "to: w3"),
        "bound: 0.1",
        "bound: -1",
    );
    let errs = first_error(&yaml);
    let got: Vec<(u32, &str)> = errs.iter().map(|e| (e.loc.line, e.key.as_str())).collect();
    assert_eq!(
        got,
        [
            (1, "name"),
            (12, "train.couplings[0].to"),
            (15, "disturbance.bound")
        ],
        "{errs}"
    );
    assert_eq!(errs.to_string().lines().count(), 3);
}

#[test]
fn alias_bomb_is_refused_quickly() {
    // The classic "billion laughs": 9 levels of 9 aliases (9^9 nodes when expanded).
    let mut yaml = String::from(
        "name: m\ndescription: d\nbomb:\n  a0: &a0 [\"lol\", \"lol\", \"lol\", \"lol\", \"lol\", \"lol\", \"lol\", \"lol\", \"lol\"]\n",
    );
    for i in 1..10 {
        let p = i - 1;
        yaml.push_str(&format!(
            "  a{i}: &a{i} [*a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}, *a{p}]\n"
        ));
    }
    let start = std::time::Instant::now();
    let errs = first_error(&yaml);
    assert!(start.elapsed().as_secs() < 2, "took {:?}", start.elapsed());
    assert_eq!(errs.len(), 1, "{errs}");

    // A wide bomb in a place the loader really expands (a gain matrix): 500 aliases of a
    // 100-number row. Refused by the alias-replay budget, with a location.
    let row = vec!["1"; 100].join(", ");
    let aliases = vec!["*r"; 500].join(", ");
    let yaml = edit(
        NF,
        "adaptation: { gain: 1 }",
        &format!("adaptation: {{ gain: [&r [{row}], {aliases}] }}"),
    );
    let start = std::time::Instant::now();
    let errs = first_error(&yaml);
    assert!(start.elapsed().as_secs() < 2, "took {:?}", start.elapsed());
    assert_eq!(errs.len(), 1, "{errs}");
    let e = &errs.errors[0];
    assert_eq!(e.loc.line, 7, "{errs}");
    assert!(
        e.message.contains("alias") || e.message.contains("budget"),
        "{errs}"
    );
    eprintln!("{errs}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_text_never_panics(s in "\\PC*") {
        let _ = load_str(&s, "fuzz.yaml");
    }

    #[test]
    fn arbitrary_bytes_never_panic(b in proptest::collection::vec(any::<u8>(), 0..400)) {
        let s = String::from_utf8_lossy(&b);
        let _ = load_str(&s, "fuzz.yaml");
    }

    #[test]
    fn mutated_models_never_panic(cut in 0usize..400, ins in "[ -~\\n]{0,8}") {
        let base = TRAIN;
        let mut at = cut.min(base.len());
        while !base.is_char_boundary(at) { at -= 1; }
        let s = format!("{}{}{}", &base[..at], ins, &base[at..]);
        let _ = load_str(&s, "fuzz.yaml");
    }
}
