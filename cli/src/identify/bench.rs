//! `footcontact bench-identify`: the identification benchmark. Times a whole identification
//! (multi-start CMA-ES, all cores) of the bench configuration (ten parameters on stance 1 by
//! default) several times, and one objective evaluation alone, and writes the figures.

use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use super::objective::Objective;
use super::{identify, load_config, stances_by_name, write_json, Overrides};
use crate::trial::Trial;

/// The budget for ~10 parameters on one stance, on 2 cores.
pub const TARGET_S: f64 = 30.0;

/// `cli/config/identify-bench-10.json`.
pub fn default_bench_config() -> PathBuf {
    crate::workspace_root().join("cli").join("config").join("identify-bench-10.json")
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchRun {
    pub wall_time_s: f64,
    pub evaluations: usize,
    pub objective_value: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchSummary {
    pub config: String,
    pub parameters: usize,
    pub stances: Vec<String>,
    pub samples_per_evaluation: usize,
    pub starts: usize,
    pub max_generations: usize,
    pub threads: usize,
    pub runs: Vec<BenchRun>,
    pub median_wall_time_s: f64,
    pub min_wall_time_s: f64,
    /// One objective evaluation (model build + the stance), single thread, µs.
    pub objective_evaluation_us: f64,
    pub target_s: f64,
}

pub fn run(config_path: &std::path::Path, repeats: usize, out: &std::path::Path) -> Result<BenchSummary, String> {
    let trial = Trial::load_bundled()?;
    let config = load_config(config_path, &Overrides::default())?;
    let problem = config.problem()?;
    let stances = stances_by_name(&config.stances)?;
    let objective = Objective::new(&trial, &stances, &problem, config.weights)?;
    let start = objective.start();
    // Warm up, then time single evaluations.
    let n = 200;
    let mut sink = objective.value(&start);
    let t0 = Instant::now();
    for _ in 0..n {
        sink += objective.value(&start);
    }
    let objective_evaluation_us = 1e6 * t0.elapsed().as_secs_f64() / n as f64;
    std::hint::black_box(sink);

    let mut runs = Vec::new();
    let mut threads = 0;
    for r in 0..repeats {
        let id = identify(&trial, &config)?;
        threads = id.optimum.threads;
        println!(
            "run {}: {} parameters identified in {:.2} s ({} evaluations, {} threads), objective {:.5}",
            r + 1,
            id.free.len(),
            id.optimum.wall_time_s,
            id.optimum.evaluations,
            threads,
            id.objective_value
        );
        runs.push(BenchRun { wall_time_s: id.optimum.wall_time_s, evaluations: id.optimum.evaluations, objective_value: id.objective_value });
    }
    let mut times: Vec<f64> = runs.iter().map(|r| r.wall_time_s).collect();
    times.sort_by(f64::total_cmp);
    let summary = BenchSummary {
        config: config_path.display().to_string(),
        parameters: problem.free.len(),
        stances: config.stances.clone(),
        samples_per_evaluation: stances.iter().map(|s| trial.samples_in(s).len()).sum(),
        starts: config.optimiser.starts,
        max_generations: config.optimiser.max_generations,
        threads,
        median_wall_time_s: times[times.len() / 2],
        min_wall_time_s: times[0],
        runs,
        objective_evaluation_us,
        target_s: TARGET_S,
    };
    println!(
        "identification of {} parameters on {}: median {:.2} s, min {:.2} s over {repeats} runs on {threads} threads (target <= {TARGET_S} s: {}); one objective evaluation {:.0} us ({} samples)",
        summary.parameters,
        summary.stances.join(" + "),
        summary.median_wall_time_s,
        summary.min_wall_time_s,
        if summary.median_wall_time_s <= TARGET_S { "met" } else { "NOT met" },
        summary.objective_evaluation_us,
        summary.samples_per_evaluation
    );
    write_json(out, &serde_json::to_value(&summary).map_err(|e| e.to_string())?)?;
    println!("wrote {}", out.display());
    Ok(summary)
}
