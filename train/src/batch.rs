//! A training step over a batch of `B` scans (`optim.batch_scans`), on one process or split between the
//! ranks of a data-parallel run (see [`crate::distributed`]).
//!
//! Each scan has its own pyramid, its own batch-norm batch statistics and its own soft confusion matrix:
//! the scans are run one after another, never stacked, so memory stays that of one scan plus one gradient
//! accumulator. The step's gradient is `(g_0 + g_1 + ... + g_{B-1}) / B`, added left to right in slot
//! order (on several ranks: each rank's block in slot order, then the ranks' sums in rank order) and divided
//! once. The learning rate applies per step, not per scan: `lr` moves the weights by `lr` times the *mean*
//! gradient, so a larger `B` lowers the gradient noise at the same step size (scale `optim.lr` yourself if
//! you want the linear-scaling rule).
//!
//! Batch-norm running statistics, the rule: every scan's training forward proposes
//! `u_b = (1 - m) running + m stat_b` from the running value at the start of the step, and the step sets
//! `running = (u_0 + ... + u_{B-1}) / B`, summed in the same order as the gradients (and through the same
//! exchange). That is one momentum-`m` move per step towards the mean of the scans' statistics, as PyTorch
//! does for a stacked batch; it does not depend on how the scans are split between ranks, and with `B = 1`
//! it is exactly the one-scan update.
//!
//! Nothing in the state changes unless the whole step succeeds on every rank: a NaN, a bad scan or a
//! failed exchange on any rank is reported by every rank before any weight moves.

use crate::config::TrainConfig;
use crate::data::DatasetStats;
use crate::distributed::GradSync;
use crate::error::{Result, StepError, TrainError};
use crate::metrics::StepRecord;
use crate::network::TrainNetwork;
use crate::state::{apply_gradients, TrainState};
use crate::step_phases::{lap, Phase};
use autograd::{Tape, Tensor};
use model::ParamId;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The logged figures of one scan of a step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScanReport {
    /// (sequence, frame) of the scan.
    pub(crate) scan: (u32, u32),
    /// The loss terms in [`StepRecord`]'s order: total, cross-entropy, Lovász, impurity, fragmentation.
    pub terms: [f64; 5],
    /// Layer-0 points.
    pub(crate) points: usize,
    /// Ground-truth thing objects.
    pub(crate) objects: usize,
}

/// What a rank tells the others after its local scans.
#[derive(Clone, Debug, Serialize, Deserialize)]
enum RankReport {
    /// Finite gradients of these scans, `values` numbers to sum.
    Done { scans: Vec<ScanReport>, values: usize },
    /// A loss term or gradient was not finite.
    NonFinite(String),
    /// Anything else failed (a bad scan, shapes).
    Failed(String),
}

/// One scan's contribution: gradients of the trainable tensors (in `ParamStore::trainable` order) and the
/// proposed batch-norm running statistics.
pub struct ScanGradient {
    /// The scan's figures.
    pub report: ScanReport,
    /// The gradients.
    pub grads: Vec<Tensor<f32>>,
    /// Proposed running statistics (`(1 - m) running + m stat`), in forward order.
    pub buffers: Vec<(ParamId, Tensor<f32>)>,
}

fn describe(v: f64) -> &'static str {
    if v.is_nan() {
        "NaN"
    } else {
        "infinite"
    }
}

/// Forward, loss and backward of `sample` at 1-based step `step`, with the finiteness checks.
pub fn scan_gradient<M: TrainNetwork>(
    state: &TrainState<M>,
    sample: &M::Sample,
    cfg: &TrainConfig,
    stats: &DatasetStats,
    step: u64,
) -> Result<ScanGradient, StepError> {
    let other = |e: TrainError| StepError::Other(e.within(format!("step {step}")));
    let tape = Tape::<f32>::new();
    // The forward and the losses time themselves (`TrainNetwork::forward_loss`); the checks below count as losses.
    let out = state.model.forward_loss(&tape, sample, cfg, stats, step).map_err(other)?;
    let mut clock = Instant::now();
    let (terms, (sequence, frame)) = (&out.terms, out.scan);
    let total = terms.total.value().data()[0] as f64;
    for (name, v) in [
        ("cross_entropy", terms.cross_entropy),
        ("lovasz", terms.lovasz),
        ("impurity", terms.impurity),
        ("fragmentation", terms.fragmentation),
        ("total", total),
    ] {
        if !v.is_finite() {
            return Err(StepError::NonFinite(format!(
                "step {step} (scan {sequence:02}/{frame:06}): the loss term '{name}' is {}; stopped before \
                 updating the weights",
                describe(v)
            )));
        }
    }
    lap(Phase::Losses, &mut clock);
    let grads = tape.backward(&terms.total).map_err(|e| other(e.into()))?;
    let named = out.params.gradients(state.model.params(), &grads);
    drop(grads);
    let buffers = out.buffer_updates;
    drop(out.params);
    let mut g = Vec::with_capacity(named.len());
    for (id, grad) in named {
        if !grad.all_finite() {
            let bad = grad.data().iter().find(|v| !v.is_finite()).copied().unwrap_or(f32::NAN);
            return Err(StepError::NonFinite(format!(
                "step {step} (scan {sequence:02}/{frame:06}): the gradient of '{}' holds a {} value (loss terms \
                 were finite: total {total}); stopped before updating the weights",
                state.model.params().get(id).name,
                describe(bad as f64)
            )));
        }
        g.push(grad);
    }
    lap(Phase::Backward, &mut clock);
    let report = ScanReport {
        scan: (sequence, frame),
        terms: [total, terms.cross_entropy, terms.lovasz, terms.impurity, terms.fragmentation],
        points: out.points,
        objects: terms.objects,
    };
    Ok(ScanGradient { report, grads: g, buffers })
}

