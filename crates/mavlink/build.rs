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
    let own_ids = own_message_ids(definition);
    std::fs::write(
        &module,
        format!(
            "#[allow(non_camel_case_types, non_snake_case, clippy::all)]\n\
             #[path = {rust:?}]\nmod generated;\n\
             /// The ids of the messages sarpilot.xml defines itself, on top of common.xml.\n\
             pub const OWN_MESSAGE_IDS: &[u32] = &{own_ids:?};\n"
        ),
    )
    .unwrap_or_else(|e| panic!("writing {module:?}: {e}"));
}

/// The `<message id="N">` of the dialect's own file, not of the files it includes: what
/// tells our messages from common.xml's without compiling common.xml a second time.
fn own_message_ids(definition: &Path) -> Vec<u32> {
    let xml = std::fs::read_to_string(definition)
        .unwrap_or_else(|e| panic!("reading {definition:?}: {e}"));
    xml.split("<message ")
        .skip(1)
        .map(|tag| {
            let id = tag
                .split("id=\"")
                .nth(1)
                .and_then(|rest| rest.split('"').next())
                .unwrap_or_else(|| panic!("a <message> without an id in {definition:?}"));
            id.parse()
                .unwrap_or_else(|e| panic!("message id {id:?} in {definition:?}: {e}"))
        })
        .collect()
}
