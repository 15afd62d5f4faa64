//! Inlining of model-local ONNX functions, so that tract can run a model's `AagcLstm` calls
//! through their function bodies (standard ops around a `Scan`) instead of the native kernel:
//! the second, independent implementation of [`crate::Kernel`].
//!
//! Each call node is replaced by the function's body nodes with every name renamed: formal
//! inputs and outputs to the call's actual names (an omitted output gets a private name),
//! every other body value to `{call}/{name}`; references to outer values from subgraphs
//! (the `Scan` body reads `Wh`, `A`, `Bk`) are renamed alike, and attributes that refer to
//! the call's attributes (`ref_attr_name`) take the call's value.

use std::collections::HashMap;

use aagc_onnx::pb::{AttributeProto, FunctionProto, GraphProto, ModelProto, NodeProto};

/// `model` with every call of a model-local function replaced by the function's body, and no
/// functions left. Errors name the call node.
pub fn inline_functions(model: &ModelProto) -> Result<ModelProto, String> {
    let mut out = model.clone();
    let functions = std::mem::take(&mut out.functions);
    let Some(graph) = out.graph.as_mut() else {
        return Err("the model has no graph".into());
    };
    let mut nodes = Vec::with_capacity(graph.node.len());
    for call in graph.node.drain(..) {
        let f = functions.iter().find(|f| {
            f.name.as_deref() == Some(&call.op_type) && f.domain.as_deref() == Some(&call.domain)
        });
        match f {
            Some(f) => nodes.extend(expand_call(f, &call)?),
            None => nodes.push(call),
        }
    }
    graph.node = nodes;
    Ok(out)
}

fn expand_call(f: &FunctionProto, call: &NodeProto) -> Result<Vec<NodeProto>, String> {
    let prefix = if call.name.is_empty() {
        call.output.first().cloned().unwrap_or_default()
    } else {
        call.name.clone()
    };
    let mut map: HashMap<String, String> = HashMap::new();
    for (i, formal) in f.input.iter().enumerate() {
        match call.input.get(i).filter(|s| !s.is_empty()) {
            Some(actual) => map.insert(formal.clone(), actual.clone()),
            None => {
                return Err(format!(
                    "node `{}`: function input `{formal}` is not given",
                    call.name
                ));
            }
        };
    }
    for (i, formal) in f.output.iter().enumerate() {
        let actual = match call.output.get(i).filter(|s| !s.is_empty()) {
            Some(a) => a.clone(),
            None => format!("{prefix}/{formal}"),
        };
        map.insert(formal.clone(), actual);
    }
    for n in &f.node {
        for o in n.output.iter().filter(|o| !o.is_empty()) {
            map.entry(o.clone())
                .or_insert_with(|| format!("{prefix}/{o}"));
        }
    }
    let mut body = Vec::with_capacity(f.node.len());
    for n in &f.node {
        let mut n = n.clone();
        for name in n.input.iter_mut().chain(n.output.iter_mut()) {
            if name.is_empty() {
                continue;
            }
            *name = map
                .get(name.as_str())
                .cloned()
                .ok_or_else(|| format!("node `{}`: unknown value `{name}`", call.name))?;
        }
        n.name = format!("{prefix}/{}", n.name);
        let mut attrs = Vec::with_capacity(n.attribute.len());
        for a in n.attribute.drain(..) {
            attrs.push(resolve_attribute(a, call, &map)?);
        }
        n.attribute = attrs;
        body.push(n);
    }
    Ok(body)
}

fn resolve_attribute(
    mut a: AttributeProto,
    call: &NodeProto,
    map: &HashMap<String, String>,
) -> Result<AttributeProto, String> {
    if !a.ref_attr_name.is_empty() {
        let given = call
            .attribute
            .iter()
            .find(|c| c.name == a.ref_attr_name)
            .ok_or_else(|| {
                format!(
                    "node `{}`: attribute `{}` is not given",
                    call.name, a.ref_attr_name
                )
            })?;
        return Ok(AttributeProto {
            name: a.name,
            ..given.clone()
        });
    }
    if let Some(g) = a.g.as_mut() {
        rename_outer(g, map);
    }
    for g in &mut a.graphs {
        rename_outer(g, map);
    }
    Ok(a)
}

/// Renames, inside a subgraph, the references to values of the enclosing function body.
fn rename_outer(g: &mut GraphProto, map: &HashMap<String, String>) {
    for n in &mut g.node {
        for name in &mut n.input {
            if let Some(m) = map.get(name.as_str()) {
                *name = m.clone();
            }
        }
        for a in &mut n.attribute {
            if let Some(sub) = a.g.as_mut() {
                rename_outer(sub, map);
            }
        }
    }
}
