//! The parsed form of `.lcm` files.

use crate::parse::ParseError;

/// The nine LCM primitive types, spelled as in `.lcm` files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Primitive {
    /// `int8_t`
    Int8,
    /// `int16_t`
    Int16,
    /// `int32_t`
    Int32,
    /// `int64_t`
    Int64,
    /// `byte` (unsigned 8 bit)
    Byte,
    /// `float` (IEEE-754 single)
    Float,
    /// `double` (IEEE-754 double)
    Double,
    /// `string` (i32 length including NUL, bytes, NUL)
    String,
    /// `boolean` (one byte)
    Boolean,
}

impl Primitive {
    /// Parses the exact LCM spelling.
    pub fn from_name(s: &str) -> Option<Self> {
        Some(match s {
            "int8_t" => Self::Int8,
            "int16_t" => Self::Int16,
            "int32_t" => Self::Int32,
            "int64_t" => Self::Int64,
            "byte" => Self::Byte,
            "float" => Self::Float,
            "double" => Self::Double,
            "string" => Self::String,
            "boolean" => Self::Boolean,
            _ => return None,
        })
    }

    /// The LCM spelling, which is also what the fingerprint hashes.
    pub fn lcm_name(self) -> &'static str {
        match self {
            Self::Int8 => "int8_t",
            Self::Int16 => "int16_t",
            Self::Int32 => "int32_t",
            Self::Int64 => "int64_t",
            Self::Byte => "byte",
            Self::Float => "float",
            Self::Double => "double",
            Self::String => "string",
            Self::Boolean => "boolean",
        }
    }

    /// Whether a member of this type may size a variable-length array.
    pub fn is_integer(self) -> bool {
        matches!(self, Self::Int8 | Self::Int16 | Self::Int32 | Self::Int64)
    }

    /// Encoded size in bytes; for strings the minimum (length prefix and NUL).
    pub fn min_size(self) -> usize {
        match self {
            Self::Int8 | Self::Byte | Self::Boolean => 1,
            Self::Int16 => 2,
            Self::Int32 | Self::Float => 4,
            Self::Int64 | Self::Double => 8,
            Self::String => 5,
        }
    }
}

/// The element type of a member.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TypeRef {
    /// One of the primitives.
    Primitive(Primitive),
    /// Another struct, by fully qualified name (`package.name`, or `name` without package).
    Struct(String),
}

/// One array dimension.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dim {
    /// A fixed size; the token is kept as written because the fingerprint hashes it.
    Const {
        /// The size.
        size: usize,
        /// The size as written in the file.
        token: String,
    },
    /// Sized by an earlier integer member of the same struct.
    Var(String),
}

/// A struct member.
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    /// The member name.
    pub name: String,
    /// Element type.
    pub ty: TypeRef,
    /// Array dimensions, outermost first; empty for a scalar.
    pub dims: Vec<Dim>,
    /// The comment written before the member, if any.
    pub doc: String,
}

/// A `const` declaration inside a struct.
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    /// Name.
    pub name: String,
    /// Type (an integer or floating-point primitive).
    pub ty: Primitive,
    /// The literal as written.
    pub value: String,
    /// The comment written before the declaration, if any.
    pub doc: String,
}

/// One LCM struct.
#[derive(Debug, Clone, PartialEq)]
pub struct Struct {
    /// Package, or empty.
    pub package: String,
    /// Short name, as in the file (`ur10e_state_t`).
    pub name: String,
    /// Members in declaration order.
    pub members: Vec<Member>,
    /// Constants in declaration order.
    pub constants: Vec<Constant>,
    /// The comment written before the struct, if any.
    pub doc: String,
    /// Where it was declared (for messages).
    pub origin: String,
}

impl Struct {
    /// `package.name`, or `name` without package.
    pub fn full_name(&self) -> String {
        if self.package.is_empty() { self.name.clone() } else { format!("{}.{}", self.package, self.name) }
    }

    /// The member with this name.
    pub fn member(&self, name: &str) -> Option<&Member> {
        self.members.iter().find(|m| m.name == name)
    }
}

/// A checked set of structs whose references all resolve.
#[derive(Debug, Clone)]
pub struct Schema {
    /// All structs, in file order.
    pub structs: Vec<Struct>,
}

impl Schema {
    /// Checks names, references, dimensions and recursion.
    pub fn new(structs: Vec<Struct>) -> Result<Self, ParseError> {
        let schema = Schema { structs };
        for (i, s) in schema.structs.iter().enumerate() {
            if schema.structs[..i].iter().any(|o| o.full_name() == s.full_name()) {
                return Err(ParseError::semantic(&s.origin, format!("struct {} declared twice", s.full_name())));
            }
            for (j, m) in s.members.iter().enumerate() {
                if let TypeRef::Struct(name) = &m.ty
                    && schema.get(name).is_none()
                {
                    return Err(ParseError::semantic(
                        &s.origin,
                        format!("{}.{}: unknown type {name}", s.full_name(), m.name),
                    ));
                }
                for d in &m.dims {
                    if let Dim::Var(len) = d {
                        let Some(k) = s.members[..j].iter().position(|o| &o.name == len) else {
                            return Err(ParseError::semantic(
                                &s.origin,
                                format!(
                                    "{}.{}: dimension {len} must be an integer member declared before it",
                                    s.full_name(),
                                    m.name
                                ),
                            ));
                        };
                        let o = &s.members[k];
                        let ok = o.dims.is_empty() && matches!(o.ty, TypeRef::Primitive(p) if p.is_integer());
                        if !ok {
                            return Err(ParseError::semantic(
                                &s.origin,
                                format!("{}.{}: dimension {len} is not a scalar integer member", s.full_name(), m.name),
                            ));
                        }
                    }
                }
            }
        }
        // A struct that contains itself by value (not through a variable-length array,
        // which becomes a `Vec`) has no finite encoding.
        for s in &schema.structs {
            let mut stack = vec![s.full_name()];
            schema.check_acyclic(s, &mut stack)?;
        }
        Ok(schema)
    }

    fn check_acyclic(&self, s: &Struct, stack: &mut Vec<String>) -> Result<(), ParseError> {
        for m in &s.members {
            let by_value = !m.dims.iter().any(|d| matches!(d, Dim::Var(_)));
            if let TypeRef::Struct(name) = &m.ty
                && by_value
            {
                if stack.contains(name) {
                    return Err(ParseError::semantic(
                        &s.origin,
                        format!("{} contains itself through {}", stack[0], stack.join(" -> ")),
                    ));
                }
                let inner = self.get(name).expect("references were resolved above");
                stack.push(name.clone());
                self.check_acyclic(inner, stack)?;
                stack.pop();
            }
        }
        Ok(())
    }

    /// The struct with this fully qualified name.
    pub fn get(&self, full_name: &str) -> Option<&Struct> {
        self.structs.iter().find(|s| s.full_name() == full_name)
    }
}
