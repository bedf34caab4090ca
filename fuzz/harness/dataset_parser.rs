//! Fuzz body: the iCub grasp file parser (`stork::dataset`), then the observations the parsed
//! slices give. The input is a file's text; its first line is also tried as a file name.

use stork::dataset::{parse_file_name, parse_grasp_file, parse_grasp_text, LINES_PER_SLICE};
use stork::tactile::{FeatureExtractor, HandProfile, TaxelConvention};

/// Runs one input; panics only if the library breaks a rule it promises.
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let first = text.lines().next().unwrap_or("");
    if let Ok((class, _)) = parse_file_name(first) {
        assert!(!class.is_empty(), "a parsed file name has a class");
    }
    match parse_grasp_text("fuzz_1.txt", text) {
        Ok(slices) => {
            assert!(!slices.is_empty(), "a parsed file has a slice");
            let values = text.split_whitespace().count();
            assert_eq!(
                values,
                1 + slices.len() * (9 + 5 + 5 * 12),
                "every value is used"
            );
            assert!(text.lines().count() > slices.len() * LINES_PER_SLICE);
            let g = parse_grasp_file("fuzz_1.txt", text).expect("the same text parses again");
            assert_eq!(g.slices, slices);
            for convention in [TaxelConvention::DATASET, TaxelConvention::Compensated] {
                for differenced in [false, true] {
                    let mut fx =
                        FeatureExtractor::new(HandProfile::icub(convention), None, differenced);
                    fx.start_grasp();
                    for s in &slices {
                        // Parsed values are finite, so each slice gives an observation.
                        fx.observe(s).expect("a parsed slice is observable");
                    }
                }
            }
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.starts_with("fuzz_1.txt"),
                "the error names the file: {msg}"
            );
        }
    }
}
