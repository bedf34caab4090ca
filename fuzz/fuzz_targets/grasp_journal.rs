#![no_main]
//! libFuzzer target; the body is shared with `tests/fuzz_corpus.rs` (see `fuzz/harness/`).

#[path = "../harness/grasp_journal.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::run(data));
