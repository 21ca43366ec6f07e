//! Procedural macros for gearforge: [`controller!`], a thin shim over
//! `gearforge_codegen::macro_support::expand` (which does everything but the token plumbing and
//! is unit-tested without a compiler in the loop).

use proc_macro::TokenStream;
use proc_macro2::{TokenStream as TokenStream2, TokenTree};
use quote::quote;
use std::path::Path;
use std::str::FromStr;
use syn::parse::{Parse, ParseStream};
use syn::{Attribute, Ident, LitStr, Token, Visibility};

use gearforge_codegen::macro_support::{self, MacroOptions};

/// A specialised adaptive sliding-mode controller from a YAML model, at compile time.
///
/// The expansion is the Rust module that `gearforge generate --lang rust <model>` writes, token
/// for token (one template, `templates/rust/controller.rs`, behind both): the constants
/// `ORDER`, `ESTIMATES`, `ESTIMATE_NAMES`, `SAMPLE_TIME`, `FAULT_*` and the struct
/// `<CamelModelName>Controller` with `new`, `reset`, `step(&w, &x) -> u`, `estimates`,
/// `faults` and `surface`. It is `#![no_std]`-compatible.
///
/// Two forms:
///
/// ```text
/// controller!("models/two_wheel.yaml");                    // the items, at the call site
/// controller!(pub mod two_wheel = "models/two_wheel.yaml"); // wrapped in `pub mod two_wheel`
/// controller!(
///     /// The drive controller.
///     pub(crate) mod drive = "models/two_wheel.yaml",
///     precision = f32,
/// );
/// ```
///
/// - The path is a string literal, resolved against `CARGO_MANIFEST_DIR` of the crate that uses
///   the macro (an absolute path is used as it is). The expansion holds
///   `const _: &[u8] = include_bytes!("<absolute path>");`, so editing the YAML rebuilds.
/// - In the module form, outer attributes (doc comments included) and a visibility go before
///   `mod`; the module's items are `pub` as in the generated file.
/// - Options after the path: `precision = f32` or `precision = f64` (the default). Any other
///   option, a value other than `f32`/`f64`, or an option given twice is a compile error.
/// - A missing file, a YAML or validation error, a failed derivation or a failed design is a
///   compile error on the path literal, one per problem, with the text the CLI prints:
///   `models/x.yaml:34:24: controller.switching.gain: beta = ... must exceed ...`.
///
/// ```
/// // In this doctest CARGO_MANIFEST_DIR is gearforge's macros/ folder.
/// gearforge_macros::controller!(mod vcm = "../models/vcm2012.yaml", precision = f32);
///
/// let mut c = vcm::Vcm2012Controller::new();
/// let u: f32 = c.step(&[0.0; vcm::ORDER + 1], &[0.1; vcm::ORDER]);
/// assert!(u.is_finite() && c.faults() == 0);
/// assert_eq!(vcm::ESTIMATES, 4);
/// ```
#[proc_macro]
pub fn controller(input: TokenStream) -> TokenStream {
    // The override is for gearforge's own compile-fail tests only: trybuild builds each case in
    // a crate of its own under target/, whose CARGO_MANIFEST_DIR holds no models.
    let dir =
        std::env::var_os(MANIFEST_DIR_OVERRIDE).or_else(|| std::env::var_os("CARGO_MANIFEST_DIR"));
    expand_tokens(input.into(), dir.as_deref().map(Path::new)).into()
}

/// Read instead of `CARGO_MANIFEST_DIR` when set (by gearforge's trybuild tests; not for users).
const MANIFEST_DIR_OVERRIDE: &str = "GEARFORGE_MACRO_MANIFEST_DIR";

/// `controller!`'s input: `[#[attr]* VIS mod NAME =] "path" (, key = value)* [,]`.
struct Input {
    module: Option<(Vec<Attribute>, Visibility, Ident)>,
    path: LitStr,
    options: Vec<(Ident, TokenTree)>,
}

impl Parse for Input {
    fn parse(input: ParseStream) -> syn::Result<Self> {
        let module = if input.peek(LitStr) {
            None
        } else {
            let attrs = input.call(Attribute::parse_outer)?;
            let vis: Visibility = input.parse()?;
            if !input.peek(Token![mod]) {
                return Err(input.error(
                    "expected `\"model.yaml\"` or `mod <name> = \"model.yaml\"` \
                     (optionally with a visibility, e.g. `pub mod <name> = ...`)",
                ));
            }
            input.parse::<Token![mod]>()?;
            let name: Ident = input.parse()?;
            input.parse::<Token![=]>()?;
            Some((attrs, vis, name))
        };
        let path: LitStr = input.parse()?;
        let mut options = Vec::new();
        while !input.is_empty() {
            input.parse::<Token![,]>()?;
            if input.is_empty() {
                break;
            }
            let key: Ident = input.parse()?;
            input.parse::<Token![=]>()?;
            let value: TokenTree = input.parse()?;
            options.push((key, value));
        }
        Ok(Input {
            module,
            path,
            options,
        })
    }
}

