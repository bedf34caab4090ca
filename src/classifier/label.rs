//! The rule a class label follows: 1-128 bytes, no control characters, no '/', no surrounding
//! white space, and short enough to be a model file's name once escaped.

use super::RegistryError;

/// Longest class label accepted, in bytes.
pub const MAX_LABEL_BYTES: usize = 128;
/// Longest label once written as a file name (bytes outside `[A-Za-z0-9_.-]` take 3).
pub const MAX_ESCAPED_BYTES: usize = 160;

/// Length of a label written as a file name (see `model_file::file_name`).
fn escaped_len(label: &str) -> usize {
    label
        .bytes()
        .enumerate()
        .map(|(i, b)| {
            let plain = b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || (b == b'.' && i > 0);
            if plain {
                1
            } else {
                3
            }
        })
        .sum()
}

/// Checks a class label: 1-128 bytes, no control characters, no '/' and no surrounding spaces.
pub fn validate_label(label: &str) -> Result<(), RegistryError> {
    let rule = if label.is_empty() {
        Some("it must not be empty")
    } else if label.len() > MAX_LABEL_BYTES {
        Some("it must be at most 128 bytes long")
    } else if escaped_len(label) > MAX_ESCAPED_BYTES {
        Some("it must fit a file name: at most 160 bytes once every byte other than ASCII letters, digits, '_', '-' and '.' counts 3")
    } else if label.chars().any(char::is_control) {
        Some("it must not hold control characters")
    } else if label.contains('/') {
        Some("it must not hold '/'")
    } else if label.trim() != label {
        Some("it must not start or end with white space")
    } else {
        None
    };
    match rule {
        Some(rule) => Err(RegistryError::InvalidLabel {
            label: label.chars().take(64).collect(),
            rule,
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels() {
        for ok in ["book", "blue bear", "empty_coke-2", "книга"] {
            validate_label(ok).unwrap();
        }
        let long = "x".repeat(129);
        let cyrillic = "ж".repeat(40); // 80 bytes, 240 once escaped
        validate_label(&"ж".repeat(26)).unwrap(); // 52 bytes, 156 escaped
        for bad in [
            "",
            " book",
            "book\n",
            "a/b",
            long.as_str(),
            cyrillic.as_str(),
        ] {
            let e = validate_label(bad).unwrap_err().to_string();
            assert!(e.contains("is not valid"), "{e}");
        }
    }
}
