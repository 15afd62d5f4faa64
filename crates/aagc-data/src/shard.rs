//! The dataset shard format: safetensors shards + `manifest.json` (being written).
