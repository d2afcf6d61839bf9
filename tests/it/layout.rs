//! The library's sources stay along their seams: no library file over 1,200 lines, and no
//! function (free, in an `impl`, a trait's default or nested in a module) over 150 lines, from
//! its `fn` to its closing brace. A file that grows past either bound fails here with its name.

use std::path::{Path, PathBuf};

/// The longest library file, in lines.
const MAX_FILE_LINES: usize = 1_200;
/// The longest library function, in lines from its `fn` to its closing brace.
const MAX_FN_LINES: usize = 150;

/// Every `.rs` file under the library crates' `src/` folders.
fn library_files() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    let folders = [
        "src",
        "labc-core/src",
        "labc-macros/src",
        "labc-models/src",
        "codegen/src",
        "python/src",
    ];
    let mut stack: Vec<PathBuf> = folders.iter().map(|d| root.join(d)).collect();
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
            let path = entry.expect("a directory entry").path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// Each function's name and its length in lines, nested modules and `impl`s included.
fn function_lengths(items: &[syn::Item], out: &mut Vec<(String, usize)>) {
    let length = |sig: &syn::Signature, block: &syn::Block| {
        block.brace_token.span.close().end().line - sig.fn_token.span.start().line + 1
    };
    for item in items {
        match item {
            syn::Item::Fn(f) => out.push((f.sig.ident.to_string(), length(&f.sig, &f.block))),
            syn::Item::Impl(i) => {
                for it in &i.items {
                    if let syn::ImplItem::Fn(f) = it {
                        out.push((f.sig.ident.to_string(), length(&f.sig, &f.block)));
                    }
                }
            }
            syn::Item::Trait(t) => {
                for it in &t.items {
                    if let syn::TraitItem::Fn(syn::TraitItemFn {
                        sig,
                        default: Some(block),
                        ..
                    }) = it
                    {
                        out.push((sig.ident.to_string(), length(sig, block)));
                    }
                }
            }
            syn::Item::Mod(syn::ItemMod {
                content: Some((_, items)),
                ..
            }) => function_lengths(items, out),
            _ => {}
        }
    }
}

#[test]
fn no_library_file_or_function_outgrows_its_bound() {
    let files = library_files();
    assert!(
        files.len() > 50,
        "the walk found only {} files",
        files.len()
    );
    let mut too_long = Vec::new();
    let mut longest = (String::new(), 0);
    for path in &files {
        let text = std::fs::read_to_string(path).expect("a readable source file");
        let lines = text.lines().count();
        if lines > MAX_FILE_LINES {
            too_long.push(format!("{}: {lines} lines", path.display()));
        }
        let file = syn::parse_file(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut fns = Vec::new();
        function_lengths(&file.items, &mut fns);
        for (name, n) in fns {
            if n > MAX_FN_LINES {
                too_long.push(format!("{}: fn {name}, {n} lines", path.display()));
            }
            if n > longest.1 {
                longest = (name, n);
            }
        }
    }
    assert!(
        too_long.is_empty(),
        "over the bounds:\n{}",
        too_long.join("\n")
    );
    // The measure is not vacuous: the spans carry lines (a span without locations reads 0).
    assert!(longest.1 > 50, "the longest function measured {longest:?}");
}

#[test]
fn the_measure_counts_from_fn_to_the_closing_brace() {
    let text = "/// doc\n#[inline]\nfn a() {\n    let x = 1;\n\n    x;\n}\nimpl S {\n    fn b(&self) {}\n}\nmod m {\n    fn c(\n        y: u8,\n    ) -> u8 {\n        y\n    }\n}\n";
    let file = syn::parse_file(text).expect("valid Rust");
    let mut fns = Vec::new();
    function_lengths(&file.items, &mut fns);
    assert_eq!(
        fns,
        vec![
            ("a".to_string(), 5),
            ("b".to_string(), 1),
            ("c".to_string(), 5)
        ]
    );
}
