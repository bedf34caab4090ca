//! Options the ROS commands (`stork node`, `stork call`, `stork play`) share.

use std::path::PathBuf;

/// DDS Security options shared by the ROS commands.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SecurityArgs {
    /// DDS Security: an SROS2 enclave directory (identity_ca.cert.pem, cert.pem, key.pem,
    /// permissions_ca.cert.pem, governance.p7s, permissions.p7s), e.g. one made by
    /// scripts/make_keystore.sh. Needs a stork built with `--features security`. Without it,
    /// ROS_SECURITY_ENABLE=true takes the enclave from ROS_SECURITY_KEYSTORE and
    /// ROS_SECURITY_ENCLAVE_OVERRIDE (ROS_SECURITY_STRATEGY=Enforce refuses to run unsecured).
    #[arg(long, value_name = "DIR", global = true)]
    pub security_enclave: Option<PathBuf>,
}