/// The whole expansion, with errors as `compile_error!` tokens (testable with proc-macro2).
fn expand_tokens(input: TokenStream2, manifest_dir: Option<&Path>) -> TokenStream2 {
    match try_expand(input, manifest_dir) {
        Ok(t) => t,
        Err(e) => e.to_compile_error(),
    }
}

fn try_expand(input: TokenStream2, manifest_dir: Option<&Path>) -> syn::Result<TokenStream2> {
    let input: Input = syn::parse2(input)?;
    let mut options = MacroOptions::default();
    for (key, value) in &input.options {
        options
            .set(&key.to_string(), &value.to_string())
            .map_err(|m| {
                let at = if key == "precision" && !m.contains("twice") {
                    value.span()
                } else {
                    key.span()
                };
                syn::Error::new(at, m)
            })?;
    }
    let lit = &input.path;
    let Some(dir) = manifest_dir else {
        return Err(syn::Error::new(
            lit.span(),
            "CARGO_MANIFEST_DIR is not set: `controller!` resolves the model path against it \
             (build with cargo)",
        ));
    };
    let expansion = macro_support::expand(&lit.value(), dir, &options).map_err(|e| {
        let mut errors = e
            .messages()
            .into_iter()
            .map(|m| syn::Error::new(lit.span(), m));
        let first = errors
            .next()
            .unwrap_or_else(|| syn::Error::new(lit.span(), &e.stage));
        errors.fold(first, |mut acc, x| {
            acc.combine(x);
            acc
        })
    })?;
    let items = TokenStream2::from_str(&expansion.source).map_err(|e| {
        syn::Error::new(
            lit.span(),
            format!("internal error: the generated module does not tokenize: {e}"),
        )
    })?;
    Ok(match input.module {
        None => items,
        Some((attrs, vis, name)) => quote! {
            #(#attrs)*
            #vis mod #name {
                #items
            }
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    fn expand(input: &str) -> String {
        let t = TokenStream2::from_str(input).expect("input tokenizes");
        expand_tokens(t, Some(&root())).to_string()
    }

    #[test]
    fn forms_and_errors_table() {
        // (input, expected substring of the expansion)
        let rows: &[(&str, &str)] = &[
            (
                r#""models/two_wheel.yaml""#,
                "pub struct TwoWheelController",
            ),
            (
                r#"pub mod tw = "models/two_wheel.yaml", precision = f32,"#,
                "pub mod tw {",
            ),
            (
                r#"/// Docs.
                #[allow(dead_code)] pub(crate) mod tw = "models/two_wheel.yaml""#,
                "# [allow (dead_code)] pub (crate) mod tw {",
            ),
            (
                r#""models/two_wheel.yaml", precision = f32"#,
                "rho : [f32 ; 1]",
            ),
            (
                r#""models/two_wheel.yaml", precison = f32"#,
                "compile_error ! { \"unknown option `precison`;",
            ),
            (
                r#""models/two_wheel.yaml", precision = f16"#,
                "\"`precision` must be `f32` or `f64`, not `f16`\"",
            ),
            (
                r#""models/two_wheel.yaml", precision = f32, precision = f64"#,
                "option `precision` is given twice",
            ),
            (
                r#""models/none.yaml""#,
                "compile_error ! { \"models/none.yaml: cannot read the model file",
            ),
            (r#"pub two_wheel = "models/two_wheel.yaml""#, "expected `"),
            (r#"mod tw "models/two_wheel.yaml""#, "expected `=`"),
        ];
        for (input, want) in rows {
            let got = expand(input);
            assert!(
                got.contains(want),
                "{input}:\n{}",
                &got[..got.len().min(400)]
            );
        }
    }

    #[test]
    fn the_items_are_the_library_expansion() {
        let lib = macro_support::expand("models/two_wheel.yaml", &root(), &MacroOptions::default())
            .expect("expands");
        let want = TokenStream2::from_str(&lib.source)
            .expect("tokenizes")
            .to_string();
        assert_eq!(expand(r#""models/two_wheel.yaml""#), want);
        assert!(want.starts_with("const _ : & [u8] = include_bytes ! (\""));
    }

    #[test]
    fn without_a_manifest_dir_it_says_so() {
        let t = TokenStream2::from_str(r#""models/two_wheel.yaml""#).expect("tokens");
        assert!(
            expand_tokens(t, None)
                .to_string()
                .contains("CARGO_MANIFEST_DIR is not set")
        );
    }
}
