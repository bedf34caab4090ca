//! The `stork predict` command: output format, agreement with the library, clear errors.

mod common;

use std::process::Command;

fn stork() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stork"))
}

fn data(name: &str) -> String {
    format!("{}/data/reference/otl/{name}", env!("CARGO_MANIFEST_DIR"))
}

const HENON: &[&str] = &[
    "--tau",
    "5",
    "--capacity",
    "40",
    "--length-scale",
    "0.359",
    "--rho",
    "2.2360679774997896",
    "--signal-variance",
    "0.582",
    "--noise-variance",
    "0.000582",
];

#[test]
fn predict_writes_the_reference_columns_and_prints_the_error() {
    let out = common::tmp("henon.csv");
    let o = stork()
        .args([
            "predict",
            "--input",
            &data("input_henon.csv"),
            "--steps",
            "600",
            "--out",
        ])
        .arg(&out)
        .args(HENON)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("MNAE  all"), "{stdout}");
    let got = stork::table::Table::parse(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let expected = common::reference_table("expected_henon_storkgp.csv");
    assert_eq!(got.header(), expected.header());
    assert_eq!(got.rows(), 600);
    for t in 0..600 {
        let (g, e) = (got.row(t), expected.row(t));
        assert_eq!(g[0], e[0]);
        assert_eq!(g[3], e[3], "n_basis at step {t}");
        assert!(
            (g[1] - e[1]).abs() < 1e-6 && (g[2] - e[2]).abs() < 1e-6 * e[2],
            "step {t}"
        );
    }
}

fn error_of(extra: &[&str], input: &str) -> String {
    let o = stork()
        .args(["predict", "--input", input, "--out"])
        .arg(common::tmp("err.csv"))
        .args(extra)
        .output()
        .unwrap();
    assert!(!o.status.success(), "expected failure for {extra:?}");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The Henon arguments with the value of `flag` replaced.
fn with<'a>(flag: &str, value: &'a str) -> Vec<&'a str> {
    let mut v: Vec<&str> = HENON.to_vec();
    let i = v.iter().position(|a| *a == flag).unwrap();
    v[i + 1] = value;
    v
}

#[test]
fn bad_parameters_name_the_flag_and_value() {
    let henon = data("input_henon.csv");
    for (flag, value) in [
        ("--rho", "-1"),
        ("--signal-variance", "0"),
        ("--noise-variance", "inf"),
        ("--length-scale", "NaN"),
        ("--capacity", "0"),
    ] {
        let err = error_of(&with(flag, value), &henon);
        assert!(err.contains(flag), "{flag}: {err}");
        assert!(err.contains(value), "{flag} {value}: {err}");
    }
    let err = error_of(&with("--length-scale", "0.3,0.4"), &henon);
    assert!(
        err.contains("--length-scale") && err.contains("got 2"),
        "{err}"
    );
    let mut dims = HENON.to_vec();
    dims.extend(["--input-cols", "3"]);
    let err = error_of(&dims, &henon);
    assert!(
        err.contains("--input-cols 3") && err.contains("1 columns"),
        "{err}"
    );
    let mut steps = HENON.to_vec();
    steps.extend(["--steps", "99999"]);
    assert!(error_of(&steps, &henon).contains("--steps 99999"));
}

#[test]
fn malformed_csv_names_the_line() {
    let bad = common::tmp("bad.csv");
    std::fs::write(&bad, "x,y\n1,2\n3,4\n5\n").unwrap();
    let err = error_of(HENON, bad.to_str().unwrap());
    assert!(err.contains("line 4 has 1 fields, expected 2"), "{err}");
    std::fs::write(&bad, "x\n1\n2\nfoo\n").unwrap();
    let err = error_of(HENON, bad.to_str().unwrap());
    assert!(
        err.contains("line 4, column 1: `foo` is not a number"),
        "{err}"
    );
    let err = error_of(HENON, "/nonexistent/input.csv");
    assert!(
        err.contains("cannot read --input /nonexistent/input.csv"),
        "{err}"
    );
}

/// An enclave directory with every file present (contents are not read before the check).
fn fake_enclave(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("stork-cli-enclave-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    for f in [
        "identity_ca.cert.pem",
        "cert.pem",
        "key.pem",
        "permissions_ca.cert.pem",
        "governance.p7s",
        "permissions.p7s",
    ] {
        std::fs::write(d.join(f), "x").unwrap();
    }
    d
}

#[test]
fn a_missing_enclave_file_is_named_before_any_dds() {
    let d = fake_enclave("missing");
    std::fs::remove_file(d.join("permissions.p7s")).unwrap();
    for args in [
        &["node"][..],
        &["call", "list-classes"],
        &["play", "bags/icub_small.mcap"],
    ] {
        let out = stork()
            .args(args)
            .arg("--security-enclave")
            .arg(&d)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("lacks permissions.p7s"), "{args:?}: {err}");
    }
}

#[cfg(not(feature = "security"))]
#[test]
fn security_without_the_feature_says_how_to_build_it() {
    let d = fake_enclave("nofeature");
    let out = stork()
        .args(["call", "list-classes", "--security-enclave"])
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--features security"), "{err}");
}
