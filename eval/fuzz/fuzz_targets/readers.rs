//! Fuzzes the `.bin` and `.label` parsers, the raw-id lookup and the panoptic scorer: any bytes must
//! give a value or an error that names the file, never a panic.
#![no_main]

use kitti::{parse_labels, parse_scan, raw_lut};
use eval::panoptic::PanopticEval;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.bin");
    match parse_scan(data, path) {
        Ok(scan) => assert!(scan.xyz.iter().flatten().all(|v| v.is_finite())),
        Err(e) => assert!(e.to_string().contains("fuzz.bin")),
    }
    if let Ok(labels) = parse_labels(data, path, None) {
        let ids = raw_lut().train_ids(&labels);
        assert!(ids.ids.iter().all(|&c| c < 20));
        // Score the first half as gt against the second half as the prediction.
        let half = labels.len() / 2;
        let mut e = PanopticEval::new(1 + (data.len() % 60) as u32);
        e.add_scan(&labels[..half], &labels[half..2 * half]).expect("same lengths");
        let s = e.summary();
        for v in [s.pq, s.sq, s.rq, s.pq_dagger, s.miou] {
            assert!((0.0..=1.0).contains(&v), "{v}");
        }
    }
});
