//! Who is calling: per-robot bearer tokens (kept as SHA-256 hashes) and
//! client-certificate subjects, checked before a request is admitted. The
//! robot a request plans for must be the one its credential belongs to.

use sha2::{Digest, Sha256};

use super::config::{AuthConfig, RobotConfig};
use super::error::ServiceError;

/// What a caller presented: the bearer token of its `authorization` header
/// and, over mTLS, its certificate's subject.
#[derive(Debug, Clone, Default)]
pub struct Caller {
    pub token: Option<String>,
    pub subject: Option<String>,
}

/// A client certificate's subject, attached to every request of its
/// connection by the accept loop.
#[derive(Debug, Clone)]
pub struct PeerSubject(pub String);

impl Caller {
    /// From an `authorization` header value and the connection's subject.
    pub fn new(authorization: Option<&str>, subject: Option<&PeerSubject>) -> Self {
        let token = authorization.and_then(|v| {
            let (scheme, rest) = v.trim().split_once(' ')?;
            scheme
                .eq_ignore_ascii_case("bearer")
                .then(|| rest.trim().to_string())
        });
        Self {
            token,
            subject: subject.map(|s| s.0.clone()),
        }
    }
}

/// One robot's credentials.
#[derive(Debug, Clone)]
struct Credential {
    robot: String,
    token_sha256: Option<[u8; 32]>,
    subject: Option<String>,
}

/// Every robot's credentials and the operator token, as loaded at start.
#[derive(Debug, Clone, Default)]
pub struct Auth {
    robots: Vec<Credential>,
    operator: Option<[u8; 32]>,
    /// Health and readiness behind the operator token too (metrics always
    /// are, when there is one).
    protect_health: bool,
}

/// SHA-256 of `token`.
pub fn hash(token: &str) -> [u8; 32] {
    Sha256::digest(token.as_bytes()).into()
}

/// Equal in time independent of where they differ.
fn same(a: &[u8; 32], b: &[u8; 32]) -> bool {
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// A 64-digit hex SHA-256, as `key` gives it (inline or the first word of
/// a file).
fn parse_hash(key: &str, text: &str) -> Result<[u8; 32], String> {
    let t = text.trim();
    let t = t.split_whitespace().next().unwrap_or("");
    if t.len() != 64 || !t.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!(
            "{key}: must be a SHA-256 in 64 hex digits (e.g. `printf %s TOKEN | sha256sum`), got {} characters",
            t.len()
        ));
    }
    let mut out = [0u8; 32];
    for (k, byte) in out.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&t[2 * k..2 * k + 2], 16).map_err(|e| format!("{key}: {e}"))?;
    }
    Ok(out)
}

fn load_hash(
    key: &str,
    inline: Option<&str>,
    file: Option<&str>,
) -> Result<Option<[u8; 32]>, String> {
    match (inline, file) {
        (Some(_), Some(_)) => Err(format!(
            "{key}: give token_sha256 or token_sha256_file, not both"
        )),
        (Some(h), None) => parse_hash(&format!("{key}.token_sha256"), h).map(Some),
        (None, Some(path)) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("{key}.token_sha256_file: {path}: {e}"))?;
            parse_hash(&format!("{key}.token_sha256_file ({path})"), &text).map(Some)
        }
        (None, None) => Ok(None),
    }
}

impl Auth {
    /// From the config; names the key of whatever is wrong.
    pub fn load(auth: &AuthConfig, robots: &[RobotConfig]) -> Result<Self, String> {
        let mut out = Self {
            operator: load_hash(
                "auth",
                auth.operator_token_sha256.as_deref(),
                auth.operator_token_sha256_file.as_deref(),
            )?,
            protect_health: auth.protect_health,
            robots: Vec::new(),
        };
        if auth.protect_health && out.operator.is_none() {
            return Err("auth.protect_health: needs auth.operator_token_sha256".into());
        }
        for (k, r) in robots.iter().enumerate() {
            let key = format!("robots[{k}]");
            let token_sha256 = load_hash(
                &key,
                r.token_sha256.as_deref(),
                r.token_sha256_file.as_deref(),
            )?;
            if let Some(s) = &r.client_subject {
                if s.is_empty() {
                    return Err(format!("{key}.client_subject: must not be empty"));
                }
            }
            out.robots.push(Credential {
                robot: r.id.clone(),
                token_sha256,
                subject: r.client_subject.clone(),
            });
        }
        for (i, a) in out.robots.iter().enumerate() {
            for b in &out.robots[i + 1..] {
                if a.token_sha256.is_some() && a.token_sha256 == b.token_sha256 {
                    return Err(format!(
                        "robots: {:?} and {:?} have the same token; each robot needs its own",
                        a.robot, b.robot
                    ));
                }
            }
        }
        Ok(out)
    }

    /// Whether any robot requires a credential.
    pub fn enabled(&self) -> bool {
        self.robots
            .iter()
            .any(|c| c.token_sha256.is_some() || c.subject.is_some())
    }

