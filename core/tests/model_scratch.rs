#![allow(clippy::unwrap_used, dead_code)]
use serde::Deserialize;
use serde_saphyr::Spanned;
use std::collections::BTreeMap;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct A { x: Spanned<f64>, s: Spanned<String>, b: Option<Spanned<B>>, m: Option<BTreeMap<String, Spanned<f64>>> }
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct B { k: Spanned<String>, v: Option<Vec<Spanned<f64>>> }

fn show(y: &str) {
    match serde_saphyr::from_str::<A>(y) {
        Ok(a) => println!("OK {a:?}"),
        Err(e) => {
            let l = e.location();
            println!("ERR loc={:?} display=<<{}>>", l.map(|l| (l.line(), l.column())), e);
            let r = e.render_with_options(serde_saphyr::render_options!{ snippets: serde_saphyr::SnippetMode::Off });
            println!("  off=<<{r}>>");
        }
    }
}

#[test]
fn scratch() {
    show("x: 5\ns: 0.002\n");
    show("x: 5\ns: \"abc\"\nb: {k: 'q', v: [1, 2.5]}\n");
    show("x: 5\ns: abc\nb:\n  k: q\n  zz: 1\n");
    show("x: 5\ns: abc\nb:\n  v: [1]\n");
    show("x: 5\nx: 6\ns: abc\n");
    show("x: .nan\ns: abc\n");
    show("x: [1\ns: abc\n");
    show("x: 1\ns: abc\nm: {a: 1, a: 2}\n");
    show("x: 1\ns: null\n");
    show("x: 1\ns: [a]\n");
    let y = "x: 5\ns:   \"abc\"\n";
    let a: A = serde_saphyr::from_str(y).unwrap();
    println!("span {:?} {:?}", a.s.referenced.span().byte_offset(), a.s.referenced.column());
}
