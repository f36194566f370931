//! Compiling a message type into column builders: one builder per field, nested as the message
//! nests (message → Struct, `T[N]` → FixedSizeList, `T[]`/`T[<=N]` → List, byte arrays → Binary,
//! times → Timestamp/Duration in ns).

use super::columns::Col;
use lfdpipe_formats::{ArrayKind, FieldDef, Prim, Registry, TypeRef};

/// Nesting deeper than this is a recursive definition.
const MAX_DEPTH: usize = 64;
/// No real message has a fixed array this long (Arrow sizes are i32; fuzzing found both).
const MAX_FIXED_LEN: usize = 1 << 24;

fn scalar(ty: &TypeRef, reg: &Registry, depth: usize) -> Result<Col, String> {
    Ok(match ty {
        TypeRef::Prim(p) => match p {
            Prim::Bool => Col::Bool(vec![]),
            Prim::I8 => Col::I8(vec![]),
            Prim::U8 => Col::U8(vec![]),
            Prim::I16 => Col::I16(vec![]),
            Prim::U16 => Col::U16(vec![]),
            Prim::I32 => Col::I32(vec![]),
            Prim::U32 => Col::U32(vec![]),
            Prim::I64 => Col::I64(vec![]),
            Prim::U64 => Col::U64(vec![]),
            Prim::F32 => Col::F32(vec![]),
            Prim::F64 => Col::F64(vec![]),
            t => Col::Time { wire: *t, ns: vec![] },
        },
        TypeRef::Str { .. } => Col::Str {
            offsets: vec![0],
            data: vec![],
        },
        TypeRef::Msg(name) => message(name, reg, depth + 1)?,
    })
}

fn field(f: &FieldDef, reg: &Registry, depth: usize) -> Result<Col, String> {
    if let ArrayKind::Fixed(n) = f.array {
        if n > MAX_FIXED_LEN {
            return Err(format!(
                "a fixed array of {n} elements is larger than lfdpipe accepts ({MAX_FIXED_LEN})"
            ));
        }
    }
    if f.bytes {
        return Ok(match f.array {
            ArrayKind::Fixed(n) => Col::FixedBytes {
                n,
                data: vec![],
                rows: 0,
            },
            _ => Col::Bytes {
                offsets: vec![0],
                data: vec![],
            },
        });
    }
    // Arrays of field-less messages are decoded too: their elements take one placeholder byte
    // each in CDR and none in ROS 1, where a length field could ask for billions of them; the
    // column builders append such elements without a loop per element and cap them per batch
    // (`Col::fill`), which is what keeps such a definition from hanging the decoder.
    let inner = scalar(&f.ty, reg, depth)?;
    Ok(match f.array {
        ArrayKind::Scalar => inner,
        ArrayKind::Fixed(n) => Col::Fixed {
            n,
            child: Box::new(inner),
            rows: 0,
        },
        ArrayKind::Unbounded | ArrayKind::Bounded(_) => Col::List {
            offsets: vec![0],
            child: Box::new(inner),
        },
    })
}

/// The builder of a whole message type.
pub fn message(name: &str, reg: &Registry, depth: usize) -> Result<Col, String> {
    if depth > MAX_DEPTH {
        return Err(format!(
            "`{name}` nests more than {MAX_DEPTH} levels deep (a recursive definition?)"
        ));
    }
    let def = reg
        .get(name)
        .ok_or_else(|| format!("the definition of `{name}` is missing from the recording's schema"))?;
    if def.fields.is_empty() {
        return Ok(Col::Empty { len: 0 });
    }
    let mut names = Vec::new();
    let mut children = Vec::new();
    for f in &def.fields {
        names.push(f.name.clone());
        children.push(field(f, reg, depth).map_err(|e| format!("{name}.{}: {e}", f.name))?);
    }
    Ok(Col::Struct {
        names,
        children,
        len: 0,
    })
}
