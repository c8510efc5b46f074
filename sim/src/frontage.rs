//! What lines the street beyond the sidewalks: building blocks, houses in yards with fences and hedges, or
//! fields with tree rows and bushes; and the street furniture (lamps, signs, street trees).

use super::builder::SceneBuilder;
use super::street::{Frontage, Side, Street, EXTENT};
use super::stuff::{self, raw};
use super::{uniform, SceneRng};
use rand::Rng;

/// Fills both sides of the street.
pub(crate) fn build(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street) {
    for side in &st.sides {
        verge(b, rng, st, side);
        for run in st.cut((-EXTENT, EXTENT)) {
            match side.frontage {
                Frontage::Urban => urban(b, rng, st, side, run),
                Frontage::Suburban => suburban(b, rng, st, side, run),
                Frontage::Open => open(b, rng, st, side, run),
            }
        }
        furniture(b, rng, st, side);
    }
}

/// The strip between the sidewalk (or curb) and the frontage: a lawn slab, sometimes a row of bushes.
fn verge(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street, side: &Side) {
    let start = side.sidewalk.map_or(side.curb, |s| s.0);
    if side.front - start < 0.5 {
        return;
    }
    let h = side.lawn_height(rng, -0.05..0.08);
    let (raw_id, rem) = if rng.random_bool(0.75) {
        (raw::TERRAIN, rng.random_range(0.25..0.4))
    } else {
        (raw::OTHER_GROUND, rng.random_range(0.2..0.35))
    };
    for u in st.cut((-EXTENT, EXTENT)) {
        stuff::slab(b, u, st.v_range(side, start, side.front), h.max(0.03), raw_id, rem);
    }
    // a planted strip: bushes along the verge
    if side.front - start > 1.5 && rng.random_bool(0.75) {
        let step = rng.random_range(2.0..6.0);
        let mut u = -EXTENT + rng.random_range(0.0..step);
        while u < EXTENT {
            let size = rng.random_range(0.8..(side.front - start).min(3.5));
            if !st.in_cross(u) {
                stuff::bush(b, rng, u, st.v(side, (start + side.front) / 2.0), size);
            }
            u += step;
        }
    }
}

/// Building blocks close to the sidewalk, gaps filled with fences or vegetation.
fn urban(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street, side: &Side, run: (f64, f64)) {
    let mut u = run.0 + rng.random_range(0.0..5.0);
    while u < run.1 - 4.0 {
        let len = rng.random_range(8.0..30.0_f64).min(run.1 - u);
        let setback = rng.random_range(0.0..2.5);
        let depth = rng.random_range(8.0..16.0);
        let height = rng.random_range(6.0..22.0);
        let d0 = side.front + setback;
        stuff::building(b, rng, (u, u + len), st.v_range(side, d0, d0 + depth), height);
        if setback > 1.4 && rng.random_bool(0.45) {
            let h = rng.random_range(0.8..1.8);
            stuff::hedge(b, rng, (u + 0.5, u + len - 0.5), st.v(side, side.front + 0.65), h);
        }
        u += len;
        if rng.random_bool(0.4) {
            let gap = rng.random_range(3.0..10.0);
            let mid = u + gap / 2.0;
            let d = side.front + 0.5;
            if rng.random_bool(0.25) {
                let v = st.v(side, d);
                let r1 = rng.random_range(1.0..2.0);
                stuff::fence(b, rng, (u + 0.3, v), (u + gap - 0.3, v), r1);
            } else if rng.random_bool(0.55) {
                stuff::tree(b, rng, mid, st.v(side, d + 2.0));
            } else {
                let r2 = rng.random_range(1.2..3.0);
                stuff::bush(b, rng, mid, st.v(side, d + 1.0), r2);
            }
            u += gap;
        } else {
            u += rng.random_range(0.0..0.8);
        }
    }
}

/// Houses set back in lots; each lot's front is a lawn with a fence or a hedge, trees and bushes.
fn suburban(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street, side: &Side, run: (f64, f64)) {
    let mut u = run.0 + rng.random_range(0.0..6.0);
    let yard_h = side.lawn_height(rng, 0.0..0.1);
    while u < run.1 - 8.0 {
        let lot = rng.random_range(12.0..25.0_f64).min(run.1 - u);
        let setback = rng.random_range(3.0..10.0);
        let house = rng.random_range(8.0..14.0_f64).min(lot - 2.0);
        let hu = u + rng.random_range(1.0..(lot - house).max(1.01));
        let depth = rng.random_range(7.0..12.0);
        let d0 = side.front + setback;
        let height = rng.random_range(4.0..9.5);
        stuff::building(b, rng, (hu, hu + house), st.v_range(side, d0, d0 + depth), height);
        let lawn = st.v_range(side, side.front, d0);
        stuff::slab(b, (u, u + lot), lawn, yard_h.max(0.04), raw::TERRAIN, rng.random_range(0.25..0.4));
        let line = st.v(side, side.front + 0.3);
        match rng.random_range(0..10) {
            0..=1 => {
                let r3 = rng.random_range(0.8..1.4);
                stuff::fence(b, rng, (u + 0.2, line), (u + lot - 0.2, line), r3);
            }
            2..=7 => {
                let r4 = rng.random_range(1.0..2.2);
                stuff::hedge(b, rng, (u + 0.3, u + lot - 0.3), st.v(side, side.front + 0.7), r4);
            }
            _ => {}
        }
        for _ in 0..rng.random_range(2..7) {
            let d = rng.random_range(side.front + 1.5..d0.max(side.front + 1.6));
            let tu = rng.random_range(u + 1.0..u + lot - 1.0);
            if rng.random_bool(0.35) {
                stuff::tree(b, rng, tu, st.v(side, d));
            } else {
                let r5 = rng.random_range(1.0..3.0);
                stuff::bush(b, rng, tu, st.v(side, d), r5);
            }
        }
        u += lot;
    }
}

