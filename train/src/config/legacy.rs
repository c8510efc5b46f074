//! Configs saved before `[model]` became one network's table: their `[model]` held PanosterK's keys (with an
//! optional `arch`) whatever the network, and PanosterS's keys stood in a `[salsanext]` table. A checkpoint or
//! run folder of that form is read as the same network; a user's file of that form is refused with the
//! conversion, since its keys would otherwise silently size the wrong network.

use crate::error::{Result, TrainError};

/// Rewrites a saved config of the old form into the current one, in place; a current one is left as it is.
pub(crate) fn upgrade(t: &mut toml::Table) {
    let Some(toml::Value::Table(mut salsanext)) = t.remove("salsanext") else {
        return;
    };
    let Some(toml::Value::Table(model)) = t.get_mut("model") else {
        return;
    };
    let arch = model.get("arch").and_then(|a| a.as_str()).unwrap_or("kpconv").to_string();
    if arch == "salsanext" {
        salsanext.insert("arch".into(), toml::Value::String(arch));
        *model = salsanext;
    } else {
        model.insert("arch".into(), toml::Value::String(arch));
    }
}

/// Refuses a user's file with a `[salsanext]` table, saying where its keys go now.
pub(crate) fn refuse_salsanext_table(t: &toml::Table) -> Result<()> {
    if t.contains_key("salsanext") {
        return Err(TrainError::config(
            "salsanext",
            "is no longer a table of its own: PanosterS's keys go in [model] with arch = \"salsanext\" (start from \
             `panoster train --preset tiny-s --dry-run`), and a PanosterK config has none of them",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::config::TrainConfig;
    use std::path::Path;

    /// `preset`'s current config written in the old form: PanosterK's `[model]` keys beside a `[salsanext]`
    /// table, the `[model]` of a PanosterS config being the paper's PanosterK.
    fn old_form(preset: &str) -> String {
        let cfg = TrainConfig::preset(preset).unwrap();
        let mut t = toml::Table::try_from(&cfg).unwrap();
        let model = t.remove("model").unwrap();
        let (kpconv, salsanext) = match cfg.model {
            model::ModelConfig::Kpconv(_) => (model, toml::Value::try_from(model::SalsaNextConfig::paper()).unwrap()),
            model::ModelConfig::Salsanext(_) => {
                let mut k = toml::Table::try_from(model::PanosterConfig::paper()).unwrap();
                k.insert("arch".into(), "salsanext".into());
                let mut s = model.as_table().unwrap().clone();
                s.remove("arch");
                (toml::Value::Table(k), toml::Value::Table(s))
            }
        };
        t.insert("model".into(), kpconv);
        t.insert("salsanext".into(), salsanext);
        toml::to_string(&t).unwrap()
    }

    #[test]
    fn an_old_checkpoint_config_reads_as_the_same_network() {
        for preset in ["tiny", "tiny-s", "paper-s"] {
            let old = old_form(preset);
            assert!(old.contains("[salsanext]"), "{old}");
            let read = TrainConfig::from_toml(&old, Path::new("old.toml")).unwrap();
            assert_eq!(read, TrainConfig::preset(preset).unwrap(), "{preset}");
        }
        // Configs saved before `arch` existed have none: PanosterK.
        let old = old_form("tiny").replace("arch = \"kpconv\"\n", "");
        assert!(!old.contains("arch"));
        assert_eq!(TrainConfig::from_toml(&old, Path::new("old.toml")).unwrap(), TrainConfig::preset("tiny").unwrap());
    }

    #[test]
    fn a_user_file_with_a_salsanext_table_is_refused_with_the_conversion() {
        let text = "preset = \"tiny-s\"\n[salsanext]\nwidth = 1024\n";
        let e = TrainConfig::resolve(None, Some((text, Path::new("mine.toml")))).unwrap_err().to_string();
        assert!(e.contains("mine.toml") && e.contains("salsanext") && e.contains("[model]"), "{e}");
    }
}
