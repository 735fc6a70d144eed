//! Recipes: the ordered, typed field lists that data packages are encoded by.

use crate::codec::{PackageType, SetupSlot, begin_package, check_name, finish_package};
use crate::error::CodecError;
use crate::types::{DataType, Value};
use crate::vars;

/// An ordered list of named, typed fields with the id the controller gave it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recipe {
    id: Option<u8>,
    names: Vec<String>,
    types: Vec<DataType>,
    data_len: usize,
}

impl Recipe {
    /// A recipe from names and types of equal count. `id` is `None` under protocol v1.
    pub fn new(id: Option<u8>, names: Vec<String>, types: Vec<DataType>) -> Result<Recipe, CodecError> {
        if names.len() != types.len() {
            return Err(CodecError::CountMismatch { expected: names.len(), actual: types.len() });
        }
        for name in &names {
            check_name(name)?;
        }
        let data_len = types.iter().map(|t| t.size()).sum();
        Ok(Recipe { id, names, types, data_len })
    }

    /// A recipe of controller outputs with types from the local variable table.
    pub fn outputs(id: Option<u8>, names: &[&str]) -> Result<Recipe, CodecError> {
        Self::from_table(id, names, vars::output_type)
    }

    /// A recipe of controller inputs with types from the local variable table.
    pub fn inputs(id: Option<u8>, names: &[&str]) -> Result<Recipe, CodecError> {
        Self::from_table(id, names, vars::input_type)
    }

    fn from_table(id: Option<u8>, names: &[&str], lookup: fn(&str) -> Option<DataType>) -> Result<Recipe, CodecError> {
        let types = names
            .iter()
            .map(|n| lookup(n).ok_or_else(|| CodecError::UnknownVariable((*n).to_owned())))
            .collect::<Result<Vec<_>, _>>()?;
        Recipe::new(id, names.iter().map(|n| (*n).to_owned()).collect(), types)
    }

    /// The recipe a setup reply describes: `NOT_FOUND` / `IN_USE` slots become
    /// [`CodecError::NotFound`] / [`CodecError::InUse`] naming the first such field; a
    /// slot count differing from the names is [`CodecError::CountMismatch`].
    pub fn from_setup_reply(
        recipe_id: Option<u8>,
        names: &[String],
        slots: &[SetupSlot],
    ) -> Result<Recipe, CodecError> {
        if names.len() != slots.len() {
            return Err(CodecError::CountMismatch { expected: names.len(), actual: slots.len() });
        }
        let mut types = Vec::with_capacity(slots.len());
        for (name, slot) in names.iter().zip(slots) {
            match slot {
                SetupSlot::Type(t) => types.push(*t),
                SetupSlot::NotFound => return Err(CodecError::NotFound(name.clone())),
                SetupSlot::InUse => return Err(CodecError::InUse(name.clone())),
            }
        }
        Recipe::new(recipe_id, names.to_vec(), types)
    }

    /// The controller's id (`None` under protocol v1).
    pub fn id(&self) -> Option<u8> {
        self.id
    }

    /// Field names in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Field types in order.
    pub fn types(&self) -> &[DataType] {
        &self.types
    }

    /// Number of fields.
    pub fn len(&self) -> usize {
        self.types.len()
    }

    /// Whether the recipe has no fields.
    pub fn is_empty(&self) -> bool {
        self.types.is_empty()
    }

    /// Bytes of the values (data package payload after the recipe id).
    pub fn data_len(&self) -> usize {
        self.data_len
    }

    /// Bytes of a whole data package: header, id (v2) and values.
    pub fn package_len(&self) -> usize {
        3 + usize::from(self.id.is_some()) + self.data_len
    }

    /// The position of a field.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Decodes the values (payload after the recipe id), which must be exactly
    /// [`data_len`](Self::data_len) bytes.
    pub fn decode(&self, values: &[u8]) -> Result<Vec<Value>, CodecError> {
        let mut out = Vec::with_capacity(self.types.len());
        self.decode_into(values, &mut out)?;
        Ok(out)
    }

    /// As [`decode`](Self::decode), into `out` (cleared first; no allocation once `out`
    /// has the capacity).
    pub fn decode_into(&self, values: &[u8], out: &mut Vec<Value>) -> Result<(), CodecError> {
        out.clear();
        if values.len() != self.data_len {
            return Err(CodecError::SizeMismatch {
                what: "data package values",
                expected: self.data_len,
                actual: values.len(),
            });
        }
        let mut pos = 0;
        for ty in &self.types {
            let v = values.get(pos..).and_then(|b| Value::decode(*ty, b)).ok_or(CodecError::Truncated {
                what: "data package values",
                needed: pos + ty.size(),
                available: values.len(),
            })?;
            out.push(v);
            pos += ty.size();
        }
        Ok(())
    }

    /// Appends a whole data package (header, recipe id when the recipe has one, values).
    /// Each value must have its field's type.
    pub fn encode(&self, values: &[Value], out: &mut Vec<u8>) -> Result<(), CodecError> {
        if values.len() != self.types.len() {
            return Err(CodecError::CountMismatch { expected: self.types.len(), actual: values.len() });
        }
        for ((value, ty), name) in values.iter().zip(&self.types).zip(&self.names) {
            if value.data_type() != *ty {
                return Err(CodecError::TypeMismatch { field: name.clone(), expected: *ty, actual: value.data_type() });
            }
        }
        out.reserve(self.package_len());
        let start = begin_package(out, PackageType::DataPackage);
        if let Some(id) = self.id {
            out.push(id);
        }
        for value in values {
            value.encode(out);
        }
        finish_package(out, start)
    }
}
