//! The total Panoster loss of one scan: `w_sem (wCE + Lovász) + w_imp L_imp + w_fr L_fr`, with the
//! paper's weights 0.7, 0.2 and 0.05 (docs/decisions.md item 3 reads "their sum weighted 0.7" as
//! 0.7 (wCE + Lovász)). A scan without thing objects has no soft confusion matrix: its instance terms
//! are 0 (and the instance logits get no gradient).

use super::cross_entropy::weighted_cross_entropy;
use super::fragmentation::{fragmentation, FragmentColumns, FragmentDivision};
use super::impurity::{impurity_of, ImpurityForm};
use super::lovasz::lovasz_softmax;
use super::soft_confusion::{active_columns, soft_confusion};
use super::targets::{ScanTargets, SmallInstanceRule};
use autograd::{Error, Float, Result, Var};
use serde::{Deserialize, Serialize};

/// Weights and switches of the loss; the `[loss]` table of a training config (field names are its keys).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossConfig {
    /// Weight of `wCE + Lovász` (0.7 for PanosterK).
    pub semantic: f64,
    /// Weight of `L_imp` (0.2).
    pub impurity: f64,
    /// The form of `L_imp`: `share` (the paper's, the default) or `log` (beyond the paper; docs/clustering.md).
    /// Absent from configs saved before it: they read as `share`.
    #[serde(default)]
    pub impurity_form: ImpurityForm,
    /// Weight of `L_fr` (0.05).
    pub fragmentation: f64,
    /// How the fragmentation's division is differentiated (stop-gradient denominator by default).
    pub fragment_division: FragmentDivision,
    /// Which columns the fragmentation counts (all, as in the paper, by default).
    pub fragment_columns: FragmentColumns,
    /// Objects with fewer points than this (after subsampling) are small (100); see [`SmallInstanceRule`].
    pub small_instance_points: usize,
    /// Cross-entropy weight multiplier on points of small objects (3).
    pub small_instance_factor: f64,
    /// Objects with fewer points than this (after subsampling) are left out of the soft confusion matrix
    /// of the instance losses (0 = every object, the paper). Beyond the paper: docs/clustering.md.
    #[serde(default)]
    pub instance_min_points: usize,
}

impl LossConfig {
    /// The small-instance weighting of the cross-entropy targets.
    pub fn small_instance_rule(&self) -> SmallInstanceRule {
        SmallInstanceRule { min_points: self.small_instance_points, factor: self.small_instance_factor }
    }
}

impl Default for LossConfig {
    fn default() -> Self {
        LossConfig {
            semantic: 0.7,
            impurity: 0.2,
            impurity_form: ImpurityForm::Share,
            fragmentation: 0.05,
            fragment_division: FragmentDivision::StopGradient,
            fragment_columns: FragmentColumns::All,
            small_instance_points: SmallInstanceRule::default().min_points,
            small_instance_factor: SmallInstanceRule::default().factor,
            instance_min_points: 0,
        }
    }
}

/// The total loss (on the tape) and the value of each term, for logging.
#[derive(Clone, Debug)]
pub struct LossTerms<T: Float> {
    /// The weighted total, to backpropagate.
    pub total: Var<T>,
    /// Weighted cross-entropy.
    pub cross_entropy: f64,
    /// Lovász-softmax.
    pub lovasz: f64,
    /// Impurity (0 without objects).
    pub impurity: f64,
    /// Fragmentation (0 without objects).
    pub fragmentation: f64,
    /// Number of ground-truth objects of the scan.
    pub objects: usize,
}

/// The loss of one scan from its semantic logits `[N, 19]` and instance logits `[N, clusters]`.
pub fn panoster_loss<T: Float>(
    sem_logits: &Var<T>,
    inst_logits: &Var<T>,
    targets: &ScanTargets,
    cfg: &LossConfig,
) -> Result<LossTerms<T>> {
    if inst_logits.shape().first() != Some(&targets.len()) {
        return Err(Error::new(
            "panoster_loss",
            format!("instance logits of shape {:?} for {} points", inst_logits.shape(), targets.len()),
        ));
    }
    let ce = weighted_cross_entropy(sem_logits, &targets.train_ids, &targets.ce_weights)?;
    let lov = lovasz_softmax(sem_logits, &targets.train_ids)?;
    let item = |v: &Var<T>| v.value().data()[0].to_f64();
    let (ce_v, lov_v) = (item(&ce), item(&lov));
    let mut total = ce.add(&lov)?.mul_scalar(cfg.semantic);
    let (mut imp_v, mut fr_v) = (0.0, 0.0);
    let objects = targets.objects.at_least(cfg.instance_min_points);
    if !objects.is_empty() {
        let s = soft_confusion(inst_logits, &objects)?;
        let imp = impurity_of(&s, cfg.impurity_form)?;
        let active = match cfg.fragment_columns {
            FragmentColumns::All => None,
            FragmentColumns::Active => Some(active_columns(inst_logits, &objects)?),
        };
        let fr = fragmentation(&s, active.as_deref(), cfg.fragment_division)?;
        (imp_v, fr_v) = (item(&imp), item(&fr));
        total = total.add(&imp.mul_scalar(cfg.impurity))?.add(&fr.mul_scalar(cfg.fragmentation))?;
    }
    Ok(LossTerms {
        total,
        cross_entropy: ce_v,
        lovasz: lov_v,
        impurity: imp_v,
        fragmentation: fr_v,
        objects: objects.len(),
    })
}

/// The mean of [`panoster_loss`] over scans stacked along the rows (scan s owns the next
/// `scans[s].len()` rows of both logits). Each scan keeps its own normalisers, Lovász classes and soft
/// confusion matrix (docs/decisions.md item 5); term values are averaged too, object counts summed.
pub fn panoster_loss_batch<T: Float>(
    sem_logits: &Var<T>,
    inst_logits: &Var<T>,
    scans: &[ScanTargets],
    cfg: &LossConfig,
) -> Result<LossTerms<T>> {
    let rows: usize = scans.iter().map(ScanTargets::len).sum();
    if scans.is_empty() || sem_logits.shape().first() != Some(&rows) {
        return Err(Error::new(
            "panoster_loss_batch",
            format!(
                "semantic logits of shape {:?} for {} scans of {rows} points in all",
                sem_logits.shape(),
                scans.len()
            ),
        ));
    }
    let mut start = 0;
    let mut parts = Vec::with_capacity(scans.len());
    for t in scans {
        let (s, i) = (sem_logits.narrow(0, start, t.len())?, inst_logits.narrow(0, start, t.len())?);
        parts.push(panoster_loss(&s, &i, t, cfg)?);
        start += t.len();
    }
    let k = 1.0 / scans.len() as f64;
    let mut total = parts[0].total.clone();
    for p in &parts[1..] {
        total = total.add(&p.total)?;
    }
    let mean = |f: fn(&LossTerms<T>) -> f64| parts.iter().map(f).sum::<f64>() * k;
    Ok(LossTerms {
        total: total.mul_scalar(k),
        cross_entropy: mean(|p| p.cross_entropy),
        lovasz: mean(|p| p.lovasz),
        impurity: mean(|p| p.impurity),
        fragmentation: mean(|p| p.fragmentation),
        objects: parts.iter().map(|p| p.objects).sum(),
    })
}
