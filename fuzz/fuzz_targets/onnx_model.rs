//! An ONNX model through the runtime's loader (`Model::from_bytes`, default options), then,
//! when it loads, one short run. With `AAGC_FUZZ_WRITE_SEEDS=DIR` set, writes small exported
//! models into DIR at start-up and exits (`tools/fuzz` seeds the corpus with them).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(
    init: {
        if let Some(dir) = std::env::var_os("AAGC_FUZZ_WRITE_SEEDS") {
            let written = aagc_fuzz::write_seed_models(Path::new(&dir)).expect("write seeds");
            eprintln!("wrote {} seed models to {}", written.len(), Path::new(&dir).display());
            std::process::exit(0);
        }
    },
    |data: &[u8]| aagc_fuzz::onnx_model(data)
);
