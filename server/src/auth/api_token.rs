//! API tokens: 32 random bytes written `smk_<64 hex digits>`, kept by the server only as
//! their SHA3-256 digest (a token cannot be read back out of the configuration).

use sha3::{Digest, Sha3_256};

/// What every token starts with, so that one pasted in the wrong place is recognisable.
pub const TOKEN_PREFIX: &str = "smk_";

/// A token's digest, as the configuration holds it.
pub type TokenDigest = [u8; 32];

/// A new token and its digest's hex (what goes into the configuration).
pub fn generate() -> std::io::Result<(String, String)> {
    let mut secret = [0u8; 32];
    getrandom::fill(&mut secret).map_err(std::io::Error::other)?;
    let token = format!("{TOKEN_PREFIX}{}", hex(&secret));
    let digest = hex(&digest(&token));
    Ok((token, digest))
}

/// SHA3-256 of the token's text.
pub fn digest(token: &str) -> TokenDigest {
    Sha3_256::digest(token.as_bytes()).into()
}

/// Lowercase hex.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A digest from its 64 hex digits.
pub fn parse_digest(text: &str) -> Option<TokenDigest> {
    if text.len() != 64 || !text.is_ascii() {
        return None;
    }
    let mut out = [0u8; 32];
    for (k, byte) in out.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&text[2 * k..2 * k + 2], 16).ok()?;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_random_and_their_digests_read_back() {
        let (a, da) = generate().unwrap();
        let (b, _) = generate().unwrap();
        assert_ne!(a, b);
        assert!(a.starts_with(TOKEN_PREFIX) && a.len() == TOKEN_PREFIX.len() + 64);
        assert_eq!(parse_digest(&da), Some(digest(&a)));
        assert_eq!(parse_digest("zz"), None);
        assert_eq!(parse_digest(&"g".repeat(64)), None);
        // SHA3-256("abc"), FIPS 202's example.
        assert_eq!(
            hex(&digest("abc")),
            "3a985da74fe225b2045c172d6bd390bd855f086e3e9d525b46bfe24511431532"
        );
    }
}
