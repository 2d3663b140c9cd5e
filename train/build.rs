//! Extracts the doc comment of every `TrainConfig` field from `src/config/mod.rs`,
//! so `gpo config --print-default` comments each key with the same text the
//! rustdoc shows (one source, no table to keep in step by hand).
// A build script reports a broken input by panicking; that is its interface.
#![allow(clippy::expect_used)]

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=src/config/mod.rs");
    let src = std::fs::read_to_string("src/config/mod.rs").expect("src/config/mod.rs is readable");
    let file = syn::parse_file(&src).expect("src/config/mod.rs parses");
    let mut out = String::new();
    for item in &file.items {
        let syn::Item::Struct(s) = item else { continue };
        if s.ident != "TrainConfig" && s.ident != "MemoryNet" {
            continue;
        }
        let mut rows = String::new();
        for f in &s.fields {
            let Some(name) = &f.ident else { continue };
            let doc: Vec<String> = f
                .attrs
                .iter()
                .filter(|a| a.path().is_ident("doc"))
                .filter_map(|a| match &a.meta {
                    syn::Meta::NameValue(nv) => match &nv.value {
                        syn::Expr::Lit(syn::ExprLit {
                            lit: syn::Lit::Str(l),
                            ..
                        }) => Some(l.value().trim().to_owned()),
                        _ => None,
                    },
                    _ => None,
                })
                .collect();
            assert!(
                !doc.is_empty(),
                "src/config/mod.rs: field `{}::{name}` needs a doc comment (gpo config prints it)",
                s.ident
            );
            rows.push_str(&format!(
                "    ({:?}, {:?}),\n",
                name.to_string(),
                doc.join(" ")
            ));
        }
        let konst = if s.ident == "TrainConfig" {
            "TRAIN_CONFIG_DOCS"
        } else {
            "MEMORY_NET_DOCS"
        };
        out.push_str(&format!(
            "/// `(field, doc comment)` of `{}`, in declaration order.\npub(crate) const {konst}: &[(&str, &str)] = &[\n{rows}];\n",
            s.ident
        ));
    }
    let path = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"))
        .join("config_docs.rs");
    std::fs::write(path, out).expect("OUT_DIR is writable");
}
