//! Every table a user writes in a training config rejects a key it does not know, and the
//! error names that key: a misspelt setting is never silently ignored.

use egodrive_ppo::config::{Preset, TrainConfig};
use egodrive_ppo::imitation::ImitationConfig;

/// Dotted paths of every table in `t` (the root is "").
fn tables(t: &toml::Table, path: &str, out: &mut Vec<String>) {
    out.push(path.to_owned());
    for (k, v) in t {
        if let toml::Value::Table(inner) = v {
            let p = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
            tables(inner, &p, out);
        }
    }
}

fn table_at<'a>(root: &'a mut toml::Table, path: &str) -> &'a mut toml::Table {
    path.split('.').filter(|s| !s.is_empty()).fold(root, |t, k| match t.get_mut(k) {
        Some(toml::Value::Table(inner)) => inner,
        _ => panic!("no table {path}"),
    })
}

#[test]
fn a_misspelt_key_in_any_table_is_refused_by_name() {
    // Every section present: the quick preset has [dagger]; imitation is added.
    let mut cfg = TrainConfig::preset(Preset::Quick);
    cfg.imitation = Some(ImitationConfig::default());
    let root: toml::Table = toml::from_str(&toml::to_string(&cfg).expect("serialises")).expect("parses");
    let mut paths = Vec::new();
    tables(&root, "", &mut paths);
    for expected in ["", "ppo", "network", "sim", "limits", "dagger", "imitation"] {
        assert!(paths.iter().any(|p| p == expected), "table [{expected}] missing from {paths:?}");
    }
    for path in &paths {
        let mut bad = root.clone();
        table_at(&mut bad, path).insert("misspelt_setting".into(), toml::Value::Integer(1));
        let text = toml::to_string(&bad).expect("serialises");
        match TrainConfig::from_toml(&text) {
            Ok(_) => panic!("[{path}] accepted an unknown key"),
            Err(e) => assert!(e.to_string().contains("misspelt_setting"), "[{path}]: {e}"),
        }
    }
    assert!(paths.len() >= 10, "{paths:?}");
}
