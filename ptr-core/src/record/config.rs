//! Model configs as serde structs saved as JSON beside the weights (`model.safetensors` ->
//! `model.json`), written atomically, and the one JSON config parser every config reader uses.
//!
//! A config read back is checked as strictly as the struct allows: a wrong-typed value and a missing
//! field are errors naming the file and the key path (`encoder.d_model`); structs a user writes carry
//! `#[serde(deny_unknown_fields)]`, so a misspelt key is an error too instead of a silent default.

use super::error::RecordError;
use super::host::write_atomic;
use super::keymap::KeyMap;
use super::module_io::{load_module, save_module, LoadOptions};
use crate::backend::Backend;
use crate::nn::Module;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where the config of a weights file lives: the same path with a `.json` extension.
pub fn config_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

/// Writes `config` as pretty JSON (atomically).
pub fn save_config<C: Serialize>(config: &C, path: impl AsRef<Path>) -> Result<(), RecordError> {
    let path = path.as_ref();
    let json = serde_json::to_string_pretty(config).map_err(|e| RecordError::Json {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    write_atomic(path, json.as_bytes())
}

/// Reads a JSON config (see [`parse_config`]).
pub fn load_config<C: DeserializeOwned>(path: impl AsRef<Path>) -> Result<C, RecordError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_config(&text, path)
}

/// Parses JSON text into `C`; `source` names where the text came from in errors, which also name
/// the key path of the value that failed (`RecordError::Config`).
pub fn parse_config<C: DeserializeOwned>(text: &str, source: &Path) -> Result<C, RecordError> {
    let error = |key: String, msg: String| RecordError::Config {
        path: source.to_path_buf(),
        key: if key == "." {
            "(top level)".into()
        } else {
            key
        },
        msg,
    };
    let de = &mut serde_json::Deserializer::from_str(text);
    let c = serde_path_to_error::deserialize(&mut *de)
        .map_err(|e| error(e.path().to_string(), e.into_inner().to_string()))?;
    // Trailing characters after the value (serde_json::from_str rejects them too).
    de.end().map_err(|e| error(".".into(), e.to_string()))?;
    Ok(c)
}

/// Saves the weights at `weights` and the config beside them (`config_path(weights)`).
pub fn save_with_config<B: Backend, M: Module<B>, C: Serialize>(
    module: &M,
    config: &C,
    weights: impl AsRef<Path>,
) -> Result<(), RecordError> {
    let weights = weights.as_ref();
    save_config(config, config_path(weights))?;
    save_module(module, weights, BTreeMap::new())
}

/// Reads the config beside `weights`, builds the module with `build`, and loads the weights
/// strictly.
pub fn load_with_config<B: Backend, M: Module<B>, C: DeserializeOwned>(
    weights: impl AsRef<Path>,
    build: impl FnOnce(&C) -> M,
) -> Result<(C, M), RecordError> {
    let weights = weights.as_ref();
    let config: C = load_config(config_path(weights))?;
    let mut module = build(&config);
    load_module(&mut module, weights, &KeyMap::new(), LoadOptions::strict())?;
    Ok((config, module))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, PartialEq, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        d_model: usize,
        #[serde(default)]
        optional: bool,
    }

    #[derive(Debug, PartialEq, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        name: String,
        layers: Vec<Inner>,
    }

    fn err(text: &str) -> (String, String) {
        match parse_config::<Outer>(text, Path::new("cfg/model.json")) {
            Err(RecordError::Config { path, key, msg }) => {
                assert_eq!(path, Path::new("cfg/model.json"));
                (key, msg)
            }
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn good_config_parses_with_optional_keys_omitted() {
        let c: Outer = parse_config(
            r#"{"name": "a", "layers": [{"d_model": 4}, {"d_model": 8, "optional": true}]}"#,
            Path::new("x.json"),
        )
        .unwrap();
        assert_eq!(
            c.layers[1],
            Inner {
                d_model: 8,
                optional: true
            }
        );
        assert!(!c.layers[0].optional);
    }

    #[test]
    fn wrong_type_names_the_key_path() {
        let (key, msg) = err(r#"{"name": "a", "layers": [{"d_model": 4}, {"d_model": "8"}]}"#);
        assert_eq!(key, "layers[1].d_model");
        assert!(msg.contains("invalid type"), "{msg}");
    }

    #[test]
    fn missing_and_unknown_keys_name_the_key() {
        let (key, msg) = err(r#"{"name": "a", "layers": [{}]}"#);
        assert_eq!(key, "layers[0]");
        assert!(msg.contains("missing field `d_model`"), "{msg}");
        let (key, msg) = err(r#"{"name": "a", "layers": [{"d_model": 4, "optinal": true}]}"#);
        assert!(key.starts_with("layers[0]"), "{key}");
        assert!(msg.contains("unknown field `optinal`"), "{msg}");
        let (key, msg) = err(r#"{"nmae": "a", "layers": []}"#);
        assert!(msg.contains("unknown field `nmae`"), "{key}: {msg}");
    }

    #[test]
    fn syntax_errors_and_trailing_text_are_errors() {
        let (_, msg) = err(r#"{"name": "a", "layers": [}"#);
        assert!(msg.contains("line 1"), "{msg}");
        let (key, msg) = err(r#"{"name": "a", "layers": []} extra"#);
        assert_eq!(key, "(top level)");
        assert!(msg.contains("trailing characters"), "{msg}");
    }

    #[test]
    fn the_message_names_file_and_key() {
        let e = parse_config::<Outer>(r#"{"name": 3, "layers": []}"#, Path::new("m.json"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("m.json: ") && e.contains("`name`"), "{e}");
    }
}
