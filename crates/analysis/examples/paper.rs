//! Prints the analysis of the paper's two regions (eqs. (47), (49), (50), plant reading `eq43`)
//! as JSON: `cargo run -p pwlctl-analysis --example paper`.

use nalgebra::{dmatrix, dvector};
use pwlctl_analysis::{AnalysisError, AnalysisOptions, RegionInput, analyze_regions};

fn main() -> Result<(), AnalysisError> {
    let regions = [
        RegionInput {
            am: dmatrix![0.0, 1.0; -10.0, -5.0],
            bm: dvector![0.0, 2.0],
            pm: dmatrix![3.0, 1.0; 1.0, 1.0],
            a: dmatrix![0.0, 1.0; -450.0, -3.654491662654333e-5],
            b: dvector![0.0, 8.0],
            kp: dmatrix![20.0, 1.0],
            ki: dmatrix![10.0, 1.0],
        },
        RegionInput {
            am: dmatrix![0.0, 1.0; -5.0, -5.0],
            bm: dvector![0.0, 2.0],
            pm: dmatrix![3.0, 1.0; 1.0, 2.0],
            a: dmatrix![0.0, 1.0; -444.0, -3.558740789397014e-5],
            b: dvector![0.0, 8.0],
            kp: dmatrix![15.0, 3.0],
            ki: dmatrix![2.0, 2.0],
        },
    ];
    let analysis = analyze_regions(&regions, &AnalysisOptions::default())?;
    match serde_json::to_string_pretty(&analysis) {
        Ok(s) => println!("{s}"),
        Err(e) => eprintln!("cannot serialise: {e}"),
    }
    Ok(())
}
