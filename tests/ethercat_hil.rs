//! graphs/hil_virtual.ron (the walking controller → EtherCAT bus through ethercrab → virtual
//! drives coupled to the simulated robot; the robot's sensors → SimCanGateway → in-memory CAN
//! bus → CanImu / CanFootSensors → controller) against graphs/walk_in_place.ron (controller ↔
//! simulated robot directly): both walk in place, and the ground-truth CoG and inclination
//! agree within the stated tolerance. The difference comes from the buses: EtherCAT transport
//! each way with interpolated targets (the bus in its own 4 kHz group: the targets of a tick
//! reach the drives over the next millisecond, and what the drives received and report
//! crosses back to the 1 kHz blocks one control tick after the cycle), and the CAN
//! quantisation of every sensor value (no CAN delay: the gateway and decoders run in the
//! robot's tick).
//!
//! Second test: a cut IMU cable (the gateway stops sending the IMU at 2 s) makes CanImu stale,
//! its fault reaches the walking state machine, which finishes the step, stops and is in
//! Standing to the end, and the inertial stabilisation's `imu_fault`, which fades the
//! inclination moments out within 0.1 s, so the held, stale IMU values no longer drive them.
//! KNOWN LIMITATION (printed; asserted only that it comes after the stop): without inclination feedback the lateral sway of
//! the remaining step and the stop grows (φy 0.06 rad at 3.0 s) and the robot falls sideways
//! at ≈ 4.0 s, standing; it fell at the same time when the stabilisation kept acting on the
//! held values. Standing through an IMU loss needs an inclination source that does not use
//! the IMU (e.g. the stance foot's kinematics); there is none yet.

use gaitflow_framework::golden::Recording;
use gaitflow_framework::{RunOptions, build, load_file};
use std::path::Path;

const SECONDS: f64 = 6.0;

fn graph(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join(name)
}

struct Run {
    rec: Recording,
    cog: Vec<(f64, [f64; 3])>,
    incl: Vec<(f64, [f64; 2])>,
    fell_at_s: f64,
    summary: String,
}

