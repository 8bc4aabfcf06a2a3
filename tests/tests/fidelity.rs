//! The paper's comparison on `pier_bent`, the scene of members at one range, through the
//! real `seamap eval`: ghosting in stereo association stays measured, and the paper's
//! claims that the camera's region of interest keeps stereo ghosts out, and that GPC SS RGB
//! covers more than stereo alone, hold there.

use std::collections::HashMap;
use std::process::Command;

use seamap_tests::{eval_tables, workspace_binary};

/// Each method's row of the printed scores table (the first): its label → the numeric
/// columns.
fn table(text: &str) -> HashMap<String, Vec<f64>> {
    eval_tables(text)
        .first()
        .map(Vec::as_slice)
        .unwrap_or_default()
        .iter()
        .map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split(" | ").map(str::trim).collect();
            let numbers = cells[1..cells.len() - 1]
                .iter()
                .map(|c| c.parse().unwrap_or(f64::NAN))
                .collect();
            (cells[0].to_owned(), numbers)
        })
        .collect()
}

#[test]
fn on_a_bent_the_camera_methods_keep_the_stereo_ghosts_out_and_the_table_has_completeness() {
    let out = Command::new(workspace_binary("seamap"))
        .args(["eval", "--scene", "pier_bent", "--seconds", "30"])
        .output()
        .expect("seamap runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{stdout}");
    let rows = table(&stdout);
    assert_eq!(rows.len(), 5, "{stdout}");
    // Columns: MAE, RMSE, SD, precision, inliers, occupied, completeness, F-score, keyframes.
    let (precision, completeness, f_score) = (3, 6, 7);
    let stereo = &rows["GP SS"];
    for camera_method in ["GPC SS RGB", "GP SS RGB"] {
        let row = &rows[camera_method];
        assert!(
            row[precision] > stereo[precision] + 10.0,
            "{camera_method} is not clearly more precise than GP SS:\n{stdout}"
        );
    }
    // The paper's claim for GPC SS RGB is accuracy *and* more coverage than stereo alone.
    // Over this half pass it measured completeness 27.8 % against GP SS's 23.8 %, F-score
    // 43.4 % against 34.1 %.
    let gpc = &rows["GPC SS RGB"];
    assert!(
        gpc[completeness] > stereo[completeness] && gpc[f_score] > stereo[f_score],
        "GPC SS RGB does not cover more of the bent than GP SS:\n{stdout}"
    );
    for (method, row) in &rows {
        assert!(
            (0.0..=100.0).contains(&row[completeness]) && (0.0..=100.0).contains(&row[f_score]),
            "{method}: completeness and F-score are percentages:\n{stdout}"
        );
    }
}