/// Fields: a tree row along the road, bushes and hedges, an occasional fence and a far building.
fn open(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street, side: &Side, run: (f64, f64)) {
    if rng.random_bool(0.75) {
        let step = rng.random_range(6.0..14.0);
        let d = side.front + rng.random_range(1.0..3.0);
        let mut u = run.0 + rng.random_range(0.0..step);
        while u < run.1 {
            if rng.random_bool(0.85) {
                let r6 = rng.random_range(-1.0..1.0);
                stuff::tree(b, rng, u + r6, st.v(side, d));
            }
            u += step;
        }
    }
    if rng.random_bool(0.75) {
        // the edge of a wood or a thicket: large overlapping bushes with trees among them
        let d = side.front + rng.random_range(1.0..5.0);
        let mut u = run.0 + rng.random_range(0.0..3.0);
        while u < run.1 - 1.0 {
            let size = rng.random_range(2.0..4.5);
            let dd = d + rng.random_range(-1.0..1.0);
            if rng.random_bool(0.25) {
                stuff::tree(b, rng, u, st.v(side, dd + 1.5));
            } else {
                stuff::bush(b, rng, u, st.v(side, dd), size);
            }
            u += size * rng.random_range(0.7..1.1);
        }
    }
    let area = (run.1 - run.0) / 10.0;
    for _ in 0..(area * rng.random_range(2.0..5.0)) as usize {
        let u = rng.random_range(run.0..run.1);
        let d = side.front + rng.random_range(1.0..40.0);
        let radius = rng.random_range(1.5..5.0);
        stuff::mound(b, rng, u, st.v(side, d), radius);
    }
    for _ in 0..(area * rng.random_range(1.0..3.0)) as usize {
        let u = rng.random_range(run.0..run.1);
        let d = side.front + rng.random_range(2.0..30.0);
        if rng.random_bool(0.3) {
            let len = rng.random_range(4.0..15.0);
            let r7 = rng.random_range(1.0..2.5);
            stuff::hedge(b, rng, (u, u + len), st.v(side, d), r7);
        } else {
            let r8 = rng.random_range(1.0..4.0);
            stuff::bush(b, rng, u, st.v(side, d), r8);
        }
    }
    if rng.random_bool(0.35) {
        let d = side.front + rng.random_range(0.5..1.5);
        let u0 = rng.random_range(run.0..run.1);
        let len = rng.random_range(10.0..40.0_f64).min(run.1 - u0);
        let v = st.v(side, d);
        let r9 = rng.random_range(0.9..1.6);
        stuff::fence(b, rng, (u0, v), (u0 + len, v), r9);
    }
    if rng.random_bool(0.5) {
        let u0 = uniform(rng, run.0, run.1 - 10.0);
        let d0 = side.front + rng.random_range(12.0..35.0);
        let len = rng.random_range(8.0..20.0);
        let r11 = rng.random_range(8.0..14.0);
        let r10 = rng.random_range(4.0..10.0);
        stuff::building(b, rng, (u0, u0 + len), st.v_range(side, d0, d0 + r11), r10);
    }
}

/// Street lamps along the curb, traffic signs, street trees in the sidewalk.
fn furniture(b: &mut SceneBuilder, rng: &mut SceneRng, st: &Street, side: &Side) {
    // poles and trunks start at the ground: the sidewalk slab hides their foot
    let near_curb = side.curb + rng.random_range(0.35..0.7);
    if rng.random_bool(0.85) {
        let step = rng.random_range(18.0..35.0);
        let mut u = -EXTENT + rng.random_range(0.0..step);
        while u < EXTENT {
            if !st.in_cross(u) {
                stuff::pole(b, rng, u, st.v(side, near_curb), -side.sign);
            }
            u += step;
        }
    }
    for _ in 0..rng.random_range(1..4) {
        let u = rng.random_range(-40.0..40.0);
        if !st.in_cross(u) {
            stuff::sign(b, rng, u, st.v(side, near_curb + 0.1));
        }
    }
    let (w0, w1) = side.walkway();
    for _ in 0..rng.random_range(0..4) {
        let u = rng.random_range(-50.0..50.0);
        let d = uniform(rng, w1 - 0.8, w1 - 0.4);
        if !st.in_cross(u) {
            stuff::clutter(b, rng, u, st.v(side, d.max(w0 + 0.4)), side.walk_height());
        }
    }
    if let Some((end, _)) = side.sidewalk {
        if end - side.curb > 2.2 && rng.random_bool(0.6) {
            let step = rng.random_range(6.0..12.0);
            let mut u = -EXTENT + rng.random_range(0.0..step);
            while u < EXTENT {
                if !st.in_cross(u) {
                    stuff::tree(b, rng, u, st.v(side, side.curb + 1.1));
                }
                u += step;
            }
        }
    }
}