    /// May `caller` plan for `robot_id`? A robot with a token or a subject
    /// requires it; a credential that belongs to another robot is refused
    /// whichever robot is named. Every stored hash is compared, in constant
    /// time each, so the answer's timing does not say which one matched.
    pub fn authorize(&self, robot_id: &str, caller: &Caller) -> Result<(), ServiceError> {
        let presented = caller.token.as_deref().map(hash);
        let mut owner: Option<&str> = None;
        for c in &self.robots {
            let by_token = match (&presented, &c.token_sha256) {
                (Some(p), Some(h)) => same(p, h),
                _ => false,
            };
            let by_subject = matches!((&caller.subject, &c.subject), (Some(a), Some(b)) if a == b);
            if by_token || by_subject {
                owner = Some(&c.robot);
            }
        }
        let named = self.robots.iter().find(|c| c.robot == robot_id);
        let required = named.is_some_and(|c| c.token_sha256.is_some() || c.subject.is_some());
        match owner {
            Some(o) if o == robot_id => Ok(()),
            Some(o) => Err(ServiceError::PermissionDenied(format!(
                "robot_id: the credential is robot {o:?}'s, not {robot_id:?}'s"
            ))),
            None if caller.token.is_some() => Err(ServiceError::Unauthenticated(
                "authorization: the bearer token is not one this server knows".into(),
            )),
            None if required => Err(ServiceError::Unauthenticated(format!(
                "authorization: robot {robot_id:?} requires a bearer token or a client certificate"
            ))),
            None => Ok(()),
        }
    }

    /// May `caller` read an operator endpoint (`health`: health or
    /// readiness; otherwise metrics)?
    pub fn operator(&self, caller: &Caller, health: bool) -> Result<(), ServiceError> {
        let Some(want) = &self.operator else {
            return Ok(());
        };
        if health && !self.protect_health {
            return Ok(());
        }
        match caller.token.as_deref().map(hash) {
            Some(p) if same(&p, want) => Ok(()),
            Some(_) => Err(ServiceError::Unauthenticated(
                "authorization: not the operator token".into(),
            )),
            None => Err(ServiceError::Unauthenticated(
                "authorization: this endpoint requires the operator's bearer token".into(),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(id: &str, token: Option<&str>) -> RobotConfig {
        let mut r: RobotConfig = toml::from_str(&format!("id = {id:?}")).unwrap();
        r.token_sha256 = token.map(|t| hash(t).iter().map(|b| format!("{b:02x}")).collect());
        r
    }

    fn bearer(t: &str) -> Caller {
        Caller::new(Some(&format!("Bearer {t}")), None)
    }

    #[test]
    fn a_token_plans_for_its_robot_only() {
        let auth = Auth::load(
            &AuthConfig::default(),
            &[
                robot("a", Some("alpha")),
                robot("b", Some("beta")),
                robot("open", None),
            ],
        )
        .unwrap();
        assert!(auth.enabled());
        auth.authorize("a", &bearer("alpha")).unwrap();
        auth.authorize("b", &bearer("beta")).unwrap();
        let e = auth.authorize("b", &bearer("alpha")).unwrap_err();
        assert!(matches!(e, ServiceError::PermissionDenied(_)), "{e}");
        // A robot's token cannot plan for an open robot either.
        let e = auth.authorize("open", &bearer("alpha")).unwrap_err();
        assert!(matches!(e, ServiceError::PermissionDenied(_)), "{e}");
        for caller in [
            Caller::default(),
            bearer("gamma"),
            Caller::new(Some("Basic YTpi"), None),
        ] {
            let e = auth.authorize("a", &caller).unwrap_err();
            assert!(matches!(e, ServiceError::Unauthenticated(_)), "{e}");
        }
        auth.authorize("open", &Caller::default()).unwrap();
        // The scheme is case-insensitive, the token is not.
        auth.authorize("a", &Caller::new(Some("bearer alpha"), None))
            .unwrap();
        assert!(auth.authorize("a", &bearer("Alpha")).is_err());
    }

    #[test]
    fn a_client_subject_names_its_robot() {
        let mut r = robot("cell7", None);
        r.client_subject = Some("CN=cell7".into());
        let auth = Auth::load(&AuthConfig::default(), &[r, robot("b", Some("beta"))]).unwrap();
        let by_cert = Caller::new(None, Some(&PeerSubject("CN=cell7".into())));
        auth.authorize("cell7", &by_cert).unwrap();
        assert!(matches!(
            auth.authorize("b", &by_cert),
            Err(ServiceError::PermissionDenied(_))
        ));
        assert!(matches!(
            auth.authorize("cell7", &Caller::default()),
            Err(ServiceError::Unauthenticated(_))
        ));
    }

    #[test]
    fn bad_hashes_and_shared_tokens_are_refused_by_key() {
        let mut r = robot("a", None);
        r.token_sha256 = Some("abc".into());
        let e = Auth::load(&AuthConfig::default(), &[r]).unwrap_err();
        assert!(
            e.starts_with("robots[0].token_sha256: must be a SHA-256"),
            "{e}"
        );
        let e = Auth::load(
            &AuthConfig::default(),
            &[robot("a", Some("same")), robot("b", Some("same"))],
        )
        .unwrap_err();
        assert!(e.contains("the same token"), "{e}");
        let e = Auth::load(
            &AuthConfig {
                protect_health: true,
                ..AuthConfig::default()
            },
            &[],
        )
        .unwrap_err();
        assert!(e.starts_with("auth.protect_health"), "{e}");
    }

    #[test]
    fn the_operator_token_guards_metrics_and_by_choice_health() {
        let hex: String = hash("ops").iter().map(|b| format!("{b:02x}")).collect();
        let cfg = AuthConfig {
            operator_token_sha256: Some(hex),
            ..AuthConfig::default()
        };
        let auth = Auth::load(&cfg, &[]).unwrap();
        auth.operator(&bearer("ops"), false).unwrap();
        assert!(auth.operator(&Caller::default(), false).is_err());
        assert!(auth.operator(&bearer("nope"), false).is_err());
        auth.operator(&Caller::default(), true).unwrap();
        let strict = Auth::load(
            &AuthConfig {
                protect_health: true,
                ..cfg
            },
            &[],
        )
        .unwrap();
        assert!(strict.operator(&Caller::default(), true).is_err());
        // Without an operator token everything operational is open.
        Auth::default().operator(&Caller::default(), false).unwrap();
    }
}
