//! A ros2-client `Context` on the domain `ROS_DOMAIN_ID` names (ros2-client itself always
//! uses domain 0).

use anyhow::{bail, Context as _, Result};
use ros2_client::{Context, ContextOptions};

/// The environment variable ROS 2 reads its DDS domain from.
pub const DOMAIN_ID_VAR: &str = "ROS_DOMAIN_ID";

/// Largest domain id whose RTPS ports (7400 + 250·id + ...) fit in 16 bits, as ROS 2 documents.
pub const MAX_DOMAIN_ID: u16 = 232;

/// The domain id from `ROS_DOMAIN_ID` (unset or empty → 0, as in ROS 2); a value that is not
/// a number in 0..=232 is an error naming the variable and the value.
pub fn domain_id_from_env() -> Result<u16> {
    match std::env::var(DOMAIN_ID_VAR) {
        Err(std::env::VarError::NotPresent) => Ok(0),
        Err(std::env::VarError::NotUnicode(v)) => {
            bail!("{DOMAIN_ID_VAR}={v:?} is not a number in 0..={MAX_DOMAIN_ID}")
        }
        Ok(text) => parse_domain_id(&text),
    }
}

/// Parses a domain id as `ROS_DOMAIN_ID` holds it.
pub fn parse_domain_id(text: &str) -> Result<u16> {
    let t = text.trim();
    if t.is_empty() {
        return Ok(0);
    }
    match t.parse::<u16>() {
        Ok(id) if id <= MAX_DOMAIN_ID => Ok(id),
        _ => bail!("{DOMAIN_ID_VAR}={text:?} is not a number in 0..={MAX_DOMAIN_ID}"),
    }
}

/// A DDS context (one RTPS participant) on `domain`.
pub fn context_for_domain(domain: u16) -> Result<Context> {
    Context::with_options(ContextOptions::new().domain_id(domain))
        .map_err(|e| anyhow::anyhow!("{e:?}"))
        .with_context(|| format!("creating the DDS participant on domain {domain}"))
}

/// A DDS context on the domain `ROS_DOMAIN_ID` names.
pub fn context_from_env() -> Result<Context> {
    context_for_domain(domain_id_from_env()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_ids_parse_like_ros2() {
        assert_eq!(parse_domain_id("").unwrap(), 0);
        assert_eq!(parse_domain_id(" 42 ").unwrap(), 42);
        assert_eq!(parse_domain_id("232").unwrap(), 232);
        let err = parse_domain_id("233").unwrap_err().to_string();
        assert!(
            err.contains("ROS_DOMAIN_ID") && err.contains("233"),
            "{err}"
        );
        assert!(parse_domain_id("seven").is_err());
        assert!(parse_domain_id("-1").is_err());
    }
}
