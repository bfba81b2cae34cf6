//! Text-level editing of params structs, so overrides keep every other field exactly as
//! written (ron's dynamic `Value` would turn `0.1` into an f32 and lose enum variants).

use super::load::Ordered;
use super::ron_options;
use ron::value::RawValue;

/// Returns `text` (a RON struct, possibly empty) with the field at `path` set to the RON
/// `value`; missing fields (and missing nested structs) are inserted.
pub fn set_param_field(text: &str, path: &[&str], value: &str) -> Result<String, String> {
    RawValue::from_ron(value).map_err(|e| format!("value `{value}` is not valid RON: {e}"))?;
    let text = if text.trim().is_empty() { "()" } else { text };
    set_rec(text, path, value)
}

fn set_rec(text: &str, path: &[&str], value: &str) -> Result<String, String> {
    // A path goes through an optional struct: `Some((a: 1))` with path `a` edits the inner
    // struct and keeps the `Some( … )` around it.
    let t = text.trim();
    if let Some(inner) = t.strip_prefix("Some").map(str::trim_start).and_then(|r| r.strip_prefix('(')).and_then(|r| r.strip_suffix(')')) {
        let lead = &text[..text.len() - text.trim_start().len()];
        let trail = &text[text.trim_end().len()..];
        return Ok(format!("{lead}Some({}){trail}", set_rec(inner, path, value)?));
    }
    if t == "None" {
        return Err(format!(
            "cannot set field `{}`: the value is `None`; set the whole value first, e.g. `…=Some((field: value, …))`",
            path[0]
        ));
    }
    let fields = match ron_options().from_str::<Ordered>(text) {
        Ok(Ordered(f)) => f,
        Err(_) if is_empty_struct(text) => Vec::new(),
        Err(_) => return Err(format!("cannot set field `{}`: the params are not a struct `(field: value, ...)`", path[0])),
    };
    let base = text.as_ptr() as usize;
    let (head, rest) = (path[0], &path[1..]);
    let new_val = |old: Option<&str>| -> Result<String, String> {
        if rest.is_empty() { Ok(value.to_string()) } else { set_rec(old.unwrap_or("()"), rest, value) }
    };
    if let Some((_, raw)) = fields.iter().find(|(k, _)| k == head) {
        let r = raw.get_ron();
        let start = r.as_ptr() as usize - base;
        let end = start + r.len();
        let replaced = new_val(Some(r.trim()))?;
        // keep the whitespace around the old value
        let lead = r.len() - r.trim_start().len();
        let trail = r.len() - r.trim_end().len();
        return Ok(format!("{}{}{}{}{}", &text[..start], &r[..lead], replaced, &r[r.len() - trail..], &text[end..]));
    }
    // Insert before the closing parenthesis.
    let trimmed = text.trim_end();
    let close = trimmed.rfind(')').ok_or_else(|| format!("cannot insert field `{head}`: params do not end in `)`"))?;
    let before = text[..close].trim_end();
    let sep = if fields.is_empty() || before.ends_with(',') { "" } else { ", " };
    Ok(format!("{before}{sep}{head}: {}{}", new_val(None)?, &text[close..]))
}

/// `()` or `Name()`, which RON reads as a unit value rather than an empty struct.
fn is_empty_struct(text: &str) -> bool {
    let t = text.trim();
    let t = t.trim_start_matches(|c: char| c.is_ascii_alphanumeric() || c == '_');
    t.strip_prefix('(').and_then(|r| r.strip_suffix(')')).is_some_and(|inner| inner.trim().is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_keeping_other_fields_verbatim() {
        let t = "(kp: 1.0, ki: 0.1, mode: Back)";
        assert_eq!(set_param_field(t, &["ki"], "0.25").unwrap(), "(kp: 1.0, ki: 0.25, mode: Back)");
    }

    #[test]
    fn goes_through_an_optional_struct() {
        let t = "(plane: Lateral, model_params: Some((foot_length_m: 0.11, kp_nm_per_rad: 1500.0)))";
        assert_eq!(
            set_param_field(t, &["model_params", "kp_nm_per_rad"], "1200.0").unwrap(),
            "(plane: Lateral, model_params: Some((foot_length_m: 0.11, kp_nm_per_rad: 1200.0)))"
        );
        assert_eq!(
            set_param_field(t, &["model_params", "inertia_kg_m2"], "3.0").unwrap(),
            "(plane: Lateral, model_params: Some((foot_length_m: 0.11, kp_nm_per_rad: 1500.0, inertia_kg_m2: 3.0)))"
        );
        let e = set_param_field("(model_params: None)", &["model_params", "kp_nm_per_rad"], "1.0").unwrap_err();
        assert!(e.contains("`None`") && e.contains("Some(("), "{e}");
    }

    #[test]
    fn inserts_missing_and_nested() {
        assert_eq!(set_param_field("", &["kp"], "2.0").unwrap(), "(kp: 2.0)");
        assert_eq!(set_param_field("(a: 1,)", &["b"], "2").unwrap(), "(a: 1,b: 2)");
        assert_eq!(set_param_field("(a: 1)", &["g", "x"], "3").unwrap(), "(a: 1, g: (x: 3))");
        assert_eq!(set_param_field("(g: (x: 1, y: 2))", &["g", "y"], "5").unwrap(), "(g: (x: 1, y: 5))");
    }

    #[test]
    fn rejects_bad_values_and_non_structs() {
        assert!(set_param_field("(a: 1)", &["a"], "(((").is_err());
        assert!(set_param_field("[1, 2]", &["a"], "1").is_err());
    }
}
