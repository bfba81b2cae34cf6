//! The text rules every layer shares: the RON options for graph and params text, and what an
//! identifier and a block name are. Lowest layer: uses no other module of the crate.

/// A block name: identifiers joined by `/` (the instance path of a flattened subsystem
/// block, `left/pid`).
pub fn valid_block_name(s: &str) -> bool {
    s.split('/').all(valid_ident)
}

/// `[A-Za-z_][A-Za-z0-9_]*`
pub fn valid_ident(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_') && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

/// RON options used for every graph and params text (recursion-limited, so deeply nested input
/// fails cleanly instead of overflowing the stack).
pub fn ron_options() -> ron::Options {
    ron::Options::default().with_recursion_limit(64).with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}
