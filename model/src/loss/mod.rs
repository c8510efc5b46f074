//! The Panoster losses (paper section III): the semantic loss `0.7 (wCE + Lovász)` and the instance
//! clustering losses `0.2 L_imp + 0.05 L_fr` on the soft confusion matrix; see [`panoster_loss`].

pub(crate) mod class_weights;
pub(crate) mod cross_entropy;
pub mod fragmentation;
pub mod impurity;
pub(crate) mod lovasz;
pub mod soft_confusion;
pub(crate) mod targets;
pub(crate) mod total;

pub use class_weights::{class_counts, class_weights_from_counts};
pub use cross_entropy::weighted_cross_entropy;
pub use fragmentation::{fragment_cells, fragmentation, fragmentation_frozen, FragmentColumns, FragmentDivision};
pub use impurity::{column_max_rows, impurity, ImpurityForm};
pub use lovasz::lovasz_softmax;
pub use soft_confusion::{active_columns, soft_confusion};
pub use targets::{is_thing, Objects, ScanTargets, SmallInstanceRule, NUM_CLASSES};
pub use total::{panoster_loss, panoster_loss_batch, LossConfig, LossTerms};
