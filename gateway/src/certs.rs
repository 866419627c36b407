//! The bench's own credentials: `wmr-gateway certs --out DIR` makes a certificate authority and
//! one leaf certificate per role, each naming its role in its common name, which is what the
//! other side's access control grants rights to. And reading them back for a gateway: the
//! files a role needs, their fingerprints, and a refusal of a private key others can read.
//!
//! Files (PEM): `ca.pem` (the trust anchor, to both hosts), `ca.key` (stays on the bench PC,
//! only for making new certificates), `plant-side.pem` + `plant-side.key` (the bench PC),
//! `controller-side.pem` + `controller-side.key` (the target computer). Keys are mode 0600.

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose,
    SanType,
};
use sha2::{Digest, Sha256};
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Why credentials could not be made or used.
#[derive(Debug, thiserror::Error)]
pub enum CertError {
    #[error("making the certificates: {0}")]
    Generate(#[from] rcgen::Error),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0}: not a PEM certificate")]
    NotPem(PathBuf),
    #[error("{path}: the private key is readable by others (mode {mode:o}); chmod 600 it")]
    KeyOpen { path: PathBuf, mode: u32 },
    #[error("--plant-host {0}: neither an IP address nor a DNS name")]
    BadHost(String),
}

/// The two roles of a link, and the common name each role's certificate carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Plant,
    Controller,
}

impl Role {
    pub fn common_name(self) -> &'static str {
        match self {
            Role::Plant => "wmr-plant-side",
            Role::Controller => "wmr-controller-side",
        }
    }
    pub fn file_stem(self) -> &'static str {
        match self {
            Role::Plant => "plant-side",
            Role::Controller => "controller-side",
        }
    }
    pub fn other(self) -> Role {
        match self {
            Role::Plant => Role::Controller,
            Role::Controller => Role::Plant,
        }
    }
}

/// What `certs` writes.
pub struct Made {
    pub files: Vec<PathBuf>,
    pub fingerprints: Vec<(String, String)>,
    pub not_after: String,
}

fn write(path: &Path, text: &str, mode: u32) -> Result<(), CertError> {
    use std::io::Write;
    let io = |source| CertError::Io { path: path.to_path_buf(), source };
    let _ = std::fs::remove_file(path);
    let mut f = std::fs::OpenOptions::new().write(true).create_new(true).mode(mode).open(path).map_err(io)?;
    f.write_all(text.as_bytes()).map_err(io)?;
    // the umask may have narrowed the mode: set exactly what was asked
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).map_err(io)
}

fn params(cn: &str, days: u32, sans: Vec<SanType>) -> CertificateParams {
    let mut p = CertificateParams::default();
    p.distinguished_name.push(DnType::CommonName, cn);
    p.distinguished_name.push(DnType::OrganizationName, "wmr-hil bench");
    let now = time::OffsetDateTime::now_utc();
    p.not_before = now - time::Duration::minutes(5);
    p.not_after = now + time::Duration::days(i64::from(days));
    p.subject_alt_names = sans;
    p
}

fn san(host: &str) -> Result<SanType, CertError> {
    if let Ok(ip) = host.parse::<std::net::IpAddr>() {
        return Ok(SanType::IpAddress(ip));
    }
    let label_ok = |l: &str| {
        !l.is_empty()
            && l.len() <= 63
            && !l.starts_with('-')
            && l.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
    };
    if host.len() > 253 || !host.split('.').all(label_ok) {
        return Err(CertError::BadHost(host.to_string()));
    }
    host.to_string().try_into().map(SanType::DnsName).map_err(|_| CertError::BadHost(host.to_string()))
}

