//! Closed loop with the model-predictive CoG and footstep adaptation (thesis 6.5, Problem B):
//! graphs/push_in_place_cog.ron (Algorithm 3 with the Newton parameter update, and its p-free
//! variant `cog.parameter: Fixed`) against graphs/ablation/adaptation_off.ron on the same
//! 20 N s push and seeds. The table (fell, time of the fall, max |φ|) is printed
//! (`--nocapture`).

mod common;

use common::{Verdict, push, run};

fn row(variant: &str, seed: u64, v: &Verdict) -> String {
    let fell = if v.fell_at_s >= 0.0 { format!("yes  {:6.2}", v.fell_at_s) } else { "no        ".to_string() };
    format!(
        "{variant:<28} {seed:4}  {fell}  {:8.4}  {:8.4}  {:5.1}x",
        v.max_inclination_rad[0], v.max_inclination_rad[1], v.real_time_factor
    )
}

#[test]
fn cog_adaptation_against_adaptation_off_on_a_20_ns_push() {
    let seconds = 14.0;
    let mut table = vec!["variant                      seed  fell  at s   max|φx|   max|φy|   speed (this build)".to_string()];
    let mut results = Vec::new();
    for seed in [1u64, 2, 3, 4] {
        let sets = [push(20.0), format!("seed={seed}")];
        let off = run("ablation/adaptation_off.ron", &sets, seconds);
        let newton = run("push_in_place_cog.ron", &sets, seconds);
        let mut fixed_sets = sets.to_vec();
        fixed_sets.push("blocks.cog_mpc.params.cog.parameter=Fixed".into());
        let fixed = run("push_in_place_cog.ron", &fixed_sets, seconds);
        table.push(row("adaptation_off", seed, &off));
        table.push(row("cog, Algorithm 3 (Newton p)", seed, &newton));
        table.push(row("cog, p fixed (6.47)", seed, &fixed));
        if seed == 1 {
            eprintln!("=== push_in_place_cog (Newton p), seed 1:\n{}", newton.summary);
            eprintln!("=== push_in_place_cog (p fixed), seed 1:\n{}", fixed.summary);
        }
        results.push((seed, off, newton, fixed));
    }
    eprintln!("20 N s push from behind at 5.8 s, {seconds} s runs:\n{}", table.join("\n"));
    for (seed, off, newton, fixed) in &results {
        // The ablation falls on this push (tests/adaptation.rs: 8 of 8 seeds at 8.2 s).
        assert!(off.fell_at_s > 5.8, "seed {seed}: adaptation_off survived 20 N s:\n{}", off.summary);
        for (name, v) in [("Newton", newton), ("fixed", fixed)] {
            // The adaptation ran and produced finite modifications without faults.
            assert!(v.summary.contains("CogOptimizerMpc") || v.summary.contains("solves"), "{name}: {}", v.summary);
            assert!(v.max_inclination_rad.iter().all(|x| x.is_finite()), "{name}: {}", v.summary);
            assert!(
                !v.summary.contains("non-finite modification") || v.summary.contains(" 0 ticks with a non-finite"),
                "{name}: {}",
                v.summary
            );
        }
    }
}
