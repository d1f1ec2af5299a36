//! The vertex lists of the command line (`polylight sh polygon --vertices
//! "x,y,z x,y,z …"`): whitespace- or semicolon-separated triples of
//! comma-separated numbers. A library function so that the fuzzer runs
//! exactly what the CLI runs (`docs/fuzzing.md`, target `vertices`).

use glam::DVec3;
use polylight_math::sphere::MAX_POLYGON_VERTICES;

/// Most vertices a list may have: a spherical polygon's limit
/// ([`MAX_POLYGON_VERTICES`]), checked while parsing so that a huge list is
/// refused before it is stored.
pub const MAX_LIST_VERTICES: usize = MAX_POLYGON_VERTICES;

/// Why a vertex list was refused. Vertices are counted from 1.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum VertexListError {
    /// A token that is not `x,y,z`.
    #[error("vertex {index} (`{token}`): expected three comma-separated numbers x,y,z")]
    NotATriple { index: usize, token: String },
    /// A coordinate that does not parse as a number.
    #[error("vertex {index} (`{token}`): `{part}` is not a number")]
    NotANumber { index: usize, token: String, part: String },
    /// An infinite or NaN coordinate.
    #[error("vertex {index} (`{token}`): coordinates must be finite")]
    NotFinite { index: usize, token: String },
    /// Fewer than three vertices.
    #[error("--vertices needs at least 3 vertices, got {0}")]
    TooFew(usize),
    /// More than [`MAX_LIST_VERTICES`].
    #[error("--vertices has more than {MAX_LIST_VERTICES} vertices")]
    TooMany,
}

/// Parses `"x,y,z x,y,z …"` (whitespace- or semicolon-separated triples).
///
/// # Errors
/// [`VertexListError`]: the first bad token, or too few or too many vertices.
pub fn parse_vertex_list(s: &str) -> Result<Vec<DVec3>, VertexListError> {
    let mut out = Vec::new();
    for (i, tok) in s.split(|c: char| c.is_whitespace() || c == ';').filter(|t| !t.is_empty()).enumerate() {
        let index = i + 1;
        if index > MAX_LIST_VERTICES {
            return Err(VertexListError::TooMany);
        }
        // At most four pieces: a fourth means too many.
        let parts: Vec<&str> = tok.splitn(4, ',').collect();
        if parts.len() != 3 {
            return Err(VertexListError::NotATriple { index, token: tok.into() });
        }
        let mut v = [0.0; 3];
        for (c, part) in v.iter_mut().zip(&parts) {
            *c = part.trim().parse::<f64>().map_err(|_| VertexListError::NotANumber {
                index,
                token: tok.into(),
                part: (*part).into(),
            })?;
            if !c.is_finite() {
                return Err(VertexListError::NotFinite { index, token: tok.into() });
            }
        }
        out.push(DVec3::from_array(v));
    }
    if out.len() < 3 {
        return Err(VertexListError::TooFew(out.len()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_triples_separated_by_spaces_or_semicolons() {
        let v = parse_vertex_list(" 1,0,0;0,+1,0\n-0,0,1e0 ").unwrap();
        assert_eq!(v, vec![DVec3::X, DVec3::Y, DVec3::Z]);
    }

    #[test]
    fn bad_lists_name_the_vertex_and_what_was_expected() {
        let err = |s: &str| parse_vertex_list(s).unwrap_err().to_string();
        assert_eq!(err("1,0,0 0,1 0,0,1"), "vertex 2 (`0,1`): expected three comma-separated numbers x,y,z");
        assert_eq!(err("1,0,0 0,1,0,2 0,0,1"), "vertex 2 (`0,1,0,2`): expected three comma-separated numbers x,y,z");
        assert_eq!(err("1,0,0 0,x,0 0,0,1"), "vertex 2 (`0,x,0`): `x` is not a number");
        assert_eq!(err("1,0,0 x,1 0,0,1"), "vertex 2 (`x,1`): expected three comma-separated numbers x,y,z");
        assert_eq!(err("1,0,0 0,1,0 0,0,inf"), "vertex 3 (`0,0,inf`): coordinates must be finite");
        assert_eq!(err("1,0,0 0,1,0"), "--vertices needs at least 3 vertices, got 2");
        assert_eq!(err(""), "--vertices needs at least 3 vertices, got 0");
        let many = "1,0,0 ".repeat(MAX_LIST_VERTICES + 1);
        assert_eq!(err(&many), format!("--vertices has more than {MAX_LIST_VERTICES} vertices"));
        assert_eq!(parse_vertex_list(&"1,0,0 ".repeat(MAX_LIST_VERTICES)).unwrap().len(), MAX_LIST_VERTICES);
    }
}
