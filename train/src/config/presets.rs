//! The presets, as data: `presets/<name>.toml` in the repository, embedded in the binary. Each file holds
//! every key, each under a comment line saying why it has its value; the measured figures behind them are
//! in `docs/results.md`. [`annotated`] is what `panoster train --dry-run` prints: the preset file with the
//! values in force, those that differ from the preset marked.

use super::TrainConfig;
use crate::error::{Result, TrainError};
use std::fmt::Write as _;
use std::path::PathBuf;

/// The preset `panoster train` uses when none is named.
pub(crate) const DEFAULT: &str = "tiny";

/// Every preset: its name and the text of its file.
pub(crate) const PRESETS: [(&str, &str); 5] = [
    ("tiny", include_str!("../../../presets/tiny.toml")),
    ("paper", include_str!("../../../presets/paper.toml")),
    ("tiny-s", include_str!("../../../presets/tiny-s.toml")),
    ("paper-s", include_str!("../../../presets/paper-s.toml")),
    ("tiny-real", include_str!("../../../presets/tiny-real.toml")),
];

/// The text of preset `name`; an unknown name is an error listing the presets.
pub(crate) fn text(name: &str) -> Result<&'static str> {
    PRESETS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t).ok_or_else(|| {
        let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
        TrainError::config("preset", format!("{name:?} is not a preset ({})", names.join(", ")))
    })
}

/// Where preset `name` lives in the repository (for messages).
pub(crate) fn path(name: &str) -> PathBuf {
    PathBuf::from("presets").join(format!("{name}.toml"))
}

/// The value of `key` in `table` (the top level when `None`) of `t`.
fn lookup<'a>(t: &'a toml::Table, table: Option<&str>, key: &str) -> Option<&'a toml::Value> {
    match table {
        None => t.get(key),
        Some(name) => t.get(name)?.as_table()?.get(key),
    }
}

/// The file of `cfg`'s preset with `cfg`'s values: every line as the file has it, but a value that `cfg`
/// changes is written as `cfg` has it, marked with the preset's. A config whose preset is not embedded
/// (a run saved by another version) is written plainly.
pub(crate) fn annotated(cfg: &TrainConfig) -> Result<String> {
    let Ok(text) = self::text(&cfg.preset) else {
        return cfg.to_toml();
    };
    let file: toml::Table = toml::from_str(text).map_err(|e| TrainError::toml(path(&cfg.preset), e))?;
    let resolved = toml::Table::try_from(cfg)?;
    let mut out = String::new();
    let mut table: Option<String> = None;
    for line in text.lines() {
        let t = line.trim();
        if let Some(name) = t.strip_prefix('[').and_then(|t| t.strip_suffix(']')) {
            table = Some(name.to_string());
        } else if let Some((key, _)) = t.split_once(" = ").filter(|_| !t.starts_with('#')) {
            let (was, now) = (lookup(&file, table.as_deref(), key), lookup(&resolved, table.as_deref(), key));
            if let (Some(was), Some(now)) = (was, now) {
                if was != now {
                    let _ = writeln!(out, "{key} = {now}  # changed: the preset has {was}");
                    continue;
                }
            }
        }
        let _ = writeln!(out, "{line}");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;
    use std::path::Path;

    /// `table.key` of every value of `t`.
    fn keys(t: &toml::Table) -> BTreeSet<String> {
        let mut out = BTreeSet::new();
        for (k, v) in t {
            match v.as_table() {
                Some(inner) => out.extend(inner.keys().map(|i| format!("{k}.{i}"))),
                None => {
                    out.insert(k.clone());
                }
            }
        }
        out
    }

    #[test]
    fn every_preset_is_complete_valid_and_says_why() {
        for (name, text) in PRESETS {
            let cfg = TrainConfig::preset(name).unwrap();
            assert_eq!(cfg.preset, name);
            cfg.validate().unwrap();
            // Every key of the config is written out: nothing is left to a default.
            let file: toml::Table = toml::from_str(text).unwrap();
            assert_eq!(keys(&file), keys(&toml::Table::try_from(&cfg).unwrap()), "{name}");
            // A comment line above every value.
            let lines: Vec<&str> = text.lines().collect();
            for (i, l) in lines.iter().enumerate().filter(|(_, l)| l.contains(" = ") && !l.starts_with('#')) {
                assert!(i > 0 && lines[i - 1].starts_with("# "), "{name}.toml line {}: no why above '{l}'", i + 1);
            }
        }
        assert_eq!(TrainConfig::preset("paper").unwrap().model.parameter_count(), 22_562_767);
        assert_eq!(TrainConfig::preset("tiny").unwrap().model.parameter_count(), 335_419);
        let e = TrainConfig::preset("huge").unwrap_err().to_string();
        assert!(e.contains("huge") && e.contains("tiny, paper, tiny-s, paper-s, tiny-real"), "{e}");
    }

    #[test]
    fn the_annotated_preset_is_the_config_in_force() {
        let p = Path::new("my.toml");
        let cfg = TrainConfig::resolve(Some("tiny-s"), Some(("[run]\nsteps = 60\n[optim]\nlr = 0.5\n", p))).unwrap();
        let text = annotated(&cfg).unwrap();
        assert!(text.contains("steps = 60  # changed: the preset has 3600"), "{text}");
        assert!(text.contains("lr = 0.5  # changed: the preset has 0.1"), "{text}");
        assert_eq!(text.matches("# changed").count(), 2);
        assert_eq!(TrainConfig::from_toml(&text, p).unwrap(), cfg);
        let plain = TrainConfig::preset("paper").unwrap();
        assert_eq!(annotated(&plain).unwrap(), super::text("paper").unwrap());
    }
}
