//! The instance branch on its own: a short training on a small scene of four identical cars parked in a
//! row (one class, same shape, same surroundings but for their place) gives each car its own predicted
//! instance id, read straight from the panoptic fusion, without post-processing.

#[path = "common/four_cars.rs"]
mod four_cars;

use four_cars::{distinct_ids, train_four_cars};
use model::loss::ImpurityForm;
use model::InstanceCoordinates;

#[test]
fn a_short_training_gives_alike_cars_distinct_ids() {
    let found = train_four_cars(InstanceCoordinates::Absolute, ImpurityForm::Log);
    eprintln!("per car (share of its points with its majority id, id): {found:?}");
    for (c, &(share, _)) in found.iter().enumerate() {
        assert!(share >= 0.8, "car {c}: only {share:.2} of its points share one predicted car id ({found:?})");
    }
    assert_eq!(distinct_ids(&found), found.len(), "the cars share predicted ids: {found:?}");
}
