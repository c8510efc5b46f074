//! post_merger: merge instances of one class whose centres are close, by DBSCAN on the instance centres.

use super::config::{MergerConfig, SizeLimit};
use super::dbscan::dbscan;
use super::instances::{centre, extent, thing_instances};
use kitti::NUM_THINGS;

/// Merges, per thing class, the instances whose centres chain together within the class's distance
/// into the smallest id of the group; with `check_size`, a group whose union exceeds `limits` is left
/// as it is. Returns the number of instances merged away.
pub(crate) fn merge_instances(
    cfg: &MergerConfig,
    limits: &[SizeLimit; NUM_THINGS],
    points: &[[f32; 3]],
    sem: &[u8],
    inst: &mut [u32],
) -> crate::Result<usize> {
    let all = thing_instances(sem, inst);
    let mut merged = 0usize;
    for class in 1..=NUM_THINGS as u8 {
        let of_class: Vec<(&(u8, u32), &Vec<usize>)> = all.range((class, 1)..=(class, u32::MAX)).collect();
        if of_class.len() < 2 {
            continue;
        }
        let centres: Vec<[f32; 3]> = of_class.iter().map(|(_, idx)| centre(points, idx)).collect();
        let labels = dbscan(&centres, cfg.distance[class as usize - 1], 1)?;
        let groups = labels.iter().flatten().copied().max().map_or(0, |m| m as usize + 1);
        for g in 0..groups as u32 {
            let members: Vec<usize> = (0..of_class.len()).filter(|&k| labels[k] == Some(g)).collect();
            if members.len() < 2 {
                continue;
            }
            let union: Vec<usize> = members.iter().flat_map(|&k| of_class[k].1.iter().copied()).collect();
            if cfg.check_size {
                let e = extent(points, &union);
                let lim = limits[class as usize - 1];
                if e.length > lim.length || e.width > lim.width {
                    continue;
                }
            }
            // Members are in id order (the map is sorted), so the first has the smallest id.
            let target = of_class[members[0]].0 .1;
            for &i in &union {
                inst[i] = target;
            }
            merged += members.len() - 1;
        }
    }
    Ok(merged)
}
