//! Generates the Rust code of the sarpilot MAVLink dialect (`mavlink/sarpilot.xml`, which
//! includes common.xml) as the mavlink crate generates its own dialects.

use std::path::Path;

fn main() {
    let definition = Path::new("../../mavlink/sarpilot.xml");
    println!("cargo:rerun-if-changed=../../mavlink");
    // The generated code has optional derives behind features we do not offer.
    println!("cargo::rustc-check-cfg=cfg(feature, values(\"serde\", \"arbitrary\", \"ts-rs\"))");
    let out_dir = std::env::var("OUT_DIR").expect("cargo sets OUT_DIR for build scripts");
    let generated = mavlink_bindgen::generate(
        mavlink_bindgen::XmlDefinitions::Files(vec![definition]),
        &out_dir,
    )
    .unwrap_or_else(|e| panic!("generating the MAVLink dialect from {definition:?}: {e}"));
    // Our own module file instead of the generated mod.rs, which gates each dialect
    // behind a cargo feature of the mavlink crate.
    let module = Path::new(&out_dir).join("dialect.rs");
    let rust = &generated.bindings[0].rust_module;
    std::fs::write(
        &module,
        format!(
            "#[allow(non_camel_case_types, non_snake_case, clippy::all)]\n\
             #[path = {rust:?}]\nmod generated;\n"
        ),
    )
    .unwrap_or_else(|e| panic!("writing {module:?}: {e}"));
}
