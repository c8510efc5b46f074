//! The ablation of the instance head's input and the impurity's form on the four-cars scene (the test
//! `instance_separation` asserts the default): how many distinct ids the four cars get with and without
//! coordinates, with the share and the log impurity. Prints, asserts nothing.
//!
//!     cargo run --release -p train --example instance_ablation

#[path = "../tests/common/four_cars.rs"]
mod four_cars;

use four_cars::{distinct_ids, train_four_cars};
use model::loss::ImpurityForm;
use model::InstanceCoordinates;

fn main() {
    for coordinates in [InstanceCoordinates::None, InstanceCoordinates::Absolute] {
        for impurity in [ImpurityForm::Share, ImpurityForm::Log] {
            let found = train_four_cars(coordinates, impurity);
            println!("{coordinates:?} {impurity:?}: {} distinct ids for 4 cars {found:?}", distinct_ids(&found));
        }
    }
}