/// The running sum of a step's scan gradients, flattened: trainable gradients first, then the proposed
/// running statistics, so one exchange carries both.
pub struct BatchSum {
    /// Flat values; after [`exchange`] the sum over every scan of the step.
    pub(crate) values: Vec<f32>,
    grad_shapes: Vec<Vec<usize>>,
    buffers: Vec<(ParamId, Vec<usize>)>,
    /// Figures of the scans added, in slot order (after [`exchange`]: every rank's, in rank order).
    pub(crate) reports: Vec<ScanReport>,
}

impl BatchSum {
    fn first(g: ScanGradient) -> BatchSum {
        let grad_shapes = g.grads.iter().map(|t| t.shape().to_vec()).collect();
        let buffers = g.buffers.iter().map(|(id, t)| (*id, t.shape().to_vec())).collect();
        let mut values =
            Vec::with_capacity(g.grads.iter().chain(g.buffers.iter().map(|(_, t)| t)).map(Tensor::numel).sum());
        for t in g.grads.iter().chain(g.buffers.iter().map(|(_, t)| t)) {
            values.extend_from_slice(t.data());
        }
        BatchSum { values, grad_shapes, buffers, reports: vec![g.report] }
    }

    fn add(&mut self, g: ScanGradient) -> Result<()> {
        let same = g.grads.len() == self.grad_shapes.len()
            && g.grads.iter().zip(&self.grad_shapes).all(|(t, s)| t.shape() == s.as_slice())
            && g.buffers.len() == self.buffers.len()
            && g.buffers.iter().zip(&self.buffers).all(|((i, t), (j, s))| i == j && t.shape() == s.as_slice());
        if !same {
            return Err(TrainError::invalid(
                "batch",
                "a scan's gradients or batch-norm updates differ in layout from the first scan's",
            ));
        }
        let mut at = 0;
        for t in g.grads.iter().chain(g.buffers.iter().map(|(_, t)| t)) {
            for (a, v) in self.values[at..at + t.numel()].iter_mut().zip(t.data()) {
                *a += *v;
            }
            at += t.numel();
        }
        self.reports.push(g.report);
        Ok(())
    }
}

/// The running sum of a step's scans on this rank, one scan at a time: a scan's sample, tape and
/// gradients are dropped once added, so a step holds one scan's worth whatever `optim.batch_scans` is.
#[derive(Default)]
pub struct LocalSum {
    sum: Option<BatchSum>,
}

impl LocalSum {
    /// Adds the next scan's gradient (slot order) of 1-based step `step`.
    pub fn add(&mut self, g: ScanGradient, step: u64) -> Result<(), StepError> {
        match self.sum.as_mut() {
            None => self.sum = Some(BatchSum::first(g)),
            Some(s) => s.add(g).map_err(|e| StepError::Other(e.within(format!("step {step}"))))?,
        }
        Ok(())
    }

    /// The sum of the scans added (an error when none was).
    pub fn finish(self, step: u64) -> Result<BatchSum, StepError> {
        self.sum.ok_or_else(|| StepError::Other(TrainError::invalid(format!("step {step}"), "no scan to train on")))
    }
}

/// The gradients of this rank's `samples` (its block of the batch) added in slot order.
pub(crate) fn local_pass<M: TrainNetwork>(
    state: &TrainState<M>,
    samples: &[M::Sample],
    cfg: &TrainConfig,
    stats: &DatasetStats,
) -> Result<BatchSum, StepError> {
    let step = state.step + 1;
    let mut sum = LocalSum::default();
    for sample in samples {
        sum.add(scan_gradient(state, sample, cfg, stats, step)?, step)?;
    }
    sum.finish(step)
}

