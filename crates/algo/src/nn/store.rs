//! Trained networks as SafeTensors bytes (burn-store), so any SafeTensors reader (Python's
//! `safetensors`, PyTorch) can open them. Bytes only: writing them to disk is the caller's job.
//! Tensor names are the module paths, e.g. `subtasks.2.stop.layers.0.weight`.

use burn::module::Module;
use burn::store::{ModuleSnapshot, SafetensorsStore};

use super::policy::{SubPolicy, SubPolicyConfig};
use crate::{AlgoError, Result};

/// One sub-policy per sub-task, saved together.
#[derive(Module, Debug)]
pub struct PolicySet {
    pub subtasks: Vec<SubPolicy>,
}

/// `module`'s tensors and `metadata` (string pairs in the file header) as SafeTensors bytes.
pub fn to_safetensors<M: Module>(module: &M, metadata: &[(String, String)]) -> Result<Vec<u8>> {
    let mut store = SafetensorsStore::from_bytes(None);
    for (k, v) in metadata {
        store = store.metadata(k.clone(), v.clone());
    }
    let saving = |source| AlgoError::Store {
        context: "saving the weights",
        source,
    };
    module.save_into(&mut store).map_err(saving)?;
    let bytes = store.get_bytes().map_err(saving)?;
    with_sorted_metadata(&bytes)
}

/// `bytes` with the header's `__metadata__` entries in key order. The `safetensors` crate
/// writes them from a `HashMap`, whose order changes from one map to the next (and from one
/// process to the next), so the same weights gave different bytes, and a cached stage's output
/// would differ between runs. The tensor entries and the data are kept as they are. Its errors
/// say that the weights were being saved.
fn with_sorted_metadata(bytes: &[u8]) -> Result<Vec<u8>> {
    type Object = serde_json::Map<String, serde_json::Value>;
    let short = || AlgoError::weights("saving the weights: the SafeTensors header is cut short");
    let len_bytes: [u8; 8] = bytes.get(..8).and_then(|b| b.try_into().ok()).ok_or_else(short)?;
    let len = usize::try_from(u64::from_le_bytes(len_bytes)).map_err(|_| short())?;
    let header = bytes.get(8..8 + len).ok_or_else(short)?;
    let mut entries: Object = serde_json::from_slice(header).map_err(|source| AlgoError::Json {
        context: "saving the weights: the SafeTensors header is not JSON",
        source,
    })?;
    if let Some(serde_json::Value::Object(metadata)) = entries.get_mut("__metadata__") {
        let mut pairs: Vec<(String, serde_json::Value)> = std::mem::take(metadata).into_iter().collect();
        pairs.sort_by(|a, b| a.0.cmp(&b.0));
        metadata.extend(pairs);
    }
    let mut header = serde_json::to_vec(&entries).map_err(|source| AlgoError::Json {
        context: "saving the weights",
        source,
    })?;
    // The data starts 8-aligned, as the format asks: pad the header with spaces.
    header.resize(header.len().div_ceil(8) * 8, b' ');
    let mut out = Vec::with_capacity(8 + header.len() + bytes.len() - 8 - len);
    out.extend_from_slice(&(header.len() as u64).to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&bytes[8 + len..]);
    Ok(out)
}

/// Load SafeTensors bytes into `module`, which must have exactly the saved shapes and names.
pub fn load_safetensors<M: Module>(module: &mut M, bytes: Vec<u8>) -> Result<()> {
    let mut store = SafetensorsStore::from_bytes(Some(bytes));
    let result = module.load_from(&mut store).map_err(|source| AlgoError::Store {
        context: "the weights do not fit the model",
        source,
    })?;
    if !result.errors.is_empty() || !result.missing.is_empty() {
        return Err(AlgoError::weights(format!(
            "the weights do not fit the model: {} tensors missing, errors: {:?}",
            result.missing.len(),
            result.errors
        )));
    }
    Ok(())
}

