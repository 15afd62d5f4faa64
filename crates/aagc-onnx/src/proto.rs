//! Small constructors for the ONNX protobuf messages (`tract_onnx::pb`) the exporter writes.

use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::tensor_proto::DataType;
use tract_onnx::pb::tensor_shape_proto::{Dimension, dimension};
use tract_onnx::pb::type_proto::{self, Value};
use tract_onnx::pb::{
    AttributeProto, GraphProto, NodeProto, OperatorSetIdProto, TensorProto, TensorShapeProto,
    TypeProto, ValueInfoProto,
};

/// One dimension of a declared tensor shape.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Dim {
    /// A fixed size.
    Fixed(usize),
    /// A symbolic size (`dim_param`), e.g. `"T"`.
    Symbol(&'static str),
}

/// A node `op_type(inputs) -> outputs` in the default domain.
pub fn node(op_type: &str, name: &str, inputs: &[&str], outputs: &[&str]) -> NodeProto {
    NodeProto {
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: outputs.iter().map(|s| s.to_string()).collect(),
        name: name.to_string(),
        op_type: op_type.to_string(),
        ..NodeProto::default()
    }
}

/// `node` with attributes.
pub fn node_with(
    op_type: &str,
    name: &str,
    inputs: &[&str],
    outputs: &[&str],
    attributes: Vec<AttributeProto>,
) -> NodeProto {
    NodeProto {
        attribute: attributes,
        ..node(op_type, name, inputs, outputs)
    }
}

/// An integer attribute.
///
/// # Panics
/// If `value` is 0: prost (proto3 rules) does not write a zero integer, and ONNX readers
/// (proto2 presence) would then see the attribute without a value. Leave the attribute out
/// where 0 is its default; choose non-zero codes otherwise.
pub fn attr_int(name: &str, value: i64) -> AttributeProto {
    assert!(
        value != 0,
        "attribute `{name}`: a zero integer would not be encoded"
    );
    AttributeProto {
        name: name.to_string(),
        r#type: AttributeType::Int as i32,
        i: value,
        ..AttributeProto::default()
    }
}

/// An integer-list attribute.
pub fn attr_ints(name: &str, values: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.to_string(),
        r#type: AttributeType::Ints as i32,
        ints: values.to_vec(),
        ..AttributeProto::default()
    }
}

/// A tensor attribute (e.g. `Constant.value`).
pub fn attr_tensor(name: &str, value: TensorProto) -> AttributeProto {
    AttributeProto {
        name: name.to_string(),
        r#type: AttributeType::Tensor as i32,
        t: Some(value),
        ..AttributeProto::default()
    }
}

/// A graph attribute (e.g. `Scan.body`).
pub fn attr_graph(name: &str, value: GraphProto) -> AttributeProto {
    AttributeProto {
        name: name.to_string(),
        r#type: AttributeType::Graph as i32,
        g: Some(value),
        ..AttributeProto::default()
    }
}

/// An attribute of a function-body node that takes the value of the calling node's attribute
/// `ref_attr_name` (of type `kind`).
pub fn attr_ref(name: &str, kind: AttributeType, ref_attr_name: &str) -> AttributeProto {
    AttributeProto {
        name: name.to_string(),
        r#type: kind as i32,
        ref_attr_name: ref_attr_name.to_string(),
        ..AttributeProto::default()
    }
}

/// A float32 tensor, little-endian `raw_data`, row-major.
pub fn tensor_f32(name: &str, shape: &[usize], values: &[f32]) -> TensorProto {
    TensorProto {
        dims: shape.iter().map(|&d| d as i64).collect(),
        data_type: DataType::Float as i32,
        name: name.to_string(),
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..TensorProto::default()
    }
}

/// An int64 tensor, little-endian `raw_data`.
pub fn tensor_i64(name: &str, shape: &[usize], values: &[i64]) -> TensorProto {
    TensorProto {
        dims: shape.iter().map(|&d| d as i64).collect(),
        data_type: DataType::Int64 as i32,
        name: name.to_string(),
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..TensorProto::default()
    }
}

/// A `Constant` node holding an int64 vector.
pub fn const_i64(output: &str, values: &[i64]) -> NodeProto {
    node_with(
        "Constant",
        output,
        &[],
        &[output],
        vec![attr_tensor(
            "value",
            tensor_i64("", &[values.len()], values),
        )],
    )
}

/// A `Constant` node holding an int64 scalar.
pub fn const_scalar_i64(output: &str, value: i64) -> NodeProto {
    node_with(
        "Constant",
        output,
        &[],
        &[output],
        vec![attr_tensor("value", tensor_i64("", &[], &[value]))],
    )
}

/// A float32 tensor type with an optional shape.
pub fn float_type(shape: Option<&[Dim]>) -> TypeProto {
    TypeProto {
        value: Some(Value::TensorType(type_proto::Tensor {
            elem_type: DataType::Float as i32,
            shape: shape.map(|dims| TensorShapeProto {
                dim: dims
                    .iter()
                    .map(|d| Dimension {
                        value: Some(match d {
                            Dim::Fixed(v) => dimension::Value::DimValue(*v as i64),
                            Dim::Symbol(s) => dimension::Value::DimParam(s.to_string()),
                        }),
                        ..Dimension::default()
                    })
                    .collect(),
            }),
        })),
        ..TypeProto::default()
    }
}

/// A float32 value declaration (graph input or output) with an optional shape.
pub fn float_value(name: &str, shape: Option<&[Dim]>, doc: &str) -> ValueInfoProto {
    ValueInfoProto {
        name: name.to_string(),
        r#type: Some(float_type(shape)),
        doc_string: doc.to_string(),
    }
}

/// An operator-set import.
pub fn opset(domain: &str, version: i64) -> OperatorSetIdProto {
    OperatorSetIdProto {
        domain: domain.to_string(),
        version,
    }
}

/// The float32 values of an initializer written by [`tensor_f32`] (or with `float_data`), with
/// its shape; `None` if it is not a float32 tensor with inline data.
pub fn read_f32(t: &TensorProto) -> Option<(Vec<usize>, Vec<f32>)> {
    if t.data_type != DataType::Float as i32 || !t.external_data.is_empty() {
        return None;
    }
    let shape: Vec<usize> = t
        .dims
        .iter()
        .map(|&d| usize::try_from(d).ok())
        .collect::<Option<_>>()?;
    let count = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d))?;
    let values: Vec<f32> = if !t.raw_data.is_empty() {
        t.raw_data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    } else {
        t.float_data.clone()
    };
    (values.len() == count).then_some((shape, values))
}