/// Tells every rank how every rank fared, then sums the ranks' [`BatchSum`]s in rank order. Every rank
/// gets the same result: the summed batch, or the same error naming the ranks that failed.
pub fn exchange(local: Result<BatchSum, StepError>, sync: &dyn GradSync, step: u64) -> Result<BatchSum, StepError> {
    let report = match &local {
        Ok(s) => RankReport::Done { scans: s.reports.clone(), values: s.values.len() },
        Err(StepError::NonFinite(m)) => RankReport::NonFinite(m.clone()),
        Err(StepError::Other(e)) => RankReport::Failed(e.to_string()),
    };
    let at_step = |e: TrainError| StepError::Other(e.within(format!("step {step}")));
    let bytes = serde_json::to_vec(&report).map_err(|e| at_step(TrainError::json("this rank's step report", e)))?;
    let all = sync.all_gather_bytes(&bytes).map_err(|e| at_step(e.into()))?;
    let reports: Vec<RankReport> = all
        .iter()
        .enumerate()
        .map(|(r, b)| {
            serde_json::from_slice(b)
                .map_err(|e| at_step(TrainError::json(format!("unreadable report from rank {r}"), e)))
        })
        .collect::<Result<_, _>>()?;
    let ranked = |r: usize, m: &str| if sync.ranks() == 1 { m.to_string() } else { format!("rank {r}: {m}") };
    let mut failures = Vec::new();
    let mut non_finite = false;
    for (r, rep) in reports.iter().enumerate() {
        match rep {
            RankReport::NonFinite(m) => {
                non_finite = true;
                failures.push(ranked(r, m));
            }
            RankReport::Failed(m) => failures.push(ranked(r, m)),
            RankReport::Done { .. } => {}
        }
    }
    // With one rank the only failure is this rank's own: keep it whole, with its cause.
    let local = match local {
        Err(e) if sync.ranks() == 1 => return Err(e),
        l => l,
    };
    if !failures.is_empty() {
        let m = failures.join("; ");
        return Err(if non_finite { StepError::NonFinite(m) } else { StepError::Other(TrainError::Ranks(m)) });
    }
    let mut sum = local?;
    let mut scans = Vec::new();
    for (r, rep) in reports.into_iter().enumerate() {
        if let RankReport::Done { scans: s, values } = rep {
            if values != sum.values.len() {
                return Err(at_step(TrainError::invalid(
                    "exchange",
                    format!(
                        "rank {r} has {values} gradient values, rank {} {} (different networks?)",
                        sync.rank(),
                        sum.values.len()
                    ),
                )));
            }
            scans.extend(s);
        }
    }
    sync.sum_in_rank_order(&mut sum.values).map_err(|e| at_step(e.into()))?;
    sum.reports = scans;
    Ok(sum)
}

/// Divides the summed batch by its number of scans, clips, and applies the optimiser and the running
/// statistics to `state`. `start` is when the step began (for its duration).
pub fn apply_update<M: TrainNetwork>(
    state: &mut TrainState<M>,
    mut sum: BatchSum,
    cfg: &TrainConfig,
    start: Instant,
) -> Result<StepRecord, StepError> {
    let mut clock = Instant::now();
    let step = state.step + 1;
    let other = |e: TrainError| StepError::Other(e.within(format!("step {step}")));
    let scans = sum.reports.len();
    let n = scans as f32;
    for v in sum.values.iter_mut() {
        *v /= n;
    }
    if let Some(bad) = sum.values.iter().find(|v| !v.is_finite()) {
        return Err(StepError::NonFinite(format!(
            "step {step}: the mean gradient of the {scans} scans holds a {} value although every scan's was \
             finite; stopped before updating the weights",
            describe(*bad as f64)
        )));
    }
    let mut at = 0;
    let mut take = |shape: &[usize]| {
        let len: usize = shape.iter().product();
        let t = Tensor::new(sum.values[at..at + len].to_vec(), shape);
        at += len;
        t.map_err(|e| other(e.into()))
    };
    let mut g: Vec<Tensor<f32>> = sum.grad_shapes.iter().map(|s| take(s)).collect::<Result<_, _>>()?;
    let buffers: Vec<(ParamId, Tensor<f32>)> =
        sum.buffers.iter().map(|(id, s)| take(s).map(|t| (*id, t))).collect::<Result<_, _>>()?;
    let (clipped, lr) =
        apply_gradients(state.model.params_mut(), state.optimizer.as_mut(), &mut g, cfg, state.step).map_err(other)?;
    state.model.apply_buffer_updates(buffers).map_err(|e| other(e.into()))?;
    lap(Phase::Optimiser, &mut clock);
    state.step = step;
    let r = &sum.reports;
    // Folded from the first value (not from 0.0, which would turn a -0.0 into 0.0).
    let mean = |i: usize| r[1..].iter().fold(r[0].terms[i], |a, s| a + s.terms[i]) / scans as f64;
    Ok(StepRecord {
        step,
        sequence: r[0].scan.0,
        frame: r[0].scan.1,
        loss: mean(0),
        cross_entropy: mean(1),
        lovasz: mean(2),
        impurity: mean(3),
        fragmentation: mean(4),
        lr,
        points: r.iter().map(|s| s.points).sum(),
        objects: r.iter().map(|s| s.objects).sum(),
        clipped,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Step `state.step + 1` on this rank's `samples`, exchanged through `sync` (use
/// [`crate::distributed::SingleProcess`] for a one-process batch).
pub fn batch_step<M: TrainNetwork>(
    state: &mut TrainState<M>,
    samples: &[M::Sample],
    cfg: &TrainConfig,
    stats: &DatasetStats,
    sync: &dyn GradSync,
) -> Result<StepRecord, StepError> {
    let start = Instant::now();
    let local = local_pass(state, samples, cfg, stats);
    let sum = exchange(local, sync, state.step + 1)?;
    apply_update(state, sum, cfg, start)
}
