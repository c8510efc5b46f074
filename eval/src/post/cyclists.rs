//! post_cyclists: a bicyclist riding a motorcycle (no bicycle nearby, a motorcycle nearby) is a motorcyclist.

use super::config::CyclistsConfig;
use super::instances::MAX_INSTANCE_ID;
use super::spatial::PointTree;
use std::collections::{BTreeMap, BTreeSet};

const BICYCLE: u8 = 2;
const MOTORCYCLE: u8 = 3;
const BICYCLIST: u8 = 7;
const MOTORCYCLIST: u8 = 8;

/// Relabels each bicyclist group (the points of one instance id; points with instance 0 form one group)
/// that has no bicycle point but at least one motorcycle point within `radius` as motorcyclist. A
/// relabelled group whose id a motorcyclist already uses gets a fresh id, so that the two stay separate
/// segments. Returns the number of groups relabelled.
pub(crate) fn relabel_cyclists(
    cfg: &CyclistsConfig,
    points: &[[f32; 3]],
    sem: &mut [u8],
    inst: &mut [u32],
) -> crate::Result<usize> {
    let of = |c: u8| -> Vec<[f32; 3]> { (0..sem.len()).filter(|&i| sem[i] == c).map(|i| points[i]).collect() };
    let bicycles = PointTree::new(&of(BICYCLE), "post_cyclists: bicycle points")?;
    let motorcycles = PointTree::new(&of(MOTORCYCLE), "post_cyclists: motorcycle points")?;
    if motorcycles.is_empty() {
        return Ok(0);
    }
    let mut groups: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for i in 0..sem.len() {
        if sem[i] == BICYCLIST {
            groups.entry(inst[i]).or_default().push(i);
        }
    }
    let mut motor_ids: BTreeSet<u32> = (0..sem.len()).filter(|&i| sem[i] == MOTORCYCLIST).map(|i| inst[i]).collect();
    let mut next_id = inst.iter().copied().max().unwrap_or(0).saturating_add(1);
    let near = |tree: &PointTree, idx: &[usize]| {
        idx.iter().any(|&i| tree.nearest(&points[i]).is_some_and(|(d, _)| d <= cfg.radius))
    };
    let mut relabelled = 0usize;
    for (id, idx) in groups {
        if near(&bicycles, &idx) || !near(&motorcycles, &idx) {
            continue;
        }
        let mut new_id = id;
        if id != 0 && motor_ids.contains(&id) {
            if next_id > MAX_INSTANCE_ID {
                continue; // no id left to keep the segments apart: leave it a bicyclist
            }
            new_id = next_id;
            next_id += 1;
        }
        motor_ids.insert(new_id);
        for &i in &idx {
            sem[i] = MOTORCYCLIST;
            inst[i] = new_id;
        }
        relabelled += 1;
    }
    Ok(relabelled)
}
