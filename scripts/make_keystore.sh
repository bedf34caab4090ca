#!/usr/bin/env bash
# Makes an SROS2-layout DDS Security keystore for stork with the openssl command line:
#   bash scripts/make_keystore.sh KEYSTORE [--namespace /NS] [ENCLAVE:ROLE ...]
# Default enclaves: stork:node labeller:labeller observer:observer. ROLE is one of
#   node      the stork node: its topics and services, rosout, parameter events, and the
#             fleet topics (/stork_fleet/*: records and summaries, read and written)
#   labeller  publishes joint/tactile states and grasp events, calls every stork service,
#             reads posteriors, decisions, label requests and diagnostics
#   observer  reads posteriors, decisions, label requests and diagnostics and may list classes;
#             may NOT label
# KEYSTORE/public/ca.cert.pem and KEYSTORE/private/ca.key.pem are one CA (EC P-256, PKCS#8 keys) acting as
# identity and permissions CA, as SROS2 does; it is made once and reused when enclaves are
# added later. KEYSTORE/enclaves/governance.xml (signed: governance.p7s) refuses unauthenticated
# participants and controls reading and writing of every topic; discovery, liveliness and every
# submessage (metadata protection, which covers the serialized data too) are encrypted. Payload
# protection (data_protection_kind) and RTPS message protection stay NONE: with RustDDS 0.15
# payload ENCRYPT fails to find key material and nothing is delivered, and message SIGN floods
# the log with errors (docs/dds-security.md). Each enclave KEYSTORE/enclaves/NAME holds cert.pem, key.pem
# (not encrypted), identity_ca.cert.pem, permissions_ca.cert.pem, governance.p7s,
# permissions.xml and permissions.p7s: pass it as `stork node --security-enclave DIR`.
set -euo pipefail
command -v openssl >/dev/null || { echo "error: the openssl command is required" >&2; exit 1; }
[ $# -ge 1 ] || { sed -n 2,15p "$0" >&2; exit 2; }
KS=$1
shift
NS=""
if [ "${1:-}" = "--namespace" ]; then
  NS=$(printf '%s' "${2:?--namespace needs a value}" | sed 's#^/*##; s#/*$##')
  shift 2
fi
P=${NS:+$NS/}   # topic prefix under the namespace
ENCLAVES=("$@")
[ ${#ENCLAVES[@]} -gt 0 ] || ENCLAVES=(stork:node labeller:labeller observer:observer)
DAYS=3650
mkdir -p "$KS/public" "$KS/private" "$KS/enclaves"
chmod 700 "$KS/private"

if [ ! -f "$KS/private/ca.key.pem" ]; then
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$KS/private/ca.key.pem"
  openssl req -x509 -new -key "$KS/private/ca.key.pem" -sha256 -days $DAYS \
    -subj "/CN=stork_keystore_ca" -out "$KS/public/ca.cert.pem"
fi
cp "$KS/public/ca.cert.pem" "$KS/public/identity_ca.cert.pem"
cp "$KS/public/ca.cert.pem" "$KS/public/permissions_ca.cert.pem"

sign() { # sign IN.xml OUT.p7s: S/MIME, signed by the permissions CA
  openssl smime -sign -text -in "$1" -out "$2" -signer "$KS/public/ca.cert.pem" \
    -inkey "$KS/private/ca.key.pem"
}

cat >"$KS/enclaves/governance.xml" <<'EOF'
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>232</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>NONE</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
sign "$KS/enclaves/governance.xml" "$KS/enclaves/governance.p7s"

topics() { for t in "$@"; do printf '          <topic>%s</topic>\n' "$t"; done; }

# DDS topic names, as ROS 2 mangles them: rt/ topics, rq/...Request and rr/...Reply services.
role_topics() { # role_topics ROLE publish|subscribe
  case "$1:$2" in
    node:publish) topics ros_discovery_info rt/rosout rt/parameter_events \
        "rt/${P}stork/posterior" "rt/${P}stork/decision" "rt/${P}stork/label_request" \
        "rt/${P}stork/markers" "rt/${P}stork/transition_event" "rt/${P}stork/classify_grasp/_action/*" \
        "rt/${P}diagnostics" "rr/${P}stork/*Reply" "rt/stork_fleet/*" ;;
    node:subscribe) topics ros_discovery_info rt/parameter_events rt/clock \
        "rt/${P}joint_states" "rt/${P}tactile_states" "rt/${P}stork/grasp_event" "rq/${P}stork/*Request" \
        "rt/stork_fleet/*" ;;
    labeller:publish) topics ros_discovery_info rt/rosout rt/parameter_events \
        "rt/${P}joint_states" "rt/${P}tactile_states" "rt/${P}stork/grasp_event" "rq/${P}stork/*Request" ;;
    labeller:subscribe) topics ros_discovery_info rt/parameter_events rt/clock \
        "rt/${P}stork/posterior" "rt/${P}stork/decision" "rt/${P}stork/label_request" \
        "rt/${P}stork/markers" "rt/${P}stork/transition_event" "rt/${P}stork/classify_grasp/_action/*" \
        "rt/${P}diagnostics" "rr/${P}stork/*Reply" ;;
    observer:publish) topics ros_discovery_info rt/rosout rt/parameter_events \
        "rq/${P}stork/list_classesRequest" ;;
    observer:subscribe) topics ros_discovery_info rt/parameter_events rt/clock \
        "rt/${P}stork/posterior" "rt/${P}stork/decision" "rt/${P}stork/label_request" "rt/${P}diagnostics" \
        "rt/${P}stork/markers" "rt/${P}stork/transition_event" "rt/${P}stork/classify_grasp/_action/*" \
        "rr/${P}stork/list_classesReply" ;;
    *) echo "error: unknown role ${1} (node, labeller, observer)" >&2; exit 2 ;;
  esac
}

for spec in "${ENCLAVES[@]}"; do
  name=${spec%%:*}
  role=${spec#*:}
  [ "$name" != "$spec" ] || { echo "error: enclaves are NAME:ROLE, got $spec" >&2; exit 2; }
  role_topics "$role" publish >/dev/null
  dir="$KS/enclaves/$name"
  mkdir -p "$dir"
  subject="/CN=${name//\//_}"
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$dir/key.pem"
  chmod 600 "$dir/key.pem"
  openssl req -new -key "$dir/key.pem" -subj "$subject" -out "$dir/req.pem"
  openssl x509 -req -in "$dir/req.pem" -CA "$KS/public/ca.cert.pem" \
    -CAkey "$KS/private/ca.key.pem" -set_serial "0x$(openssl rand -hex 8)" -days $DAYS \
    -sha256 -out "$dir/cert.pem" 2>/dev/null
  rm "$dir/req.pem"
  cp "$KS/public/identity_ca.cert.pem" "$KS/public/permissions_ca.cert.pem" \
    "$KS/enclaves/governance.p7s" "$dir/"
  not_before=$(date -u -d '-1 day' +%Y-%m-%dT%H:%M:%S)
  not_after=$(date -u -d "+$DAYS days" +%Y-%m-%dT%H:%M:%S)
  cat >"$dir/permissions.xml" <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="${name//\//_}_${role}">
      <subject_name>${subject#/}</subject_name>
      <validity><not_before>${not_before}</not_before><not_after>${not_after}</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>232</max></id_range></domains>
        <publish>
        <topics>
$(role_topics "$role" publish)
        </topics>
        </publish>
        <subscribe>
        <topics>
$(role_topics "$role" subscribe)
        </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
  sign "$dir/permissions.xml" "$dir/permissions.p7s"
  echo "enclave $dir ($role)"
done
