//! The model with every `ai.aagc::AagcLstm` node replaced by its function body (standard ops
//! only, no model-local functions): for converters and runtimes that do not read ONNX
//! functions (`onnx.version_converter` drops them, older runtimes refuse them). `aagc export
//! --inline` writes it.
//!
//! Each call's body nodes are copied with every value name the body defines prefixed by the
//! node's name (`<node>/<name>`, recursively into the `Scan` body, so names stay unique and
//! the body's references to its enclosing scope keep pointing at the renamed values); the
//! function's formal inputs and outputs become the node's actual ones; attributes that refer to
//! the node's attributes (`ref_attr_name`) take the node's values. Our runtime does not load the
//! result (it reads the custom op); onnxruntime gives the same outputs as for the original
//! (tested in `bindings/python/tests/test_onnx_crosscheck.py`).

use std::collections::HashMap;

use tract_onnx::pb::{AttributeProto, FunctionProto, GraphProto, ModelProto, NodeProto};

use crate::error::{OnnxError, Result};
use crate::op::{DOMAIN, OP_TYPE};

/// `model` with its `AagcLstm` calls inlined, the function and the `ai.aagc` opset removed.
///
/// # Errors
/// A call of an `ai.aagc` op the model holds no function for, or that passes an attribute
/// reference it does not set.
pub fn inline_functions(model: &ModelProto) -> Result<ModelProto> {
    let mut out = model.clone();
    let functions: HashMap<(String, String), FunctionProto> = model
        .functions
        .iter()
        .map(|f| {
            (
                (
                    f.domain.clone().unwrap_or_default(),
                    f.name.clone().unwrap_or_default(),
                ),
                f.clone(),
            )
        })
        .collect();
    let graph = out
        .graph
        .as_mut()
        .ok_or_else(|| OnnxError::Graph("the model has no graph".into()))?;
    let mut nodes = Vec::with_capacity(graph.node.len());
    for n in &graph.node {
        if n.domain != DOMAIN {
            nodes.push(n.clone());
            continue;
        }
        let f = functions
            .get(&(n.domain.clone(), n.op_type.clone()))
            .ok_or_else(|| {
                OnnxError::Graph(format!(
                    "node `{}` calls {}::{} and the model holds no function for it",
                    n.name, n.domain, n.op_type
                ))
            })?;
        nodes.extend(expand(n, f)?);
    }
    graph.node = nodes;
    out.functions.clear();
    out.opset_import.retain(|o| o.domain != DOMAIN);
    Ok(out)
}

/// The body of `f` for the call `call`.
fn expand(call: &NodeProto, f: &FunctionProto) -> Result<Vec<NodeProto>> {
    let prefix = if call.name.is_empty() {
        format!(
            "{OP_TYPE}_{}",
            call.output.first().map_or("", String::as_str)
        )
    } else {
        call.name.clone()
    };
    let mut map: HashMap<String, String> = HashMap::new();
    for (i, formal) in f.input.iter().enumerate() {
        map.insert(
            formal.clone(),
            call.input.get(i).cloned().unwrap_or_default(),
        );
    }
    for (i, formal) in f.output.iter().enumerate() {
        let actual = call.output.get(i).cloned().unwrap_or_default();
        // An omitted output still needs a (unique, unused) name inside the body.
        let actual = if actual.is_empty() {
            format!("{prefix}/{formal}")
        } else {
            actual
        };
        map.insert(formal.clone(), actual);
    }
    let attrs: HashMap<&str, &AttributeProto> = call
        .attribute
        .iter()
        .map(|a| (a.name.as_str(), a))
        .collect();
    f.node
        .iter()
        .map(|n| rename_node(n, &prefix, &map, &attrs))
        .collect()
}

fn rename(name: &str, prefix: &str, map: &HashMap<String, String>) -> String {
    if name.is_empty() {
        return String::new();
    }
    map.get(name)
        .cloned()
        .unwrap_or_else(|| format!("{prefix}/{name}"))
}

fn rename_node(
    n: &NodeProto,
    prefix: &str,
    map: &HashMap<String, String>,
    attrs: &HashMap<&str, &AttributeProto>,
) -> Result<NodeProto> {
    let mut out = n.clone();
    out.name = format!("{prefix}/{}", n.name);
    out.input = n.input.iter().map(|s| rename(s, prefix, map)).collect();
    out.output = n.output.iter().map(|s| rename(s, prefix, map)).collect();
    out.attribute = n
        .attribute
        .iter()
        .map(|a| {
            let mut a = if a.ref_attr_name.is_empty() {
                a.clone()
            } else {
                let mut given = (*attrs.get(a.ref_attr_name.as_str()).ok_or_else(|| {
                    OnnxError::Graph(format!(
                        "node `{prefix}` does not set attribute `{}` its body refers to",
                        a.ref_attr_name
                    ))
                })?)
                .clone();
                given.name = a.name.clone();
                given
            };
            if let Some(g) = a.g.as_mut() {
                *g = rename_graph(g, prefix, map, attrs)?;
            }
            for g in &mut a.graphs {
                *g = rename_graph(g, prefix, map, attrs)?;
            }
            Ok(a)
        })
        .collect::<Result<_>>()?;
    Ok(out)
}

fn rename_graph(
    g: &GraphProto,
    prefix: &str,
    map: &HashMap<String, String>,
    attrs: &HashMap<&str, &AttributeProto>,
) -> Result<GraphProto> {
    let mut out = g.clone();
    out.node = g
        .node
        .iter()
        .map(|n| rename_node(n, prefix, map, attrs))
        .collect::<Result<_>>()?;
    for v in out
        .input
        .iter_mut()
        .chain(&mut out.output)
        .chain(&mut out.value_info)
    {
        v.name = rename(&v.name, prefix, map);
    }
    for t in &mut out.initializer {
        t.name = rename(&t.name, prefix, map);
    }
    Ok(out)
}