fn run(name: &str, extra: &[&str], record: &str) -> Run {
    let mut sets = vec![
        format!("duration_s={SECONDS}"),
        format!("record=Only([\"robot.true_cog_m\", \"robot.true_inclination_rad\", \"monitor.*\"{record}])"),
    ];
    sets.extend(extra.iter().map(|s| s.to_string()));
    let spec = load_file(&graph(name), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(SECONDS);
    let (report, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
    let rec = Recording::from_mcap(&bytes).unwrap();
    let f = |v: &serde_json::Value, i: usize| v[i].as_f64().unwrap();
    let series = |t: &str| rec.series(t).unwrap_or_else(|| panic!("no {t}"));
    let cog = series("/robot/true_cog_m").iter().map(|(t, v)| (*t, [f(v, 0), f(v, 1), f(v, 2)])).collect();
    let incl = series("/robot/true_inclination_rad").iter().map(|(t, v)| (*t, [f(v, 0), f(v, 1)])).collect();
    let fell_at_s = series("/monitor/fell_at_s").last().map(|(_, v)| v.as_f64().unwrap()).unwrap();
    let summary = report.summaries.iter().map(|(b, s)| format!("{b}: {s}")).collect::<Vec<_>>().join("\n");
    Run { rec, cog, incl, fell_at_s, summary }
}

#[test]
fn hil_walks_in_place_like_the_direct_simulation() {
    let direct = run("walk_in_place.ron", &[], "");
    // A bus name of its own: the in-memory bus is process-wide.
    let bus = "transport=InMemory(name: \"hil_can_match\")";
    let sets: Vec<String> = ["gateway", "imu", "feet"].iter().map(|b| format!("blocks.{b}.params.{bus}")).collect();
    let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
    let hil = run(
        "hil_virtual.ron",
        &sets,
        ", \"fsm.halted\", \"imu.errors\", \"feet.errors\", \"gateway.saturated\", \"gateway.fault\", \"drives.bad_cycles\", \"drives.bus_ok\", \"drives.fault\"",
    );
    println!("HIL summary:\n{}", hil.summary);
    assert!(direct.fell_at_s < 0.0 && hil.fell_at_s < 0.0, "a fall: direct {} / hil {}", direct.fell_at_s, hil.fell_at_s);
    assert_eq!(direct.cog.len(), hil.cog.len());
    // The CAN path was clean: no decode error, the state machine never halted. Saturation (a
    // value beyond its DBC range, clipped by the gateway) happens only in the release
    // transient (the robot is set down at 0.1 s: IMU specific force / rates beyond ±65.5 m/s²
    // / ±6.55 rad/s or a foot force beyond 3276.7 N for a few ticks).
    let last = |t: &str| hil.rec.series(t).unwrap_or_else(|| panic!("no {t}")).last().map(|(_, v)| (*v).clone()).unwrap();
    assert_eq!(last("/imu/errors"), 0);
    assert_eq!(last("/feet/errors"), 0);
    let sat: Vec<f64> =
        hil.rec.series("/gateway/fault").unwrap().iter().filter(|(_, v)| v.as_bool() == Some(true)).map(|(t, _)| *t).collect();
    println!("gateway: {} values saturated, in the ticks at {sat:?} s", last("/gateway/saturated"));
    assert!(sat.iter().all(|t| *t < 1.0), "saturation after the release transient: {sat:?}");
    assert!(hil.rec.series("/fsm/halted").unwrap().iter().all(|(_, v)| v.as_bool() == Some(false)), "a fault stopped the HIL walk");
    // Differences over the whole run and after the release transient (the robot is set down
    // at release_s = 0.1 s into the commanded pose the drives hold at that moment).
    let settle_s = 1.0;
    let (mut d_cog, mut d_cog_late, mut t_cog) = (0.0f64, 0.0f64, 0.0);
    let (mut d_incl, mut d_incl_late) = (0.0f64, 0.0f64);
    let mut max_incl: [f64; 2] = [0.0; 2];
    for (a, b) in direct.cog.iter().zip(&hil.cog) {
        let d = (0..3).map(|i| (a.1[i] - b.1[i]).abs()).fold(0.0, f64::max);
        if d > d_cog {
            d_cog = d;
            t_cog = a.0;
        }
        if a.0 > settle_s {
            d_cog_late = d_cog_late.max(d);
        }
    }
    for (a, b) in direct.incl.iter().zip(&hil.incl) {
        let d = (a.1[0] - b.1[0]).abs().max((a.1[1] - b.1[1]).abs());
        d_incl = d_incl.max(d);
        if a.0 > settle_s {
            d_incl_late = d_incl_late.max(d);
            max_incl[0] = max_incl[0].max(a.1[0].abs().max(a.1[1].abs()));
            max_incl[1] = max_incl[1].max(b.1[0].abs().max(b.1[1].abs()));
        }
    }
    println!(
        "{SECONDS} s walking in place (EtherCAT + CAN in the loop): max |CoG_hil − CoG_direct| = {:.2} mm (at {t_cog:.3} s), after 1 s {:.2} mm; \
         max |φ_hil − φ_direct| = {d_incl:.4} rad, after 1 s {d_incl_late:.4} rad; max |φ| after 1 s: direct {:.4}, hil {:.4} rad",
        d_cog * 1e3,
        d_cog_late * 1e3,
        max_incl[0],
        max_incl[1]
    );
    // Tolerance (after the release transient): 2 cm of CoG, and the inclinations agree to a
    // third of the largest inclination of the direct run (measured, release: max |φ| 0.0068 rad,
    // the difference 0.0003 rad) — the EtherCAT bus adds a tick of transport each way, which the
    // controller sees as a slower servo; CAN quantisation (1e-4 rad, 0.1 N per LSB) is far
    // below the sensor noise. A tolerance as large as the signal would pass any walk.
    assert!(max_incl[0] > 1e-3, "the direct run hardly moves: max |φ| {} rad", max_incl[0]);
    assert!(d_cog_late < 0.02, "CoG differs by {d_cog_late} m");
    assert!(d_incl_late < max_incl[0] / 3.0, "inclination differs by {d_incl_late} rad (max |φ| {} rad)", max_incl[0]);
    // The bus itself: every cycle good (no lost frame, no bad working counter), no fault.
    let bad = last("/drives/bad_cycles");
    assert_eq!(bad.as_u64(), Some(0), "bad EtherCAT cycles: {bad}");
    let not_ok = hil.rec.series("/drives/bus_ok").unwrap().iter().filter(|(t, v)| *t >= settle_s && v.as_bool() != Some(true)).count();
    assert_eq!(not_ok, 0, "ticks after {settle_s} s with a bad bus cycle");
    assert!(hil.rec.series("/drives/fault").unwrap().iter().all(|(_, v)| v.as_bool() == Some(false)), "a bus fault");
}

#[test]
fn a_cut_imu_cable_stops_the_walk_and_fades_out_the_inclination_feedback() {
    let cut_s = 2.0;
    let bus = "transport=InMemory(name: \"hil_can_cut\")";
    let mut sets: Vec<String> = ["gateway", "imu", "feet"].iter().map(|b| format!("blocks.{b}.params.{bus}")).collect();
    sets.push(format!("blocks.gateway.params.imu_silent_from_s=Some({cut_s})"));
    let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
    let r = run("hil_virtual.ron", &sets, ", \"fsm.state\", \"fsm.halted\", \"imu.stale\", \"stab.imu_weight\", \"stab.stab\"");
    println!("summary:\n{}", r.summary);
    let series = |t: &str| r.rec.series(t).unwrap_or_else(|| panic!("no {t}"));
    let stale_at = series("/imu/stale").iter().find(|(_, v)| v.as_bool() == Some(true)).map(|(t, _)| *t).expect("the IMU goes stale");
    let halted_at = series("/fsm/halted").iter().find(|(_, v)| v.as_bool() == Some(true)).map(|(t, _)| *t).expect("the FSM halts");
    let state = series("/fsm/state");
    let phase = |v: &serde_json::Value| v["phase"].as_str().unwrap_or("?").to_string();
    let touch_downs = |v: &serde_json::Value| v["touch_downs"].as_u64().unwrap();
    // The last time the state machine was not Standing, and the touch-downs at the halt / end.
    let last_walking = state.iter().filter(|(_, v)| phase(v) != "Standing").map(|(t, _)| *t).fold(f64::NAN, f64::max);
    let td_at_halt = state.iter().find(|(t, _)| *t >= halted_at).map(|(_, v)| touch_downs(v)).unwrap();
    let (t_end, end) = state.last().unwrap();
    println!(
        "IMU cut at {cut_s} s: stale at {stale_at:.3} s, FSM halted at {halted_at:.3} s, last non-standing tick {last_walking:.3} s, \
         touch-downs at halt {td_at_halt}, at the end {}; robot fell at {} s (−1: upright)",
        touch_downs(end),
        r.fell_at_s
    );
    // CanImu's timeout is 11 ms: stale 12 ticks after the last frame (at 1.999 s).
    assert!((stale_at - (cut_s + 0.011)).abs() < 1.5e-3, "stale at {stale_at}");
    assert!((halted_at - stale_at).abs() < 1.5e-3, "the fault reaches the FSM in the same tick: {halted_at}");
    // Walking in place with 0.8 s steps: at most the running step (≤ 0.8 s) and the fallback
    // stop (0.8 s DS) after the halt, then Standing to the end.
    assert!(last_walking < halted_at + 1.6 + 0.01, "still walking at {last_walking} s");
    assert_eq!(phase(end), "Standing", "at {t_end} s");
    assert!(end["fault"].as_bool() == Some(true));
    assert!(touch_downs(end) <= td_at_halt + 1, "at most the running step lands after the halt");
    // The stabilisation fades the inclination moments out over 0.1 s from the stale tick and
    // never uses the held values again.
    let weight = series("/stab/imu_weight");
    let faded_at = weight.iter().find(|(_, v)| v.as_f64() == Some(0.0)).map(|(t, _)| *t).expect("the moments fade out");
    println!("stabilisation: inclination moments faded out at {faded_at:.3} s");
    assert!((faded_at - (stale_at + 0.1)).abs() < 1.5e-3, "faded out at {faded_at}");
    assert!(weight.iter().all(|(t, v)| *t < faded_at || v.as_f64() == Some(0.0)), "the weight rose again while stale");
    for (t, v) in series("/stab/stab") {
        if t >= faded_at {
            assert!(v[0].as_f64() == Some(0.0) && v[1].as_f64() == Some(0.0), "moments at {t}: {v}");
        }
    }
    // KNOWN LIMITATION (module doc): standing without inclination feedback, the robot falls
    // sideways after the stop (measured 4.04 s). Asserted is the order: not while walking.
    if r.fell_at_s >= 0.0 {
        println!(
            "KNOWN LIMITATION: the robot fell at {:.3} s, {:.3} s after the stop, standing without inclination feedback",
            r.fell_at_s,
            r.fell_at_s - last_walking
        );
        assert!(r.fell_at_s > last_walking, "fell at {} s, before the stop at {last_walking} s", r.fell_at_s);
    }
}