/// `n` sub-policies of shape `cfg` with the weights in `bytes`.
pub fn load_policies(bytes: Vec<u8>, cfg: &SubPolicyConfig, n: usize) -> Result<Vec<SubPolicy>> {
    let device = super::cpu();
    // The initial weights are overwritten, but drawing them takes numbers from the one random
    // stream, so it takes its turn like any seeded work (see `seeded`).
    let mut set = PolicySet {
        subtasks: super::seeded(&device, 0, || {
            (0..n).map(|_| cfg.init(&device)).collect::<Result<_, _>>()
        })?,
    };
    load_safetensors(&mut set, bytes)?;
    Ok(set.subtasks)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::mlp::Nonlinearity;
    use crate::nn::policy::ActionSpace;

    fn cfg(hidden: usize) -> SubPolicyConfig {
        SubPolicyConfig {
            state_dim: 3,
            action: ActionSpace::Continuous { dim: 2, scale: 0.1 },
            action_hidden: vec![hidden],
            stop_hidden: vec![hidden],
            nonlinearity: Nonlinearity::Tanh,
            stop_dropout: 0.0,
        }
    }

    #[test]
    fn saved_policies_load_back_to_the_same_predictions() {
        let device = crate::nn::cpu();
        let policies: Vec<SubPolicy> =
            crate::nn::seeded(&device, 4, || (0..2).map(|_| cfg(5).init(&device).unwrap()).collect());
        let set = PolicySet { subtasks: policies };
        let bytes = to_safetensors(&set, &[("lfdpipe.method".into(), "taco".into())]).unwrap();
        // A plain SafeTensors file: an 8-byte header length, then JSON naming our tensors.
        let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let header = std::str::from_utf8(&bytes[8..8 + header_len]).unwrap();
        assert!(header.contains("subtasks.1.stop.layers.0.weight"), "{header}");
        assert!(header.contains("\"lfdpipe.method\":\"taco\""), "{header}");
        let loaded = load_policies(bytes.clone(), &cfg(5), 2).unwrap();
        let states = [0.1f32, -0.2, 0.3, 1.0, 0.5, -0.5];
        for (a, b) in set.subtasks.iter().zip(&loaded) {
            assert_eq!(a.predict(&states, 3).unwrap(), b.predict(&states, 3).unwrap());
        }
        assert!(load_policies(bytes, &cfg(6), 2).is_err(), "other shapes are refused");
    }

    #[test]
    fn the_same_weights_give_the_same_bytes_whatever_the_metadata_map_order() {
        let device = crate::nn::cpu();
        let set = PolicySet {
            subtasks: crate::nn::seeded(&device, 4, || vec![cfg(3).init(&device).unwrap()]),
        };
        let meta: Vec<(String, String)> = ["b", "a", "d", "c"]
            .iter()
            .map(|k| (k.to_string(), "v".into()))
            .collect();
        // Each save builds a fresh hash map of 7 entries (with burn's 3): 21 saves in one
        // order by chance, without the sorting, is vanishingly unlikely.
        let first = to_safetensors(&set, &meta).unwrap();
        for _ in 0..20 {
            assert_eq!(to_safetensors(&set, &meta).unwrap(), first);
        }
        let header_len = u64::from_le_bytes(first[..8].try_into().unwrap()) as usize;
        assert_eq!((8 + header_len) % 8, 0, "the data starts 8-aligned");
        let header = std::str::from_utf8(&first[8..8 + header_len]).unwrap();
        assert!(
            header.starts_with(r#"{"__metadata__":{"a":"v","b":"v","c":"v","d":"v","format":"safetensors","#),
            "{header}"
        );
        let mut loaded = PolicySet {
            subtasks: crate::nn::seeded(&device, 5, || vec![cfg(3).init(&device).unwrap()]),
        };
        load_safetensors(&mut loaded, first).unwrap();
        let states = [0.1f32, -0.2, 0.3];
        assert_eq!(
            set.subtasks[0].predict(&states, 3).unwrap(),
            loaded.subtasks[0].predict(&states, 3).unwrap()
        );
    }
}