/// Makes a CA and the two role certificates in `dir`, valid for `days`. `plant_hosts`: the
/// names or addresses the target computer uses to reach the bench PC (its connect checks the
/// plant side's certificate names one of them).
pub fn make(dir: &Path, days: u32, plant_hosts: &[String]) -> Result<Made, CertError> {
    std::fs::create_dir_all(dir).map_err(|source| CertError::Io { path: dir.to_path_buf(), source })?;
    let ca_key = KeyPair::generate()?;
    let mut ca = params("wmr-hil bench CA", days, Vec::new());
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    let ca_cert = ca.self_signed(&ca_key)?;
    let not_after = ca.not_after.to_string();
    let issuer = Issuer::new(ca, &ca_key);
    let mut files = vec![dir.join("ca.pem"), dir.join("ca.key")];
    write(&files[0], &ca_cert.pem(), 0o644)?;
    write(&files[1], &ca_key.serialize_pem(), 0o600)?;
    let mut fingerprints = vec![("ca".to_string(), fingerprint(ca_cert.der()))];
    for role in [Role::Plant, Role::Controller] {
        let mut sans = vec![san(role.common_name())?];
        if role == Role::Plant {
            sans.extend(plant_hosts.iter().map(|h| san(h)).collect::<Result<Vec<_>, _>>()?);
        }
        let mut p = params(role.common_name(), days, sans);
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        // either side may listen or connect
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let key = KeyPair::generate()?;
        let cert = p.signed_by(&key, &issuer)?;
        let (pem, k) = (dir.join(format!("{}.pem", role.file_stem())), dir.join(format!("{}.key", role.file_stem())));
        write(&pem, &cert.pem(), 0o644)?;
        write(&k, &key.serialize_pem(), 0o600)?;
        fingerprints.push((role.common_name().to_string(), fingerprint(cert.der())));
        files.extend([pem, k]);
    }
    Ok(Made { files, fingerprints, not_after })
}

/// SHA-256 of a certificate's DER, as lowercase hex.
pub fn fingerprint(der: &[u8]) -> String {
    Sha256::digest(der).iter().map(|b| format!("{b:02x}")).collect()
}

/// The fingerprint of the PEM certificate in `path`.
pub fn fingerprint_of(path: &Path) -> Result<String, CertError> {
    let text = std::fs::read_to_string(path).map_err(|source| CertError::Io { path: path.to_path_buf(), source })?;
    let p = pem::parse(text).map_err(|_| CertError::NotPem(path.to_path_buf()))?;
    if p.tag() != "CERTIFICATE" {
        return Err(CertError::NotPem(path.to_path_buf()));
    }
    Ok(fingerprint(p.contents()))
}

/// The files one role's gateway uses from `dir`, checked: present, and the key for its owner
/// only.
pub struct RoleFiles {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

impl RoleFiles {
    pub fn open(dir: &Path, role: Role) -> Result<RoleFiles, CertError> {
        let f = RoleFiles {
            ca: dir.join("ca.pem"),
            cert: dir.join(format!("{}.pem", role.file_stem())),
            key: dir.join(format!("{}.key", role.file_stem())),
        };
        for p in [&f.ca, &f.cert] {
            fingerprint_of(p)?;
        }
        let meta = std::fs::metadata(&f.key).map_err(|source| CertError::Io { path: f.key.clone(), source })?;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(CertError::KeyOpen { path: f.key.clone(), mode });
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("wmr-certs-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn make_writes_a_ca_and_one_certificate_per_role_with_private_keys_0600() {
        let d = dir("make");
        let m = make(&d, 30, &["10.0.0.1".into(), "bench.local".into()]).unwrap();
        assert_eq!(m.files.len(), 6);
        for f in &m.files {
            let mode = std::fs::metadata(f).unwrap().permissions().mode() & 0o777;
            let want = if f.extension().is_some_and(|e| e == "key") { 0o600 } else { 0o644 };
            assert_eq!(mode, want, "{}", f.display());
        }
        for role in [Role::Plant, Role::Controller] {
            let f = RoleFiles::open(&d, role).unwrap();
            let fp = fingerprint_of(&f.cert).unwrap();
            assert!(m.fingerprints.contains(&(role.common_name().to_string(), fp)));
        }
        // the role is in the certificate: its common name, as DER bytes
        let p = pem::parse(std::fs::read_to_string(d.join("controller-side.pem")).unwrap()).unwrap();
        assert!(p.contents().windows(19).any(|w| w == b"wmr-controller-side"));
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_key_others_can_read_is_refused_and_a_bad_host_is_named() {
        let d = dir("open");
        make(&d, 1, &[]).unwrap();
        std::fs::set_permissions(d.join("plant-side.key"), std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = RoleFiles::open(&d, Role::Plant).err().expect("refused");
        assert!(e.to_string().contains("chmod 600"), "{e}");
        assert!(RoleFiles::open(&d, Role::Controller).is_ok());
        assert!(matches!(make(&d, 1, &["not a host!".into()]), Err(CertError::BadHost(_))));
        let _ = std::fs::remove_dir_all(d);
    }
}
